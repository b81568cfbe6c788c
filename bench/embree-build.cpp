// Embree 3's BVH build beside ours (`cargo bench --bench kernels -- build`): the same
// lat-long sphere of about N triangles as benches/kernels.rs's `sphere_mesh`, as one
// triangle geometry with an index buffer, built with `rtcCommitScene` at the given
// quality on 1 thread and on all threads (best of 3, each a fresh scene), with the
// memory Embree holds after the build. Run by bench/build.sh.
//
//   g++ -O3 -march=native -std=c++17 embree-build.cpp -lembree3 -o embree-build
//   ./embree-build medium 1000000 4000000
#include <embree3/rtcore.h>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <vector>

struct V3 { float x, y, z; };

// About n triangles: rings x segments quads of a unit sphere, two triangles each.
static std::vector<V3> sphere_mesh(size_t n) {
  size_t rings = std::max<size_t>(2, (size_t)std::sqrt((double)n / 2.0));
  size_t segs = n / std::max<size_t>(1, 2 * rings);
  auto point = [&](size_t i, size_t j) {
    float th = 3.14159265f * (float)i / (float)rings, ph = 2.0f * 3.14159265f * (float)j / (float)segs;
    return V3{std::sin(th) * std::cos(ph), std::cos(th), std::sin(th) * std::sin(ph)};
  };
  std::vector<V3> tris;
  tris.reserve(6 * rings * segs + 1);
  for (size_t i = 0; i < rings; i++)
    for (size_t j = 0; j < segs; j++) {
      V3 a = point(i, j), b = point(i + 1, j), c = point(i + 1, j + 1), d = point(i, j + 1);
      tris.insert(tris.end(), {a, b, c, a, c, d});
    }
  return tris;
}

static std::atomic<long long> held{0};
static bool monitor(void*, ssize_t bytes, bool) { held += bytes; return true; }

static double now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// Builds a scene over `tris` and returns the seconds rtcCommitScene took.
static double build(RTCDevice dev, std::vector<V3>& tris, std::vector<unsigned>& idx, RTCBuildQuality q) {
  RTCScene scene = rtcNewScene(dev);
  rtcSetSceneBuildQuality(scene, q);
  RTCGeometry g = rtcNewGeometry(dev, RTC_GEOMETRY_TYPE_TRIANGLE);
  rtcSetGeometryBuildQuality(g, q);
  rtcSetSharedGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, tris.data(), 0, sizeof(V3), tris.size());
  rtcSetSharedGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, idx.data(), 0, 3 * sizeof(unsigned), idx.size() / 3);
  rtcCommitGeometry(g);
  rtcAttachGeometry(scene, g);
  rtcReleaseGeometry(g);
  double t = now();
  rtcCommitScene(scene);
  t = now() - t;
  rtcReleaseScene(scene);
  return t;
}

int main(int argc, char** argv) {
  if (argc < 3) { fprintf(stderr, "usage: embree-build medium|high N...\n"); return 2; }
  RTCBuildQuality q = !strcmp(argv[1], "high") ? RTC_BUILD_QUALITY_HIGH : RTC_BUILD_QUALITY_MEDIUM;
  printf("Embree %s BVH build, quality %s (best of 3)\n", RTC_VERSION_STRING, argv[1]);
  for (int a = 2; a < argc; a++) {
    std::vector<V3> tris = sphere_mesh((size_t)atoll(argv[a]));
    std::vector<unsigned> idx(tris.size());
    for (size_t i = 0; i < idx.size(); i++) idx[i] = (unsigned)i;
    tris.reserve(tris.size() + 1);  // Embree may read 16 bytes from the last vertex
    size_t nt = idx.size() / 3;
    for (const char* config : {"threads=1", ""}) {
      RTCDevice dev = rtcNewDevice(config);
      double best = 1e30;
      for (int r = 0; r < 3; r++) best = std::fmin(best, build(dev, tris, idx, q));
      printf("  %9zu triangles, %s: %8.3f s\n", nt, *config ? "1 thread" : "all threads", best);
      rtcReleaseDevice(dev);
    }
    // Memory held once built: a scene kept alive while the monitor counts.
    RTCDevice dev = rtcNewDevice(NULL);
    rtcSetDeviceMemoryMonitorFunction(dev, monitor, nullptr);
    RTCScene scene = rtcNewScene(dev);
    rtcSetSceneBuildQuality(scene, q);
    RTCGeometry g = rtcNewGeometry(dev, RTC_GEOMETRY_TYPE_TRIANGLE);
    rtcSetSharedGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, tris.data(), 0, sizeof(V3), tris.size());
    rtcSetSharedGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, idx.data(), 0, 3 * sizeof(unsigned), nt);
    rtcCommitGeometry(g);
    rtcAttachGeometry(scene, g);
    rtcReleaseGeometry(g);
    held = 0;
    rtcCommitScene(scene);
    printf("  %9zu triangles: %.1f bytes per triangle held after the build\n", nt, (double)held / (double)nt);
    rtcReleaseScene(scene);
    rtcReleaseDevice(dev);
  }
  return 0;
}
