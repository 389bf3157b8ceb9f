#pragma once
// The linear contact law with Coulomb friction of the paper (eqs. 1-6), as small inline functions so
// the pair loop stays one tight loop. Sphere-sphere contacts carry an incremental tangential force that
// is rotated with the contact plane; sphere-wall contacts are frictionless.
#include <cmath>

#include "dem/vec.hpp"

namespace dem {

/// Constants of the law derived once from the material.
struct ContactParams {
  double contact_modulus = 0.0;  ///< E_c [Pa]
  double stiffness_ratio = 0.0;  ///< alpha [-]
  double friction = 0.0;         ///< tan(phi_mu) [-]
};

/// Tangential history of one sphere-sphere contact (zero when the spheres are apart).
struct ContactHistory {
  Vec3 shear_force = Vec3::Zero();  ///< F_s acting on sphere i [N], in the contact plane
};

/// What a sphere-sphere contact applies: force on i (-force on j) and torques about each centre.
struct PairForce {
  Vec3 force = Vec3::Zero();     ///< on sphere i [N]
  Vec3 torque_i = Vec3::Zero();  ///< on sphere i about its centre [N m]
  Vec3 torque_j = Vec3::Zero();  ///< on sphere j about its centre [N m]
  double normal_force = 0.0;     ///< F_n >= 0 [N]
};

/// What the element pass needs of a pair after the pair loop: the reaction on sphere j. Sphere i's
/// share is summed in the pair loop itself, so only this is stored per listed pair.
struct PairReaction {
  Vec3 force = Vec3::Zero();     ///< on sphere i [N] (sphere j receives -force)
  Vec3 torque_j = Vec3::Zero();  ///< on sphere j about its centre [N m]
  double normal_force = 0.0;     ///< F_n >= 0 [N]; 0 when apart
};

/// Normal stiffness of a sphere-sphere contact: harmonic mean of k_n,i = E_c R_i (eq. 3).
inline double pair_normal_stiffness(double contact_modulus, double ri, double rj) {
  return contact_modulus * ri * rj / (ri + rj);
}

/// Normal stiffness of a sphere-wall contact, eq. 6: E_c R / 2.
inline double wall_normal_stiffness(double contact_modulus, double r) { return 0.5 * contact_modulus * r; }

/// The law on plain doubles, branch-free, so that the pair loop can run it on several pairs per
/// instruction (omp simd) and sphere_sphere_force can wrap it for single pairs: one law, two callers.
/// Inputs: centres x [m], radii r [m], velocities v [m/s] and angular velocities w [rad/s] of spheres
/// i and j; h the tangential force on i [N] (updated, +0 when apart). Outputs: force f on i [N],
/// torques ti, tj about each centre [N m], F_n [N]: all exactly +0 when the spheres do not overlap.
struct KernelSphere {
  double x, y, z, r, vx, vy, vz, wx, wy, wz;
};
struct KernelOut {
  double fx, fy, fz, tix, tiy, tiz, tjx, tjy, tjz, fn;
};
__attribute__((always_inline)) inline void contact_kernel(double ec, double alpha, double mu, double dt,
                                                          const KernelSphere& a, const KernelSphere& b, double& hx,
                                                          double& hy, double& hz, KernelOut& o) {
  const double dx = b.x - a.x, dy = b.y - a.y, dz = b.z - a.z;
  const double dist2 = dx * dx + dy * dy + dz * dz;
  const double rsum = a.r + b.r;
  const bool touching = dist2 < rsum * rsum;
  // Apart lanes compute on a harmless stand-in distance and are masked out at the end.
  const double dist = std::sqrt(touching ? dist2 : rsum * rsum);
  const double inv = 1.0 / dist;
  const double nx = dx * inv, ny = dy * inv, nz = dz * inv;
  const double overlap = rsum - dist;
  const double kn = ec * a.r * b.r / rsum;  // eq. 3: harmonic mean of E_c R_i and E_c R_j
  const double fn = kn * overlap;
  // Lever arms from each centre to the contact point, the middle of the overlap.
  const double ai = a.r - 0.5 * overlap, aj = b.r - 0.5 * overlap;
  // Velocity of i relative to j at the contact point: v + w x (arm), arm = ai n for i, -aj n for j.
  const double vrx = (a.vx + ai * (a.wy * nz - a.wz * ny)) - (b.vx - aj * (b.wy * nz - b.wz * ny));
  const double vry = (a.vy + ai * (a.wz * nx - a.wx * nz)) - (b.vy - aj * (b.wz * nx - b.wx * nz));
  const double vrz = (a.vz + ai * (a.wx * ny - a.wy * nx)) - (b.vz - aj * (b.wx * ny - b.wy * nx));
  const double vn = vrx * nx + vry * ny + vrz * nz;
  const double vtx = vrx - vn * nx, vty = vry - vn * ny, vtz = vrz - vn * nz;

  // Keep the stored force attached to the contact plane (objectivity): turn it with the pair's mean
  // spin about the normal (twist), bring it into the new plane (tilt: to first order, the rotation
  // from the old normal to the new one), then restore its magnitude so that a rigid rotation of the
  // pair never changes |F_s|.
  double sx = hx, sy = hy, sz = hz;
  const double mag2 = sx * sx + sy * sy + sz * sz;
  const double twist = 0.5 * dt * ((a.wx + b.wx) * nx + (a.wy + b.wy) * ny + (a.wz + b.wz) * nz);
  const double rx = sx + twist * (ny * sz - nz * sy);
  const double ry = sy + twist * (nz * sx - nx * sz);
  const double rz = sz + twist * (nx * sy - ny * sx);
  const double rn = rx * nx + ry * ny + rz * nz;
  sx = rx - rn * nx;
  sy = ry - rn * ny;
  sz = rz - rn * nz;
  const double new2 = sx * sx + sy * sy + sz * sz;
  const double keep = new2 > 0.0 ? std::sqrt(mag2 / (new2 > 0.0 ? new2 : 1.0)) : 1.0;
  // eq. 4: increment K_s dd_s with K_s = alpha K_n, opposing i's sliding.
  const double ks_dt = alpha * kn * dt;
  sx = keep * sx - ks_dt * vtx;
  sy = keep * sy - ks_dt * vty;
  sz = keep * sz - ks_dt * vtz;
  // eq. 5: Coulomb cap.
  const double cap = mu * fn;
  const double fs2 = sx * sx + sy * sy + sz * sz;
  const double slide = fs2 > cap * cap ? cap / std::sqrt(fs2 > 0.0 ? fs2 : 1.0) : 1.0;
  sx *= slide;
  sy *= slide;
  sz *= slide;

  // Apart lanes get exact zeros (+0, never -0): what a pair that never touched has, so that a
  // zero adds nothing to any sum (sums from +0 are never -0) and a history restarts from +0. The
  // force is then +0 - (+0 n) = +0 already; the torques a (n x +0) may be -0, so they are selected.
  hx = touching ? sx : 0.0;
  hy = touching ? sy : 0.0;
  hz = touching ? sz : 0.0;
  o.fn = touching ? fn : 0.0;
  o.fx = hx - o.fn * nx;
  o.fy = hy - o.fn * ny;
  o.fz = hz - o.fn * nz;
  // Only F_s has a moment about a centre: a n x F_s, with the contact point at a from the centre.
  const double mx = ny * hz - nz * hy, my = nz * hx - nx * hz, mz = nx * hy - ny * hx;
  o.tix = touching ? ai * mx : 0.0;
  o.tiy = touching ? ai * my : 0.0;
  o.tiz = touching ? ai * mz : 0.0;
  o.tjx = touching ? aj * mx : 0.0;
  o.tjy = touching ? aj * my : 0.0;
  o.tjz = touching ? aj * mz : 0.0;
}

/// One sphere-sphere contact over one time step dt [s]. Positions [m], velocities [m/s], angular
/// velocities [rad/s] of the two spheres at this step. Updates the history (reset when apart) and
/// returns true with the forces when the spheres overlap.
inline bool sphere_sphere_force(const ContactParams& p, double dt, const Vec3& xi, const Vec3& xj, double ri,
                                double rj, const Vec3& vi, const Vec3& vj, const Vec3& wi, const Vec3& wj,
                                ContactHistory& h, PairForce& out) {
  const KernelSphere a{xi[0], xi[1], xi[2], ri, vi[0], vi[1], vi[2], wi[0], wi[1], wi[2]};
  const KernelSphere b{xj[0], xj[1], xj[2], rj, vj[0], vj[1], vj[2], wj[0], wj[1], wj[2]};
  KernelOut o;
  contact_kernel(p.contact_modulus, p.stiffness_ratio, p.friction, dt, a, b, h.shear_force[0], h.shear_force[1],
                 h.shear_force[2], o);
  out.force = Vec3(o.fx, o.fy, o.fz);
  out.torque_i = Vec3(o.tix, o.tiy, o.tiz);
  out.torque_j = Vec3(o.tjx, o.tjy, o.tjz);
  out.normal_force = o.fn;
  return o.fn > 0.0;
}

/// Overlap-based frictionless wall force magnitude (eq. 6), >= 0, for a sphere of radius r [m] whose
/// centre is at signed distance gap [m] from the wall plane (positive on the inside).
inline double sphere_wall_force(double contact_modulus, double r, double gap) {
  const double overlap = r - gap;
  return overlap > 0.0 ? wall_normal_stiffness(contact_modulus, r) * overlap : 0.0;
}

}  // namespace dem
