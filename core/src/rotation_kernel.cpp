// Compiled once per target with DEM_KERNEL_TARGET set to its namespace and the target's -march
// (core/CMakeLists.txt); see rotation_kernel.hpp.
#include "rotation_kernel.hpp"

#include <cmath>

#include "small_angle.hpp"

#ifndef DEM_KERNEL_TARGET
#error "DEM_KERNEL_TARGET names the target namespace (core/CMakeLists.txt)"
#endif

namespace dem::kernel::DEM_KERNEL_TARGET {

namespace {

// cos and sin of the half angles by libm in the lanes where the series does not hold (the same test
// as small_angle::cos_sin), over what the vector loop computed by the series.
void libm_beyond_series(int n, const double* half, double* ch, double* sh) {
  for (int i = 0; i < n; ++i)
    if (!(std::abs(half[i]) < small_angle::kSeriesLimit)) {
      ch[i] = std::cos(half[i]);
      sh[i] = std::sin(half[i]);
    }
}

}  // namespace

void free_rotations(RotationTile& t, double dt) {
  using namespace small_angle;
  static constexpr int kAxis[5] = {0, 1, 2, 1, 0};
  static constexpr double kFraction[5] = {0.5, 0.5, 1.0, 0.5, 0.5};
  const int n = t.n;
  alignas(64) double half[kRotationLanes], ch[kRotationLanes], sh[kRotationLanes];
  for (int m = 0; m < 5; ++m) {
    const int k = kAxis[m], a = (k + 1) % 3, b = (k + 2) % 3;
    const double fdt = kFraction[m] * dt;
    const double* lk = t.l[k];
    const double* ik = t.inv_i[k];
    // Half the angle of this sub-rotation, and its cos and sin by the series in every lane...
#pragma omp simd
    for (int i = 0; i < n; ++i) {
      const double phi = fdt * lk[i] * ik[i];
      const double h = 0.5 * phi;
      const double h2 = h * h;
      half[i] = h;
      ch[i] = cos_series(h2);
      sh[i] = h * sin_over_angle_series(h2);
    }
    // ... and by libm in the rare lanes beyond the series' range.
    libm_beyond_series(n, half, ch, sh);
    double* la = t.l[a];
    double* lb = t.l[b];
    double* qw = t.q[3];
    double* qk = t.q[k];
    double* qa = t.q[a];
    double* qb = t.q[b];
#pragma omp simd
    for (int i = 0; i < n; ++i) {
      const double c = ch[i] * ch[i] - sh[i] * sh[i], s = 2.0 * ch[i] * sh[i];  // cos and sin of phi
      // The body turns by +phi about its axis k, so body-frame components of L turn by -phi.
      const double new_a = c * la[i] + s * lb[i];
      const double new_b = -s * la[i] + c * lb[i];
      la[i] = new_a;
      lb[i] = new_b;
      // q <- q (ch, sh e_k): the product with a quaternion on one axis, written out.
      const double w0 = qw[i], ka = qk[i], aa = qa[i], bb = qb[i];
      qw[i] = ch[i] * w0 - sh[i] * ka;
      qk[i] = ch[i] * ka + sh[i] * w0;
      qa[i] = ch[i] * aa + sh[i] * bb;
      qb[i] = ch[i] * bb - sh[i] * aa;
    }
  }
}

void spin_rotations(SpinTile& t, double dt) {
  using namespace small_angle;
  const int n = t.n;
  alignas(64) double half[kRotationLanes], ch[kRotationLanes], sh[kRotationLanes], rate[kRotationLanes];
  double* wx = t.w[0];
  double* wy = t.w[1];
  double* wz = t.w[2];
  // Half the angle, and its cos and sin by the series in every lane...
#pragma omp simd
  for (int i = 0; i < n; ++i) {
    rate[i] = std::sqrt(wx[i] * wx[i] + wy[i] * wy[i] + wz[i] * wz[i]);  // Eigen's norm(), same order
    const double h = 0.5 * rate[i] * dt;
    const double h2 = h * h;
    half[i] = h;
    ch[i] = cos_series(h2);
    sh[i] = h * sin_over_angle_series(h2);
  }
  // ... and by libm in the rare lanes beyond the series' range.
  libm_beyond_series(n, half, ch, sh);
  double* qx = t.q[0];
  double* qy = t.q[1];
  double* qz = t.q[2];
  double* qw = t.q[3];
#pragma omp simd
  for (int i = 0; i < n; ++i) {
    // The rotation a = (cos, sin w / |w|); the identity, exactly, when w = 0.
    const bool still = rate[i] == 0.0;
    const double k = sh[i] / (still ? 1.0 : rate[i]);
    const double ax = still ? 0.0 : k * wx[i], ay = still ? 0.0 : k * wy[i], az = still ? 0.0 : k * wz[i];
    const double aw = still ? 1.0 : ch[i];
    // a q in the operation order of Eigen's SSE quaternion product (Geometry_SIMD.h), which the
    // scalar code used: the same bits.
    const double bx = qx[i], by = qy[i], bz = qz[i], bw = qw[i];
    const double rx = (aw * bx + ay * bz) - (az * by - ax * bw);
    const double ry = (aw * by + ay * bw) + (az * bx - ax * bz);
    const double rz = (aw * bz - ay * bx) + (az * bw + ax * by);
    const double rw = (aw * bw - ay * by) - (az * bz + ax * bx);
    // One Newton step of 1/sqrt(|q|^2) about 1, |q|^2 summed as Eigen sums four coefficients.
    const double f = 0.5 * (3.0 - ((rx * rx + rz * rz) + (ry * ry + rw * rw)));
    qx[i] = rx * f;
    qy[i] = ry * f;
    qz[i] = rz * f;
    qw[i] = rw * f;
  }
}

}  // namespace dem::kernel::DEM_KERNEL_TARGET
