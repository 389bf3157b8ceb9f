// Compiled once per target with DEM_KERNEL_TARGET set to its namespace and the target's -march
// (core/CMakeLists.txt); see sphere_kernel.hpp.
#include "sphere_kernel.hpp"

#include "element_math.hpp"

#ifndef DEM_KERNEL_TARGET
#error "DEM_KERNEL_TARGET names the target namespace (core/CMakeLists.txt)"
#endif

#include "lanes.hpp"
#include "rotation_kernel.hpp"

namespace dem::kernel::DEM_KERNEL_TARGET {

double advance_spheres(const SphereChunk& c, double dt, double lambda) {
  const int n = c.n, n3 = 3 * n;
  // The per-element factors spread over the three components, and the walls' forces added to the
  // few spheres that touch one (any other sphere's wall force is +0, and row_force, a sum from +0,
  // is never -0, so leaving it out changes no bit).
  alignas(64) double rf[3 * kSphereChunkMax], mg[3 * kSphereChunkMax], dtm[3 * kSphereChunkMax],
      inv_i[3 * kSphereChunkMax], disp[3 * kSphereChunkMax];
  const double g0 = c.gravity[0], g1 = c.gravity[1], g2 = c.gravity[2];
  for (int i = 0; i < n; ++i) {
    const double m = c.mass[i], k = dt * c.inv_mass[i], ii = c.inv_inertia[3 * i];
    mg[3 * i] = m * g0, mg[3 * i + 1] = m * g1, mg[3 * i + 2] = m * g2;  // Eigen's m * g
    dtm[3 * i] = k, dtm[3 * i + 1] = k, dtm[3 * i + 2] = k;
    inv_i[3 * i] = ii, inv_i[3 * i + 1] = ii, inv_i[3 * i + 2] = ii;
  }
  for (int k = 0; k < n3; ++k) rf[k] = c.row_force[k];
  for (int w = 0; w < c.wall_count; ++w)
    for (int d = 0; d < 3; ++d) rf[3 * c.wall_element[w] + d] += c.wall_force[3 * w + d];
  const double *rt = c.row_torque, *ref = c.ref;
  double *v = c.velocity, *l = c.ang_mom, *w = c.omega, *x = c.position;
  double *force = c.force, *torque = c.torque, *sx = c.sph_pos, *sv = c.sph_vel, *sw = c.sph_omega;
#pragma omp simd
  for (int k = 0; k < n3; ++k) {
    // The resultants: gravity plus the sphere's force. Its torque is the sphere's own: the lever
    // arm about the centre of mass is zero.
    const double f = mg[k] + rf[k];
    const double t = rt[k];
    force[k] = f;
    torque[k] = t;
    // Cundall's local damping against the motion, then the leapfrog: velocity and angular
    // momentum at half steps, the position at full steps.
    const double vn = v[k] + dtm[k] * element_math::damped(f, v[k], lambda);
    const double ln = l[k] + dt * element_math::damped(t, w[k], lambda);
    const double xn = x[k] + dt * vn;
    const double wn = inv_i[k] * ln;
    v[k] = vn, l[k] = ln, x[k] = xn, w[k] = wn;
    sx[k] = xn, sv[k] = vn, sw[k] = wn;
    disp[k] = xn - ref[k];
  }
  // The orientations turn about the new omega, in lanes (one element per lane).
  static_assert(kSphereChunkMax <= kRotationLanes, "a chunk fits the spin tile");
  SpinTile spin;
  spin.n = n;
  to_lanes<4>(c.orientation, n, spin.q);
  to_lanes<3>(w, n, spin.w);
  spin_rotations(spin, dt);
  from_lanes<4>(spin.q, n, c.orientation);
  // The largest move in lanes, as the clump kernel takes it: a maximum of non-negative sums, the
  // same in any order.
  double max_d2 = 0.0;
#pragma omp simd reduction(max : max_d2)
  for (int i = 0; i < n; ++i) {
    const double d2 = disp[3 * i] * disp[3 * i] + disp[3 * i + 1] * disp[3 * i + 1] + disp[3 * i + 2] * disp[3 * i + 2];
    max_d2 = max_d2 < d2 ? d2 : max_d2;
  }
  return max_d2;
}

}  // namespace dem::kernel::DEM_KERNEL_TARGET
