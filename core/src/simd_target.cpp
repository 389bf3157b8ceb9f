#include "dem/simd_target.hpp"

#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>

#include "clump_kernel.hpp"
#include "pair_kernel.hpp"
#include "rotation_kernel.hpp"
#include "sphere_kernel.hpp"

namespace dem::simd {

namespace {

constexpr Target kAll[] = {Target::scalar, Target::sse2, Target::sse4, Target::avx2, Target::avx512};

bool cpu_has(Target t) {
  switch (t) {
    case Target::scalar: return true;
#if defined(__x86_64__)
    case Target::sse2: return true;
    // The features of each x86-64 level that the compiler may use (feature names both GCC and Clang
    // know; the CPU and the OS's saved vector state, XCR0, are checked by the compiler's runtime).
    case Target::sse4:
      return __builtin_cpu_supports("sse4.2") && __builtin_cpu_supports("ssse3") && __builtin_cpu_supports("popcnt");
    case Target::avx2:
      return cpu_has(Target::sse4) && __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma") &&
             __builtin_cpu_supports("bmi") && __builtin_cpu_supports("bmi2");
    case Target::avx512:
      return cpu_has(Target::avx2) && __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
             __builtin_cpu_supports("avx512dq") && __builtin_cpu_supports("avx512vl") &&
             __builtin_cpu_supports("avx512cd");
#endif
    default: return false;
  }
}

Target best() {
  Target b = Target::scalar;
  for (Target t : kAll)
    if (cpu_has(t)) b = t;
  return b;
}

std::string supported_names() {
  std::string s;
  for (Target t : supported()) s += (s.empty() ? "" : ", ") + std::string(name(t));
  return s;
}

Target initial() {
  const Target b = best();
  const char* env = std::getenv("DEM_SIMD");
  if (env == nullptr || *env == '\0') return b;
  const std::optional<Target> t = parse(env);
  if (t && cpu_has(*t)) return *t;
  std::fprintf(stderr, "dem: DEM_SIMD = %s: allowed %s (this CPU: %s); using %s\n", env, known_names().c_str(),
               supported_names().c_str(), name(b));
  return b;
}

std::atomic<int>& active_slot() {
  static std::atomic<int> slot{static_cast<int>(initial())};
  return slot;
}

}  // namespace

const char* name(Target t) {
  switch (t) {
    case Target::scalar: return "scalar";
    case Target::sse2: return "sse2";
    case Target::sse4: return "sse4";
    case Target::avx2: return "avx2";
    case Target::avx512: return "avx512";
  }
  return "?";
}

std::optional<Target> parse(std::string_view s) {
  for (Target t : kAll)
    if (s == name(t)) return t;
  return std::nullopt;
}

std::string known_names() {
  std::string s;
  for (Target t : kAll) s += (s.empty() ? "" : ", ") + std::string(name(t));
  return s;
}

std::vector<Target> supported() {
  std::vector<Target> out;
  for (Target t : kAll)
    if (cpu_has(t)) out.push_back(t);
  return out;
}

Target active() { return static_cast<Target>(active_slot().load(std::memory_order_relaxed)); }

void set_active(Target t) {
  if (!cpu_has(t))
    throw std::invalid_argument(std::string("SIMD target = ") + name(t) + ": allowed " + supported_names() +
                                " on this CPU");
  active_slot().store(static_cast<int>(t), std::memory_order_relaxed);
}

}  // namespace dem::simd

namespace dem::kernel {

namespace {

// The active target's one of the per-target versions of a kernel function.
template <class Fn>
Fn pick(Fn scalar_fn, [[maybe_unused]] Fn sse2_fn, [[maybe_unused]] Fn sse4_fn, [[maybe_unused]] Fn avx2_fn,
        [[maybe_unused]] Fn avx512_fn) {
  switch (simd::active()) {
#if defined(__x86_64__)
    case simd::Target::sse2: return sse2_fn;
    case simd::Target::sse4: return sse4_fn;
    case simd::Target::avx2: return avx2_fn;
    case simd::Target::avx512: return avx512_fn;
#endif
    default: return scalar_fn;
  }
}

}  // namespace

#if defined(__x86_64__)
#define DEM_PICK(fn) pick(scalar::fn, sse2::fn, sse4::fn, avx2::fn, avx512::fn)
#else
#define DEM_PICK(fn) pick(scalar::fn, scalar::fn, scalar::fn, scalar::fn, scalar::fn)
#endif
PairRowsFn active_pair_rows() { return DEM_PICK(pair_rows); }
PairRowsListedFn active_pair_rows_listed() { return DEM_PICK(pair_rows_listed); }
PairSharesFn active_pair_shares() { return DEM_PICK(pair_shares); }
FreeRotationsFn active_free_rotations() { return DEM_PICK(free_rotations); }
SpinRotationsFn active_spin_rotations() { return DEM_PICK(spin_rotations); }
AdvanceSpheresFn active_advance_spheres() { return DEM_PICK(advance_spheres); }
AdvanceClumpsFn active_advance_clumps() { return DEM_PICK(advance_clumps); }
#undef DEM_PICK

}  // namespace dem::kernel
