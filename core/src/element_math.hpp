#pragma once
// The element pass's per-component rules, shared by the per-element code (simulation.cpp) and the
// lane kernels (sphere_kernel.cpp, clump_kernel.cpp), which must agree with it bit for bit.
#include <cmath>

namespace dem::element_math {

// Branch-free sign (0 at 0): velocity signs are random in a packing, so branches would mispredict
// (a select written as a ternary compiled to branches here: 4 mispredicts per element, callgrind).
inline double sign(double x) { return static_cast<double>((x > 0.0) - (x < 0.0)); }

// Cundall local non-viscous damping of one component: the force f is reduced by lambda |f| against
// the direction of motion v, so energy is dissipated in proportion to the force, not the velocity.
inline double damped(double f, double v, double lambda) { return f - lambda * std::abs(f) * sign(v); }

// out = R v for a 3 x 3 matrix (an Eigen Mat3, or rows r[i][j]), in the operation order Eigen's 3 x 3 product takes in
// the default (SSE2) build, written out so that every build (DEM_NATIVE's wider packets reorder rows
// 0 and 1) and the kernels round alike: rows 0 and 1 are one packet, ((a0 + a1) + a2); row 2 is one
// strided coefficient, which Eigen's unrolled sum splits as a0 + (a1 + a2). (R^T v's rows are
// contiguous dot products, ((a0 + a1) + a2), in every build.)
inline double at(const double (&r)[3][3], int i, int j) { return r[i][j]; }
template <class Matrix>
inline double at(const Matrix& r, int i, int j) {
  return r(i, j);
}
template <class Matrix>
inline void rotate(const Matrix& r, double v0, double v1, double v2, double (&out)[3]) {
  out[0] = (at(r, 0, 0) * v0 + at(r, 0, 1) * v1) + at(r, 0, 2) * v2;
  out[1] = (at(r, 1, 0) * v0 + at(r, 1, 1) * v1) + at(r, 1, 2) * v2;
  out[2] = at(r, 2, 0) * v0 + (at(r, 2, 1) * v1 + at(r, 2, 2) * v2);
}

}  // namespace dem::element_math
