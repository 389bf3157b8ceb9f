#pragma once
// The contact law over a range of listed pairs: the one hot loop whose speed depends on the vector
// width. pair_kernel.cpp is compiled once per instruction-set target (core/CMakeLists.txt) into its own
// namespace, and dem/simd_target.hpp picks one at run time, so one binary runs on every x86-64 CPU
// at the best width that CPU has. The targets compute the same IEEE operations in the same order
// (no FMA contraction, exact sqrt and division, each pair in its own lane), so they agree bit for bit.
#include "dem/contact_law.hpp"

namespace dem::kernel {

/// Inputs of the pair loop: the pairs to visit (row_start, pair: row i's are the Verlet slots
/// pair[q] for q in [row_start[i], row_start[i+1]), ascending; dem/near_list.hpp), the Verlet list's
/// pair_i and partner per slot, the history (3 doubles per slot, updated), sphere centres X,
/// velocities V, angular velocities W (3 doubles per sphere) and radii R, the law's constants and the
/// time step [s]. Outputs, for the rows [i0, i1): out[p] the reaction on sphere j of each visited slot
/// p, and row_force / row_torque[3 i ..] the sum over row i of sphere i's force [N] and torque [N m],
/// in list order.
struct PairArgs {
  const int* row_start;
  const int* pair;
  const int* pair_i;
  const int* partner;
  double* history;
  PairReaction* out;
  const double* X;
  const double* V;
  const double* W;
  const double* R;
  int sphere_count, slot_count;  // spheres in X, V, W, R; Verlet slots in history
  double contact_modulus, stiffness_ratio, friction, dt;
};

using PairRowsFn = void (*)(const PairArgs& a, int i0, int i1, double* row_force, double* row_torque);
/// The same for rows [i0, i1) whose pairs are the Verlet slots slots[0 .. count) (in list order, a
/// subset of those rows' pairs: the rest are another task's, pair_shares).
using PairRowsListedFn = void (*)(const PairArgs& a, int i0, int i1, const int* slots, int count, double* row_force,
                                  double* row_torque);
/// The Verlet slots slots[0 .. count) without row sums: out[p] and the history as above, and sphere
/// i's torque [N m] stored in torque_i[3 p ..] (its force is out[p].force), so that the task that
/// owns row i adds them later in list order: the same sum, the same bits.
using PairSharesFn = void (*)(const PairArgs& a, const int* slots, int count, double* torque_i);

// One per compiled target (see core/CMakeLists.txt); each defined in pair_kernel.cpp.
#define DEM_DECLARE_PAIR_ROWS(target) \
  namespace target {                  \
  void pair_rows(const PairArgs& a, int i0, int i1, double* row_force, double* row_torque); \
  void pair_rows_listed(const PairArgs& a, int i0, int i1, const int* slots, int count, double* row_force, \
                        double* row_torque);                                                                \
  void pair_shares(const PairArgs& a, const int* slots, int count, double* torque_i);                      \
  }
DEM_DECLARE_PAIR_ROWS(scalar)
#if defined(__x86_64__)
DEM_DECLARE_PAIR_ROWS(sse2)
DEM_DECLARE_PAIR_ROWS(sse4)
DEM_DECLARE_PAIR_ROWS(avx2)
DEM_DECLARE_PAIR_ROWS(avx512)
#endif
#undef DEM_DECLARE_PAIR_ROWS

/// The pair loops of the active target (dem/simd_target.hpp).
PairRowsFn active_pair_rows();
PairRowsListedFn active_pair_rows_listed();
PairSharesFn active_pair_shares();

}  // namespace dem::kernel
