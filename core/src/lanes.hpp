#pragma once
// Moves between records and lanes for the per-target kernels (pair, sphere and clump kernels):
// compiled inside each target's build, so the compiler turns them into that target's permutes.

namespace dem::kernel::DEM_KERNEL_TARGET {

// Records of W doubles to and from lanes: lane[d][i] is record i's component d. Written as W
// statements per record so that the compiler sees one interleaved group of W (3 or 4) and moves it
// with permutes (a group of 9, a clump's 3 spheres at once, it leaves scalar).
template <int W, int L>
[[gnu::always_inline]] inline void to_lanes(const double* __restrict rec, int n, double (*__restrict lane)[L]) {
  static_assert(W == 3 || W == 4, "a 3-vector or a quaternion");
  for (int i = 0; i < n; ++i) {
    lane[0][i] = rec[W * i], lane[1][i] = rec[W * i + 1], lane[2][i] = rec[W * i + 2];
    if constexpr (W == 4) lane[3][i] = rec[W * i + 3];
  }
}
template <int W, int L>
[[gnu::always_inline]] inline void from_lanes(const double (*__restrict lane)[L], int n, double* __restrict rec) {
  static_assert(W == 3 || W == 4, "a 3-vector or a quaternion");
  for (int i = 0; i < n; ++i) {
    rec[W * i] = lane[0][i], rec[W * i + 1] = lane[1][i], rec[W * i + 2] = lane[2][i];
    if constexpr (W == 4) rec[W * i + 3] = lane[3][i];
  }
}

}  // namespace dem::kernel::DEM_KERNEL_TARGET
