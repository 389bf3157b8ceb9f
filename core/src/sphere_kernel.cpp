// Compiled once per target with DEM_KERNEL_TARGET set to its namespace and the target's -march
// (core/CMakeLists.txt); see sphere_kernel.hpp.
#include "sphere_kernel.hpp"

#include "element_math.hpp"

#ifndef DEM_KERNEL_TARGET
#error "DEM_KERNEL_TARGET names the target namespace (core/CMakeLists.txt)"
#endif

namespace dem::kernel::DEM_KERNEL_TARGET {

double advance_spheres(const SphereChunk& c, double dt, double lambda) {
  const int n3 = 3 * c.n;
  const double *rf = c.row_force, *fw = c.wall_force, *rt = c.row_torque, *mg = c.mass_gravity,
               *dtm = c.dt_inv_mass, *inv_i = c.inv_inertia, *ref = c.ref;
  double *v = c.velocity, *l = c.ang_mom, *w = c.omega, *x = c.position;
  double *force = c.force, *torque = c.torque, *sx = c.sph_pos, *sv = c.sph_vel, *sw = c.sph_omega, *disp = c.disp;
#pragma omp simd
  for (int k = 0; k < n3; ++k) {
    // The resultants: gravity plus the sphere's force (its wall force is +0 unless it touches a
    // wall, and a sum from +0 is never -0, so adding it then changes no bit). Its torque is the
    // sphere's own: the lever arm about the centre of mass is zero.
    const double f = mg[k] + (rf[k] + fw[k]);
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
  double max_d2 = 0.0;
  for (int i = 0; i < c.n; ++i) {
    const double d2 = disp[3 * i] * disp[3 * i] + disp[3 * i + 1] * disp[3 * i + 1] + disp[3 * i + 2] * disp[3 * i + 2];
    max_d2 = max_d2 < d2 ? d2 : max_d2;
  }
  return max_d2;
}

}  // namespace dem::kernel::DEM_KERNEL_TARGET
