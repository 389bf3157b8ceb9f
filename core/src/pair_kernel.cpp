// Compiled once per target with DEM_KERNEL_TARGET set to its namespace and the target's -march
// (core/CMakeLists.txt); see pair_kernel.hpp.
#include "pair_kernel.hpp"

#ifndef DEM_KERNEL_TARGET
#error "DEM_KERNEL_TARGET names the target namespace (core/CMakeLists.txt)"
#endif

namespace dem::kernel::DEM_KERNEL_TARGET {

namespace {

// Pairs per tile. The tile's inputs and outputs live in column arrays on the stack (20 + 10 columns
// of kTile doubles: 15 kB, in L1), so that the law runs over contiguous lanes.
constexpr int kTile = 64;

struct Tile {
  // The centre-to-centre vector x_j - x_i, not the two centres: the law uses the positions only
  // through that difference, which the touching test computes anyway.
  alignas(64) double dx[kTile], dy[kTile], dz[kTile], ri[kTile], rj[kTile];
  alignas(64) double vxi[kTile], vyi[kTile], vzi[kTile], wxi[kTile], wyi[kTile], wzi[kTile];
  alignas(64) double vxj[kTile], vyj[kTile], vzj[kTile], wxj[kTile], wyj[kTile], wzj[kTile];
  alignas(64) double hx[kTile], hy[kTile], hz[kTile];
  alignas(64) double fx[kTile], fy[kTile], fz[kTile], tix[kTile], tiy[kTile], tiz[kTile], tjx[kTile], tjy[kTile],
      tjz[kTile], fn[kTile];
};

}  // namespace

// The pairs slot_of(0 .. count - 1) (Verlet slots). kRowSums: sphere i's share summed into its row of
// row_force / row_torque, which the caller has zeroed; otherwise its torque stored per slot in
// torque_i[3 p ..] (its force is out[p].force), for a row summed by another task (see pair_shares).
template <bool kRowSums, class SlotOf>
[[gnu::always_inline]] inline void pair_loop(const PairArgs& a, int count, SlotOf slot_of, double* row_force,
                                             double* row_torque, double* torque_i) {
  // Why these stages: with the spheres' state in 3-vectors and the pairs' outputs in records, a
  // vectorised loop that reads and writes them directly spends most of its instructions moving
  // single lanes in and out of registers. Here a tile's pairs are first sorted into touching and
  // apart (those need no law; the near list, dem/near_list.hpp, leaves out the ones far from touching), plain loads copy
  // the touching ones into columns (the partners of one row are near each other, so this stays in
  // cache), the law runs over the columns with whole-register loads and stores, and plain stores put
  // the results back. Each lane computes exactly what the law computes for one pair, so the results
  // are the same bits on every target.
  //
  // Apart pairs get exact zeros (force, torques, F_n and history): the law gives them +-0 (on = 0
  // times finite values), and a zero adds nothing to the sums, which are never -0 (they start at +0,
  // and in round-to-nearest x + (-x) = +0), so skipping them changes no bit of any sum.
  const int* pi = a.pair_i;
  const int* pj = a.partner;
  double* hist = a.history;
  PairReaction* out = a.out;
  const double* X = a.X;
  const double* V = a.V;
  const double* W = a.W;
  const double* R = a.R;
  const double ec = a.contact_modulus, alpha = a.stiffness_ratio, mu = a.friction, dt = a.dt;
  Tile t;
  int lane_pair[kTile], apart_pair[kTile];  // the tile's touching pairs (lane -> slot), and the others
  for (int q0 = 0; q0 < count; q0 += kTile) {
    const int n = count - q0 < kTile ? count - q0 : kTile;
    // 1. Which pairs touch: the law's own test on the same operands, so that a pair it would
    //    compute as touching is never dropped. Apart pairs are cleared here.
    //    Both lists are appended to without a branch: which pairs touch is as good as random.
    int m = 0, apart = 0;
    for (int k = 0; k < n; ++k) {
      const int p = slot_of(q0 + k), i = pi[p], j = pj[p];
      const double dx = X[3 * j] - X[3 * i], dy = X[3 * j + 1] - X[3 * i + 1], dz = X[3 * j + 2] - X[3 * i + 2];
      const double ri = R[i], rj = R[j], rsum = ri + rj;
      const int touching = dx * dx + dy * dy + dz * dz < rsum * rsum;
      t.dx[m] = dx, t.dy[m] = dy, t.dz[m] = dz, t.ri[m] = ri, t.rj[m] = rj;
      lane_pair[m] = p;
      apart_pair[apart] = p;
      m += touching;
      apart += 1 - touching;
    }
    for (int k = 0; k < apart; ++k) {
      const int p = apart_pair[k];
      hist[3 * p] = 0.0, hist[3 * p + 1] = 0.0, hist[3 * p + 2] = 0.0;
      out[p] = PairReaction{};
      if constexpr (!kRowSums) torque_i[3 * p] = 0.0, torque_i[3 * p + 1] = 0.0, torque_i[3 * p + 2] = 0.0;
    }
    // 2. The rest of the touching pairs' inputs into columns.
    for (int k = 0; k < m; ++k) {
      const int p = lane_pair[k], i = pi[p], j = pj[p];
      t.vxi[k] = V[3 * i], t.vyi[k] = V[3 * i + 1], t.vzi[k] = V[3 * i + 2];
      t.wxi[k] = W[3 * i], t.wyi[k] = W[3 * i + 1], t.wzi[k] = W[3 * i + 2];
      t.vxj[k] = V[3 * j], t.vyj[k] = V[3 * j + 1], t.vzj[k] = V[3 * j + 2];
      t.wxj[k] = W[3 * j], t.wyj[k] = W[3 * j + 1], t.wzj[k] = W[3 * j + 2];
      t.hx[k] = hist[3 * p], t.hy[k] = hist[3 * p + 1], t.hz[k] = hist[3 * p + 2];
    }
    // 3. The law, several pairs per instruction where the target allows (the scalar target is built
    //    without -fopenmp-simd, so this is then a plain loop).
#pragma omp simd
    for (int k = 0; k < m; ++k) {
      // i at the origin: the law's x_j - x_i is then dx - 0, the same bits as dx.
      const KernelSphere s{0.0, 0.0, 0.0, t.ri[k], t.vxi[k], t.vyi[k], t.vzi[k], t.wxi[k], t.wyi[k], t.wzi[k]};
      const KernelSphere c{t.dx[k], t.dy[k], t.dz[k], t.rj[k], t.vxj[k], t.vyj[k], t.vzj[k], t.wxj[k], t.wyj[k], t.wzj[k]};
      KernelOut o;
      contact_kernel(ec, alpha, mu, dt, s, c, t.hx[k], t.hy[k], t.hz[k], o);
      t.fx[k] = o.fx, t.fy[k] = o.fy, t.fz[k] = o.fz;
      t.tix[k] = o.tix, t.tiy[k] = o.tiy, t.tiz[k] = o.tiz;
      t.tjx[k] = o.tjx, t.tjy[k] = o.tjy, t.tjz[k] = o.tjz;
      t.fn[k] = o.fn;
    }
    // 4. Results back: sphere j's reaction to the pair's slot, sphere i's share summed into its row
    //    in list order (the lanes are in pair order).
    for (int k = 0; k < m; ++k) {
      const int p = lane_pair[k], i = pi[p];
      hist[3 * p] = t.hx[k], hist[3 * p + 1] = t.hy[k], hist[3 * p + 2] = t.hz[k];
      PairReaction& r = out[p];
      r.force[0] = t.fx[k], r.force[1] = t.fy[k], r.force[2] = t.fz[k];
      r.torque_j[0] = t.tjx[k], r.torque_j[1] = t.tjy[k], r.torque_j[2] = t.tjz[k];
      r.normal_force = t.fn[k];
      if constexpr (kRowSums) {
        row_force[3 * i] += t.fx[k], row_force[3 * i + 1] += t.fy[k], row_force[3 * i + 2] += t.fz[k];
        row_torque[3 * i] += t.tix[k], row_torque[3 * i + 1] += t.tiy[k], row_torque[3 * i + 2] += t.tiz[k];
      } else {
        torque_i[3 * p] = t.tix[k], torque_i[3 * p + 1] = t.tiy[k], torque_i[3 * p + 2] = t.tiz[k];
      }
    }
  }
}

void pair_rows_listed(const PairArgs& a, int i0, int i1, const int* slots, int count, double* row_force,
                      double* row_torque) {
  for (int i = i0; i < i1; ++i)
    for (int d = 0; d < 3; ++d) row_force[3 * i + d] = 0.0, row_torque[3 * i + d] = 0.0;
  pair_loop<true>(a, count, [slots](int k) { return slots[k]; }, row_force, row_torque, nullptr);
}

// All of the rows' pairs: their contiguous run of the near list.
void pair_rows(const PairArgs& a, int i0, int i1, double* row_force, double* row_torque) {
  pair_rows_listed(a, i0, i1, a.pair + a.row_start[i0], a.row_start[i1] - a.row_start[i0], row_force, row_torque);
}

void pair_shares(const PairArgs& a, const int* slots, int count, double* torque_i) {
  pair_loop<false>(a, count, [slots](int k) { return slots[k]; }, nullptr, nullptr, torque_i);
}

}  // namespace dem::kernel::DEM_KERNEL_TARGET
