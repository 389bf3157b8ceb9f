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

/// One sphere-sphere contact over one time step dt [s]. Positions [m], velocities [m/s], angular
/// velocities [rad/s] of the two spheres at this step. Updates the history (reset when apart) and
/// returns true with the forces when the spheres overlap.
__attribute__((always_inline)) inline bool sphere_sphere_force(const ContactParams& p, double dt, const Vec3& xi, const Vec3& xj, double ri,
                                double rj, const Vec3& vi, const Vec3& vj, const Vec3& wi, const Vec3& wj,
                                ContactHistory& h, PairForce& out) {
  const Vec3 d = xj - xi;
  const double dist2 = d.squaredNorm();
  const double rsum = ri + rj;
  if (dist2 >= rsum * rsum) {
    h.shear_force.setZero();
    return false;
  }
  const double dist = std::sqrt(dist2);
  const Vec3 n = d * (1.0 / dist);
  const double overlap = rsum - dist;
  const double kn = pair_normal_stiffness(p.contact_modulus, ri, rj);
  const double fn = kn * overlap;  // eq. 3, compression only

  // Lever arms from each centre to the contact point, the middle of the overlap.
  const double ai = ri - 0.5 * overlap;
  const double aj = rj - 0.5 * overlap;
  // Velocity of i relative to j at the contact point.
  const Vec3 vrel = (vi + wi.cross(ai * n)) - (vj + wj.cross(-aj * n));
  const Vec3 vt = vrel - vrel.dot(n) * n;

  Vec3 fs = h.shear_force;
  const double mag2 = fs.squaredNorm();
  if (mag2 > 0.0) {
    // Keep the stored force attached to the contact plane (objectivity): turn it with the pair's mean
    // spin about the normal (twist), bring it into the new plane (tilt: to first order, the rotation
    // from the old normal to the new one), then restore its magnitude so that a rigid rotation of the
    // pair never changes |F_s|.
    fs += (0.5 * dt * (wi + wj).dot(n)) * n.cross(fs);
    fs -= fs.dot(n) * n;
    const double new2 = fs.squaredNorm();
    if (new2 > 0.0) fs *= std::sqrt(mag2 / new2);
  }
  fs -= (p.stiffness_ratio * kn * dt) * vt;  // eq. 4: K_s = alpha K_n, opposes i's sliding
  const double cap = p.friction * fn;        // eq. 5
  const double fs2 = fs.squaredNorm();
  if (fs2 > cap * cap) fs *= cap / std::sqrt(fs2);

  h.shear_force = fs;
  out.force = fs - fn * n;
  // The contact point is xi + ai n (the middle of the overlap): only F_s has a moment about a centre.
  const Vec3 nxfs = n.cross(fs);
  out.torque_i = ai * nxfs;
  out.torque_j = aj * nxfs;
  out.normal_force = fn;
  return true;
}

/// Overlap-based frictionless wall force magnitude (eq. 6), >= 0, for a sphere of radius r [m] whose
/// centre is at signed distance gap [m] from the wall plane (positive on the inside).
inline double sphere_wall_force(double contact_modulus, double r, double gap) {
  const double overlap = r - gap;
  return overlap > 0.0 ? wall_normal_stiffness(contact_modulus, r) * overlap : 0.0;
}

}  // namespace dem
