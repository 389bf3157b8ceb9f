// Compiled once per target with DEM_KERNEL_TARGET set to its namespace and the target's -march
// (core/CMakeLists.txt); see pair_kernel.hpp.
#include "pair_kernel.hpp"

#ifndef DEM_KERNEL_TARGET
#error "DEM_KERNEL_TARGET names the target namespace (core/CMakeLists.txt)"
#endif

namespace dem::kernel::DEM_KERNEL_TARGET {

void pair_range(const PairArgs& a, int p0, int p1, double* own) {
  const int* pi = a.pair_i;
  const int* pj = a.partner;
  double* hist = a.history;
  PairReaction* out = a.out;
  const double* X = a.X;
  const double* V = a.V;
  const double* W = a.W;
  const double* R = a.R;
  const double ec = a.contact_modulus, alpha = a.stiffness_ratio, mu = a.friction, dt = a.dt;
  // Several pairs per instruction where the target allows (the scalar target is built without
  // -fopenmp-simd, so this is then a plain loop).
#pragma omp simd
  for (int p = p0; p < p1; ++p) {
    const int i = pi[p], j = pj[p];
    const KernelSphere s{X[3 * i], X[3 * i + 1], X[3 * i + 2], R[i],         V[3 * i],
                         V[3 * i + 1], V[3 * i + 2], W[3 * i], W[3 * i + 1], W[3 * i + 2]};
    const KernelSphere c{X[3 * j], X[3 * j + 1], X[3 * j + 2], R[j],         V[3 * j],
                         V[3 * j + 1], V[3 * j + 2], W[3 * j], W[3 * j + 1], W[3 * j + 2]};
    KernelOut o;
    contact_kernel(ec, alpha, mu, dt, s, c, hist[3 * p], hist[3 * p + 1], hist[3 * p + 2], o);
    PairReaction& r = out[p];
    r.force[0] = o.fx;
    r.force[1] = o.fy;
    r.force[2] = o.fz;
    r.torque_j[0] = o.tjx;
    r.torque_j[1] = o.tjy;
    r.torque_j[2] = o.tjz;
    r.normal_force = o.fn;
    double* mine = own + 6 * (p - p0);
    mine[0] = o.fx;
    mine[1] = o.fy;
    mine[2] = o.fz;
    mine[3] = o.tix;
    mine[4] = o.tiy;
    mine[5] = o.tiz;
  }
}

}  // namespace dem::kernel::DEM_KERNEL_TARGET
