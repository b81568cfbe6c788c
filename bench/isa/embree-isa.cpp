// Caps the instruction set of Embree 3, for benchmarks that stand in for a machine
// without AVX-512. A program creates its Embree device with a configuration string of
// its own; this library, preloaded (LD_PRELOAD), takes that call, appends
// $EMBREE_EXTRA_CONFIG (e.g. "max_isa=avx2") and hands it on. Two entry points:
// `mitsuba::rtcNewDevice`, the one of the Embree that Mitsuba 3 bundles (found in
// $EMBREE_LIB, its libembree3.so, already loaded), and the plain `rtcNewDevice` of
// Debian's libembree3 (the next definition in the search order).
//
//   g++ -O2 -shared -fPIC embree-isa.cpp -o embree-isa.so -ldl
//
// bench/compare.py --isa avx2 and EMBREE_ISA=avx2 bench/embree.sh build and use it.
#include <dlfcn.h>
#include <cstdio>
#include <cstdlib>
#include <string>

namespace {
std::string with_extra(const char* config) {
  std::string c = config ? config : "";
  const char* extra = std::getenv("EMBREE_EXTRA_CONFIG");
  if (extra && *extra) c += (c.empty() ? "" : ",") + std::string(extra);
  return c;
}
}  // namespace

struct RTCDeviceTy;

extern "C" RTCDeviceTy* rtcNewDevice(const char* config) {
  using Fn = RTCDeviceTy* (*)(const char*);
  Fn real = reinterpret_cast<Fn>(dlsym(RTLD_NEXT, "rtcNewDevice"));
  if (!real) {
    std::fprintf(stderr, "embree-isa: no rtcNewDevice after this library\n");
    std::abort();
  }
  return real(with_extra(config).c_str());
}

namespace mitsuba {
struct RTCDeviceTy;

RTCDeviceTy* rtcNewDevice(const char* config) {
  using Fn = RTCDeviceTy* (*)(const char*);
  const char* lib = std::getenv("EMBREE_LIB");
  void* h = lib ? dlopen(lib, RTLD_LAZY | RTLD_NOLOAD) : nullptr;
  Fn real = h ? reinterpret_cast<Fn>(dlsym(h, "_ZN7mitsuba12rtcNewDeviceEPKc")) : nullptr;
  if (!real) {
    std::fprintf(stderr, "embree-isa: no rtcNewDevice in EMBREE_LIB=%s\n", lib ? lib : "");
    std::abort();
  }
  return real(with_extra(config).c_str());
}
}  // namespace mitsuba
