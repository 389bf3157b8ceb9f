#pragma once
// The contact law over a range of listed pairs: the one hot loop whose speed depends on the vector
// width. pair_kernel.cpp is compiled once per instruction-set target (core/CMakeLists.txt) into its own
// namespace, and dem/simd_target.hpp picks one at run time, so one binary runs on every x86-64 CPU
// at the best width that CPU has. The targets compute the same IEEE operations in the same order
// (no FMA contraction, exact sqrt and division, each pair in its own lane), so they agree bit for bit.
#include "dem/contact_law.hpp"

namespace dem::kernel {

/// Inputs of the pair loop: the list (pair_i, partner), the history (3 doubles per pair, updated),
/// sphere centres X, velocities V, angular velocities W (3 doubles per sphere) and radii R, the law's
/// constants and the time step [s]. Outputs: out[p] the reaction on sphere j of pair p, and for the
/// range [p0, p1) own[6 (p - p0) ..] sphere i's force and torque.
struct PairArgs {
  const int* pair_i;
  const int* partner;
  double* history;
  PairReaction* out;
  const double* X;
  const double* V;
  const double* W;
  const double* R;
  double contact_modulus, stiffness_ratio, friction, dt;
};

using PairRangeFn = void (*)(const PairArgs& a, int p0, int p1, double* own);

// One per compiled target (see core/CMakeLists.txt); each defined in pair_kernel.cpp.
#define DEM_DECLARE_PAIR_RANGE(target) \
  namespace target {                   \
  void pair_range(const PairArgs& a, int p0, int p1, double* own); \
  }
DEM_DECLARE_PAIR_RANGE(scalar)
#if defined(__x86_64__)
DEM_DECLARE_PAIR_RANGE(sse2)
DEM_DECLARE_PAIR_RANGE(sse4)
DEM_DECLARE_PAIR_RANGE(avx2)
DEM_DECLARE_PAIR_RANGE(avx512)
#endif
#undef DEM_DECLARE_PAIR_RANGE

/// The pair loop of the active target (dem/simd_target.hpp).
PairRangeFn active_pair_range();

}  // namespace dem::kernel
