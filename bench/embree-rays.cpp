// Embree 3 on the rays of real renders: the counterpart of `cargo bench --bench rays -- time`.
//
//   g++ -O3 -march=native -std=c++17 bench/embree-rays.cpp -lembree3 -o embree-rays
//   ./embree-rays OUT [rounds] [medium|high]
//
// OUT.tris (nine float32 corners a triangle), OUT.spheres (centre and radius, four float32)
// and OUT.rays (40-byte records: origin, direction, t_max as float32; kind and depth bytes;
// pixel and sample as uint32) are what `cargo bench --features record-rays --bench rays --
// record` writes. For each kind of ray and two orders (as traced; pixel-major: by depth,
// pixel, sample, a stable sort as ours) it traces the rays one thread, one by one
// (rtcIntersect1 / rtcOccluded1) and in groups of 8 and 16 consecutive rays
// (rtcIntersect8/16, rtcOccluded8/16), and prints M rays/s of the thread's processor time, the
// median of the rounds.
#include <embree3/rtcore.h>
#include <algorithm>
#include <ctime>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

struct Rec {
  float o[3], d[3], tmax;
  uint8_t kind, depth;
  uint32_t pixel, sample;
};

static std::vector<char> slurp(const std::string& path) {
  std::vector<char> v;
  FILE* f = fopen(path.c_str(), "rb");
  if (!f) return v;
  fseek(f, 0, SEEK_END);
  long n = ftell(f);
  fseek(f, 0, SEEK_SET);
  v.resize(n);
  if (n > 0 && fread(v.data(), 1, n, f) != (size_t)n) v.clear();
  fclose(f);
  return v;
}

// Processor time of the calling thread: other load on the machine does not count.
static double now() {
  timespec t;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return t.tv_sec + 1e-9 * t.tv_nsec;
}

static const char* kind_name(int k) {
  static const char* names[] = {"camera", "bounce", "shadow", "light path", "connection"};
  return k < 5 ? names[k] : "?";
}

template <int N, class R>
static void fill(R& r, const Rec* const* s, int n, int* valid) {
  for (int l = 0; l < N; l++) {
    const Rec& x = *s[l < n ? l : 0];
    valid[l] = l < n ? -1 : 0;
    r.org_x[l] = x.o[0]; r.org_y[l] = x.o[1]; r.org_z[l] = x.o[2]; r.tnear[l] = 0.0f;
    r.dir_x[l] = x.d[0]; r.dir_y[l] = x.d[1]; r.dir_z[l] = x.d[2]; r.time[l] = 0.0f;
    r.tfar[l] = x.tmax; r.mask[l] = ~0u; r.id[l] = 0; r.flags[l] = 0;
  }
}

// Hits (closest) or blocked rays (shadow) of `rays` in groups of N (N = 1: one by one).
template <int N>
static size_t trace(RTCScene scene, const std::vector<const Rec*>& rays, bool shadow) {
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  size_t hits = 0;
  for (size_t k = 0; k < rays.size(); k += N) {
    int n = (int)std::min<size_t>(N, rays.size() - k);
    const Rec* const* s = &rays[k];
    if constexpr (N == 1) {
      const Rec& x = *s[0];
      RTCRayHit rh;
      rh.ray.org_x = x.o[0]; rh.ray.org_y = x.o[1]; rh.ray.org_z = x.o[2]; rh.ray.tnear = 0.0f;
      rh.ray.dir_x = x.d[0]; rh.ray.dir_y = x.d[1]; rh.ray.dir_z = x.d[2]; rh.ray.time = 0.0f;
      rh.ray.tfar = x.tmax; rh.ray.mask = ~0u; rh.ray.id = 0; rh.ray.flags = 0;
      if (shadow) {
        rtcOccluded1(scene, &ctx, &rh.ray);
        hits += rh.ray.tfar < 0.0f;
      } else {
        rh.hit.geomID = RTC_INVALID_GEOMETRY_ID; rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
        rtcIntersect1(scene, &ctx, &rh);
        hits += rh.hit.geomID != RTC_INVALID_GEOMETRY_ID;
      }
    } else if constexpr (N == 8) {
      alignas(32) int valid[8];
      if (shadow) {
        RTCRay8 r; fill<8>(r, s, n, valid);
        rtcOccluded8(valid, scene, &ctx, &r);
        for (int l = 0; l < n; l++) hits += r.tfar[l] < 0.0f;
      } else {
        RTCRayHit8 rh; fill<8>(rh.ray, s, n, valid);
        for (int l = 0; l < 8; l++) { rh.hit.geomID[l] = RTC_INVALID_GEOMETRY_ID; rh.hit.instID[0][l] = RTC_INVALID_GEOMETRY_ID; }
        rtcIntersect8(valid, scene, &ctx, &rh);
        for (int l = 0; l < n; l++) hits += rh.hit.geomID[l] != RTC_INVALID_GEOMETRY_ID;
      }
    } else {
      alignas(64) int valid[16];
      if (shadow) {
        RTCRay16 r; fill<16>(r, s, n, valid);
        rtcOccluded16(valid, scene, &ctx, &r);
        for (int l = 0; l < n; l++) hits += r.tfar[l] < 0.0f;
      } else {
        RTCRayHit16 rh; fill<16>(rh.ray, s, n, valid);
        for (int l = 0; l < 16; l++) { rh.hit.geomID[l] = RTC_INVALID_GEOMETRY_ID; rh.hit.instID[0][l] = RTC_INVALID_GEOMETRY_ID; }
        rtcIntersect16(valid, scene, &ctx, &rh);
        for (int l = 0; l < n; l++) hits += rh.hit.geomID[l] != RTC_INVALID_GEOMETRY_ID;
      }
    }
  }
  return hits;
}

template <int N>
static double rate(RTCScene scene, const std::vector<const Rec*>& rays, bool shadow, int rounds, size_t& hits) {
  std::vector<double> r;
  for (int i = 0; i < rounds; i++) {
    double t = now();
    hits = trace<N>(scene, rays, shadow);
    r.push_back(rays.size() / (now() - t) / 1e6);
  }
  std::sort(r.begin(), r.end());
  return r[r.size() / 2];
}

int main(int argc, char** argv) {
  if (argc < 2) { fprintf(stderr, "usage: embree-rays OUT [rounds] [medium|high]\n"); return 2; }
  std::string out = argv[1];
  int rounds = argc > 2 ? atoi(argv[2]) : 5;
  RTCBuildQuality q = argc > 3 && !strcmp(argv[3], "high") ? RTC_BUILD_QUALITY_HIGH : RTC_BUILD_QUALITY_MEDIUM;
  std::vector<char> tb = slurp(out + ".tris"), sb = slurp(out + ".spheres"), rb = slurp(out + ".rays");
  if (rb.empty() || rb.size() % 40 != 0) { fprintf(stderr, "no rays in %s.rays\n", out.c_str()); return 2; }
  size_t nt = tb.size() / 36, ns = sb.size() / 16, nr = rb.size() / 40;
  std::vector<Rec> recs(nr);
  for (size_t i = 0; i < nr; i++) {
    const char* b = &rb[40 * i];
    memcpy(recs[i].o, b, 12); memcpy(recs[i].d, b + 12, 12); memcpy(&recs[i].tmax, b + 24, 4);
    recs[i].kind = (uint8_t)b[28]; recs[i].depth = (uint8_t)b[29];
    memcpy(&recs[i].pixel, b + 32, 4); memcpy(&recs[i].sample, b + 36, 4);
  }
  RTCDevice dev = rtcNewDevice("threads=1");
  RTCScene scene = rtcNewScene(dev);
  rtcSetSceneBuildQuality(scene, q);
  if (nt > 0) {
    RTCGeometry g = rtcNewGeometry(dev, RTC_GEOMETRY_TYPE_TRIANGLE);
    rtcSetGeometryBuildQuality(g, q);
    rtcSetSharedGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, tb.data(), 0, 12, 3 * nt);
    unsigned* idx = (unsigned*)rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 12, nt);
    for (size_t i = 0; i < 3 * nt; i++) idx[i] = (unsigned)i;
    rtcCommitGeometry(g);
    rtcAttachGeometry(scene, g);
    rtcReleaseGeometry(g);
  }
  if (ns > 0) {
    RTCGeometry g = rtcNewGeometry(dev, RTC_GEOMETRY_TYPE_SPHERE_POINT);
    rtcSetSharedGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT4, sb.data(), 0, 16, ns);
    rtcCommitGeometry(g);
    rtcAttachGeometry(scene, g);
    rtcReleaseGeometry(g);
  }
  rtcCommitScene(scene);
  printf("Embree %s, %zu triangles, %zu spheres, %zu rays, one thread\n", RTC_VERSION_STRING, nt, ns, nr);
  for (int kind = 0; kind < 5; kind++) {
    std::vector<const Rec*> traced;
    for (const Rec& r : recs) if (r.kind == kind) traced.push_back(&r);
    if (traced.empty()) continue;
    std::vector<const Rec*> sorted = traced;
    std::stable_sort(sorted.begin(), sorted.end(), [](const Rec* a, const Rec* b) {
      if (a->depth != b->depth) return a->depth < b->depth;
      if (a->pixel != b->pixel) return a->pixel < b->pixel;
      return a->sample < b->sample;
    });
    bool shadow = kind == 2 || kind == 4;
    for (int order = 0; order < 2; order++) {
      // The rays of this order side by side in memory, as ours are when timed.
      const std::vector<const Rec*>& chosen = order == 0 ? traced : sorted;
      std::vector<Rec> copies(chosen.size());
      for (size_t i = 0; i < chosen.size(); i++) copies[i] = *chosen[i];
      std::vector<const Rec*> rays(copies.size());
      for (size_t i = 0; i < copies.size(); i++) rays[i] = &copies[i];
      size_t h1, h8, h16;
      double r1 = rate<1>(scene, rays, shadow, rounds, h1);
      double r8 = rate<8>(scene, rays, shadow, rounds, h8);
      double r16 = rate<16>(scene, rays, shadow, rounds, h16);
      printf("%-10s %-11s %9zu rays, %5.1f%% hit: 1 ray %6.2f, 8 rays %6.2f, 16 rays %6.2f M rays/s\n",
             kind_name(kind), order == 0 ? "as traced" : "pixel-major", rays.size(), 100.0 * h1 / rays.size(), r1, r8,
             r16);
      if (h8 != h1 || h16 != h1) fprintf(stderr, "  (hits differ: %zu / %zu / %zu)\n", h1, h8, h16);
    }
  }
  rtcReleaseScene(scene);
  rtcReleaseDevice(dev);
  return 0;
}
