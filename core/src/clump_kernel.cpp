// Compiled once per target with DEM_KERNEL_TARGET set to its namespace and the target's -march
// (core/CMakeLists.txt); see clump_kernel.hpp.
#include "clump_kernel.hpp"

#include "element_math.hpp"

#ifndef DEM_KERNEL_TARGET
#error "DEM_KERNEL_TARGET names the target namespace (core/CMakeLists.txt)"
#endif

#include "lanes.hpp"

namespace dem::kernel::DEM_KERNEL_TARGET {

namespace {

// The chunk in lanes. Per sphere, each component one run over the chunk's spheres in their order
// (sphere k of lane i at [d][spheres i + k]): fs (its force [N], then its velocity [m/s]), ts (its
// pair torque [N m], then its angular velocity [rad/s]), xs (its centre [m], before and then after
// the step), body and ref (moved by to_lanes and from_lanes, lanes.hpp). The lane loops read and
// write those runs with a stride of the sphere count, which the compiler does with permutes in
// registers. Per element, the state, and force and torque written (mass and 1/m are read from the
// chunk: one double per element, already lanes). rot holds q, the body-frame L and 1/I.
constexpr int kRun = kClumpMaxSpheres * kClumpLanes;
struct ClumpTile {
  alignas(64) double fs[3][kRun];
  alignas(64) double ts[3][kRun];
  alignas(64) double xs[3][kRun];
  alignas(64) double body[3][kRun];
  alignas(64) double ref[3][kRun];
  alignas(64) double velocity[3][kClumpLanes], ang_mom[3][kClumpLanes], omega[3][kClumpLanes],
      position[3][kClumpLanes];
  alignas(64) double force[3][kClumpLanes], torque[3][kClumpLanes];
  RotationTile rot;
};

template <int kSpheres>
double advance(ClumpTile& t, const ClumpChunk& c, double dt, double lambda) {
  const int n = c.n;
  const double *mass = c.mass, *inv_mass = c.inv_mass, *gravity = c.gravity;
  constexpr int ns = kSpheres;
  double* qx = t.rot.q[0];
  double* qy = t.rot.q[1];
  double* qz = t.rot.q[2];
  double* qw = t.rot.q[3];
  // 1. Resultants about the centre of mass, summed over the spheres in order (f from m g, t from
  //    +0, each sphere adding its torque plus arm x force), and the leapfrog.
#pragma omp simd
  for (int i = 0; i < n; ++i) {
    // m g as Eigen's scalar times vector.
    double f0 = mass[i] * gravity[0], f1 = mass[i] * gravity[1], f2 = mass[i] * gravity[2];
    double m0 = 0.0, m1 = 0.0, m2 = 0.0;
    for (int k = 0; k < ns; ++k) {
      const int s = ns * i + k;
      const double a0 = t.xs[0][s] - t.position[0][i], a1 = t.xs[1][s] - t.position[1][i],
                   a2 = t.xs[2][s] - t.position[2][i];
      const double g0 = t.fs[0][s], g1 = t.fs[1][s], g2 = t.fs[2][s];
      f0 += g0, f1 += g1, f2 += g2;
      m0 += t.ts[0][s] + (a1 * g2 - a2 * g1);
      m1 += t.ts[1][s] + (a2 * g0 - a0 * g2);
      m2 += t.ts[2][s] + (a0 * g1 - a1 * g0);
    }
    t.force[0][i] = f0, t.force[1][i] = f1, t.force[2][i] = f2;
    t.torque[0][i] = m0, t.torque[1][i] = m1, t.torque[2][i] = m2;
    const double k = dt * inv_mass[i];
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
    const double h = 0.5 * (3.0 - ((qx[i] * qx[i] + qz[i] * qz[i]) + (qy[i] * qy[i] + qw[i] * qw[i])));
    const double x = qx[i] * h, y = qy[i] * h, z = qz[i] * h, w = qw[i] * h;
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
      const int s = ns * i + k;
      const double p0 = t.body[0][s], p1 = t.body[1][s], p2 = t.body[2][s];
      double a[3];
      element_math::rotate(r, p0, p1, p2, a);
      const double c[3] = {om[1] * a[2] - om[2] * a[1], om[2] * a[0] - om[0] * a[2], om[0] * a[1] - om[1] * a[0]};
      double d2 = 0.0;
      for (int d = 0; d < 3; ++d) {
        const double xs = t.position[d][i] + a[d];
        t.xs[d][s] = xs;
        t.fs[d][s] = t.velocity[d][i] + c[d];
        t.ts[d][s] = om[d];  // every sphere turns with its element
        const double e = xs - t.ref[d][s];
        d2 = d == 0 ? e * e : d2 + e * e;
      }
      max_d2 = max_d2 < d2 ? d2 : max_d2;
    }
  }
  return max_d2;
}

template <int kSpheres>
double advance_chunk(const ClumpChunk& c, double dt, double lambda) {
  const int n = c.n;
  ClumpTile t;
  const int ns = kSpheres * n;
  to_lanes<3>(c.row_force, ns, t.fs);
  for (int w = 0; w < c.wall_count; ++w)
    for (int d = 0; d < 3; ++d) t.fs[d][c.wall_sphere[w]] += c.wall_force[3 * w + d];
  to_lanes<3>(c.row_torque, ns, t.ts);
  to_lanes<3>(c.sph_pos, ns, t.xs);
  to_lanes<3>(c.body, ns, t.body);
  to_lanes<3>(c.ref, ns, t.ref);
  to_lanes<3>(c.velocity, n, t.velocity);
  to_lanes<3>(c.ang_mom, n, t.ang_mom);
  to_lanes<3>(c.omega, n, t.omega);
  to_lanes<3>(c.position, n, t.position);
  to_lanes<3>(c.inv_inertia, n, t.rot.inv_i);
  to_lanes<4>(c.orientation, n, t.rot.q);
  const double max_d2 = advance<kSpheres>(t, c, dt, lambda);
  from_lanes<3>(t.force, n, c.force);
  from_lanes<3>(t.torque, n, c.torque);
  from_lanes<3>(t.velocity, n, c.velocity);
  from_lanes<3>(t.ang_mom, n, c.ang_mom);
  from_lanes<3>(t.omega, n, c.omega);
  from_lanes<3>(t.position, n, c.position);
  from_lanes<4>(t.rot.q, n, c.orientation);
  from_lanes<3>(t.xs, ns, c.sph_pos);
  from_lanes<3>(t.fs, ns, c.sph_vel);
  from_lanes<3>(t.ts, ns, c.sph_omega);
  return max_d2;
}

}  // namespace

double advance_clumps(const ClumpChunk& c, double dt, double lambda) {
  static_assert(kClumpMaxSpheres == 4, "one instance per sphere count");
  switch (c.spheres) {
    case 2: return advance_chunk<2>(c, dt, lambda);
    case 3: return advance_chunk<3>(c, dt, lambda);
    default: return advance_chunk<4>(c, dt, lambda);
  }
}

}  // namespace dem::kernel::DEM_KERNEL_TARGET
