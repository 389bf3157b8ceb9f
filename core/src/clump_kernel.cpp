// Compiled once per target with DEM_KERNEL_TARGET set to its namespace and the target's -march
// (core/CMakeLists.txt); see clump_kernel.hpp.
#include "clump_kernel.hpp"

#include "element_math.hpp"

#ifndef DEM_KERNEL_TARGET
#error "DEM_KERNEL_TARGET names the target namespace (core/CMakeLists.txt)"
#endif

namespace dem::kernel::DEM_KERNEL_TARGET {

namespace {

// The pass for elements of kSpheres spheres: a constant count, so that the loops over them unroll
// inside the lane loops, which then vectorise.
template <int kSpheres>
double advance(ClumpTile& t, double dt, double lambda) {
  const int n = t.n;
  constexpr int ns = kSpheres;
  double* qx = t.rot.q[0];
  double* qy = t.rot.q[1];
  double* qz = t.rot.q[2];
  double* qw = t.rot.q[3];
  // 1. Resultants about the centre of mass, summed over the spheres in order (f from m g, t from
  //    +0, each sphere adding its torque plus arm x force), and the leapfrog.
#pragma omp simd
  for (int i = 0; i < n; ++i) {
    double f0 = t.mg[0][i], f1 = t.mg[1][i], f2 = t.mg[2][i];
    double m0 = 0.0, m1 = 0.0, m2 = 0.0;
    for (int k = 0; k < ns; ++k) {
      const double a0 = t.arm[k][0][i], a1 = t.arm[k][1][i], a2 = t.arm[k][2][i];
      const double g0 = t.fs[k][0][i], g1 = t.fs[k][1][i], g2 = t.fs[k][2][i];
      f0 += g0, f1 += g1, f2 += g2;
      m0 += t.ts[k][0][i] + (a1 * g2 - a2 * g1);
      m1 += t.ts[k][1][i] + (a2 * g0 - a0 * g2);
      m2 += t.ts[k][2][i] + (a0 * g1 - a1 * g0);
    }
    t.force[0][i] = f0, t.force[1][i] = f1, t.force[2][i] = f2;
    t.torque[0][i] = m0, t.torque[1][i] = m1, t.torque[2][i] = m2;
    const double k = t.dt_inv_mass[i];
    const double f[3] = {f0, f1, f2}, m[3] = {m0, m1, m2};
    double l[3];
    for (int d = 0; d < 3; ++d) {
      const double v = t.velocity[d][i] + k * element_math::damped(f[d], t.velocity[d][i], lambda);
      t.velocity[d][i] = v;
      t.position[d][i] += dt * v;
      l[d] = t.ang_mom[d][i] + dt * element_math::damped(m[d], t.omega[d][i], lambda);
      t.ang_mom[d][i] = l[d];
    }
    // The angular momentum in the body frame, q^-1 L, as Eigen's quaternion-vector product:
    // uv = u x L, uv += uv, L + w uv + u x uv, with u = -(x, y, z) for the conjugate.
    const double u0 = -qx[i], u1 = -qy[i], u2 = -qz[i], w = qw[i];
    double c0 = u1 * l[2] - u2 * l[1], c1 = u2 * l[0] - u0 * l[2], c2 = u0 * l[1] - u1 * l[0];
    c0 += c0, c1 += c1, c2 += c2;
    t.rot.l[0][i] = (l[0] + w * c0) + (u1 * c2 - u2 * c1);
    t.rot.l[1][i] = (l[1] + w * c1) + (u2 * c0 - u0 * c2);
    t.rot.l[2][i] = (l[2] + w * c2) + (u0 * c1 - u1 * c0);
  }
  // 2. The free rotation with L fixed in the world frame.
  t.rot.n = n;
  free_rotations(t.rot, dt);
  // 3. The new orientation, renormalised, as a matrix (Eigen's toRotationMatrix); omega =
  //    R (I^-1 (R^T L)); the spheres follow (arm = R body). R v as element_math::rotate; R^T v as
  //    Eigen's contiguous dot products, ((a0 + a1) + a2).
  double max_d2 = 0.0;
#pragma omp simd reduction(max : max_d2)
  for (int i = 0; i < n; ++i) {
    // One Newton step of 1/sqrt(|q|^2) about 1, |q|^2 summed as Eigen sums four coefficients.
    const double s = 0.5 * (3.0 - ((qx[i] * qx[i] + qz[i] * qz[i]) + (qy[i] * qy[i] + qw[i] * qw[i])));
    const double x = qx[i] * s, y = qy[i] * s, z = qz[i] * s, w = qw[i] * s;
    qx[i] = x, qy[i] = y, qz[i] = z, qw[i] = w;
    const double tx = 2.0 * x, ty = 2.0 * y, tz = 2.0 * z;
    const double twx = tx * w, twy = ty * w, twz = tz * w;
    const double txx = tx * x, txy = ty * x, txz = tz * x;
    const double tyy = ty * y, tyz = tz * y, tzz = tz * z;
    const double r[3][3] = {{1.0 - (tyy + tzz), txy - twz, txz + twy},
                            {txy + twz, 1.0 - (txx + tzz), tyz - twx},
                            {txz - twy, tyz + twx, 1.0 - (txx + tyy)}};
    const double l0 = t.ang_mom[0][i], l1 = t.ang_mom[1][i], l2 = t.ang_mom[2][i];
    double b[3];
    for (int d = 0; d < 3; ++d) b[d] = t.rot.inv_i[d][i] * ((r[0][d] * l0 + r[1][d] * l1) + r[2][d] * l2);
    double om[3];
    element_math::rotate(r, b[0], b[1], b[2], om);
    t.omega[0][i] = om[0], t.omega[1][i] = om[1], t.omega[2][i] = om[2];
    for (int k = 0; k < ns; ++k) {
      const double p0 = t.body[k][0][i], p1 = t.body[k][1][i], p2 = t.body[k][2][i];
      double a[3];
      element_math::rotate(r, p0, p1, p2, a);
      const double c[3] = {om[1] * a[2] - om[2] * a[1], om[2] * a[0] - om[0] * a[2], om[0] * a[1] - om[1] * a[0]};
      double d2 = 0.0;
      for (int d = 0; d < 3; ++d) {
        const double xs = t.position[d][i] + a[d];
        t.arm[k][d][i] = xs;
        t.fs[k][d][i] = t.velocity[d][i] + c[d];
        const double e = xs - t.ref[k][d][i];
        d2 = d == 0 ? e * e : d2 + e * e;
      }
      max_d2 = max_d2 < d2 ? d2 : max_d2;
    }
  }
  return max_d2;
}

}  // namespace

double advance_clumps(ClumpTile& t, double dt, double lambda) {
  static_assert(kClumpMaxSpheres == 4, "one instance per sphere count");
  switch (t.spheres) {
    case 2: return advance<2>(t, dt, lambda);
    case 3: return advance<3>(t, dt, lambda);
    default: return advance<4>(t, dt, lambda);
  }
}

}  // namespace dem::kernel::DEM_KERNEL_TARGET
