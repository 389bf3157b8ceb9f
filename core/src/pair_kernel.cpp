// Compiled once per target with DEM_KERNEL_TARGET set to its namespace and the target's -march
// (core/CMakeLists.txt); see pair_kernel.hpp.
#include "pair_kernel.hpp"

#ifndef DEM_KERNEL_TARGET
#error "DEM_KERNEL_TARGET names the target namespace (core/CMakeLists.txt)"
#endif

namespace dem::kernel::DEM_KERNEL_TARGET {

namespace {

// Pairs per tile. The tile's inputs and outputs live in column arrays on the stack (23 + 10 columns
// of kTile doubles: 17 kB, in L1), so that the law runs over contiguous lanes.
constexpr int kTile = 64;

struct Tile {
  alignas(64) double xi[kTile], yi[kTile], zi[kTile], ri[kTile], vxi[kTile], vyi[kTile], vzi[kTile], wxi[kTile],
      wyi[kTile], wzi[kTile];
  alignas(64) double xj[kTile], yj[kTile], zj[kTile], rj[kTile], vxj[kTile], vyj[kTile], vzj[kTile], wxj[kTile],
      wyj[kTile], wzj[kTile];
  alignas(64) double hx[kTile], hy[kTile], hz[kTile];
  alignas(64) double fx[kTile], fy[kTile], fz[kTile], tix[kTile], tiy[kTile], tiz[kTile], tjx[kTile], tjy[kTile],
      tjz[kTile], fn[kTile];
};

}  // namespace

void pair_range(const PairArgs& a, int p0, int p1, double* own) {
  // Why three stages: with the spheres' state in 3-vectors and the pairs' outputs in records, a
  // vectorised loop that reads and writes them directly spends most of its instructions moving
  // single lanes in and out of registers. Here plain loads copy a tile of pairs into columns (the
  // partners of one row are near each other, so this stays in cache), the law runs over the columns
  // with whole-register loads and stores, and plain stores put the results back. Each lane computes
  // exactly what the direct loop did, so the results are bit for bit the same.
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
  for (int q0 = p0; q0 < p1; q0 += kTile) {
    const int n = p1 - q0 < kTile ? p1 - q0 : kTile;
    for (int k = 0; k < n; ++k) {
      const int p = q0 + k, i = pi[p], j = pj[p];
      t.xi[k] = X[3 * i], t.yi[k] = X[3 * i + 1], t.zi[k] = X[3 * i + 2], t.ri[k] = R[i];
      t.vxi[k] = V[3 * i], t.vyi[k] = V[3 * i + 1], t.vzi[k] = V[3 * i + 2];
      t.wxi[k] = W[3 * i], t.wyi[k] = W[3 * i + 1], t.wzi[k] = W[3 * i + 2];
      t.xj[k] = X[3 * j], t.yj[k] = X[3 * j + 1], t.zj[k] = X[3 * j + 2], t.rj[k] = R[j];
      t.vxj[k] = V[3 * j], t.vyj[k] = V[3 * j + 1], t.vzj[k] = V[3 * j + 2];
      t.wxj[k] = W[3 * j], t.wyj[k] = W[3 * j + 1], t.wzj[k] = W[3 * j + 2];
      t.hx[k] = hist[3 * p], t.hy[k] = hist[3 * p + 1], t.hz[k] = hist[3 * p + 2];
    }
    // Several pairs per instruction where the target allows (the scalar target is built without
    // -fopenmp-simd, so this is then a plain loop).
#pragma omp simd
    for (int k = 0; k < n; ++k) {
      const KernelSphere s{t.xi[k], t.yi[k], t.zi[k], t.ri[k], t.vxi[k], t.vyi[k], t.vzi[k], t.wxi[k], t.wyi[k], t.wzi[k]};
      const KernelSphere c{t.xj[k], t.yj[k], t.zj[k], t.rj[k], t.vxj[k], t.vyj[k], t.vzj[k], t.wxj[k], t.wyj[k], t.wzj[k]};
      KernelOut o;
      contact_kernel(ec, alpha, mu, dt, s, c, t.hx[k], t.hy[k], t.hz[k], o);
      t.fx[k] = o.fx, t.fy[k] = o.fy, t.fz[k] = o.fz;
      t.tix[k] = o.tix, t.tiy[k] = o.tiy, t.tiz[k] = o.tiz;
      t.tjx[k] = o.tjx, t.tjy[k] = o.tjy, t.tjz[k] = o.tjz;
      t.fn[k] = o.fn;
    }
    for (int k = 0; k < n; ++k) {
      const int p = q0 + k;
      hist[3 * p] = t.hx[k], hist[3 * p + 1] = t.hy[k], hist[3 * p + 2] = t.hz[k];
      PairReaction& r = out[p];
      r.force[0] = t.fx[k], r.force[1] = t.fy[k], r.force[2] = t.fz[k];
      r.torque_j[0] = t.tjx[k], r.torque_j[1] = t.tjy[k], r.torque_j[2] = t.tjz[k];
      r.normal_force = t.fn[k];
      double* mine = own + 6 * (p - p0);
      mine[0] = t.fx[k], mine[1] = t.fy[k], mine[2] = t.fz[k];
      mine[3] = t.tix[k], mine[4] = t.tiy[k], mine[5] = t.tiz[k];
    }
  }
}

}  // namespace dem::kernel::DEM_KERNEL_TARGET
