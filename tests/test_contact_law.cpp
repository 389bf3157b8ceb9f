// Tests of the linear contact law with Coulomb friction (DESIGN.md 3, paper eqs. 1-6), driven with
// prescribed kinematics through dem::sphere_sphere_force / dem::sphere_wall_force, and through
// dem::Simulation where the wiring (sign conventions, torques, stiffness) matters.
//
// Every comparison is against a closed-form answer; each tolerance states why it is what it is.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <numbers>

#include "dem/contact_law.hpp"
#include "dem/element_template.hpp"
#include "dem/material.hpp"
#include "dem/simulation.hpp"
#include "dem/walls.hpp"

namespace {

using dem::ContactHistory;
using dem::ContactParams;
using dem::PairForce;
using dem::Vec3;

constexpr double kPi = std::numbers::pi;
constexpr double kEc = 800e6;      // E_c [Pa]
constexpr double kAlpha = 0.3;     // alpha [-] (not the default, so K_s = alpha K_n is really tested)
constexpr double kPhiDeg = 25.0;   // phi_mu [deg]
constexpr double kRi = 1.0e-3;     // [m]
constexpr double kRj = 1.5e-3;     // [m]

ContactParams params() {
  ContactParams p;
  p.contact_modulus = kEc;
  p.stiffness_ratio = kAlpha;
  p.friction = std::tan(kPhiDeg * kPi / 180.0);
  return p;
}

// A unit vector perpendicular to n.
Vec3 perpendicular(const Vec3& n) {
  const Vec3 trial = std::abs(n.x()) < 0.9 ? Vec3::UnitX() : Vec3::UnitY();
  return n.cross(trial).normalized();
}

double angle_between(const Vec3& a, const Vec3& b) { return std::atan2(a.cross(b).norm(), a.dot(b)); }

// An oblique contact normal (not along a coordinate axis), so no component-wise accident can pass.
const Vec3 kNormal = Vec3(1.0, 2.0, -0.5).normalized();

// ------------------------------------------------------------------------------------------- normal

TEST(ContactLaw, NormalStiffnessIsHarmonicMeanEq3) {
  const double kn = dem::pair_normal_stiffness(kEc, kRi, kRj);
  // eq. 3: K_n = k_i k_j / (k_i + k_j) with k = E_c R. Same formula up to re-association of the
  // products: a few ulps, 1e-14 relative.
  const double ki = kEc * kRi, kj = kEc * kRj;
  EXPECT_NEAR(kn, ki * kj / (ki + kj), 1e-14 * kn);
  EXPECT_NEAR(kn, 1.0 / (1.0 / ki + 1.0 / kj), 1e-14 * kn);
  EXPECT_NEAR(kn, kEc * kRi * kRj / (kRi + kRj), 1e-14 * kn);

  // Through the force function: F_n = K_n d_n for several overlaps, force on i is -F_n n (pushes i away
  // from j), and nothing tangential on a first, sliding-free contact step.
  const ContactParams p = params();
  for (double overlap : {1e-7, 1e-6, 1e-5, 5e-5}) {
    const Vec3 xi(0.1, -0.2, 0.3);
    const Vec3 xj = xi + (kRi + kRj - overlap) * kNormal;
    ContactHistory h;
    PairForce out;
    ASSERT_TRUE(dem::sphere_sphere_force(p, 1e-7, xi, xj, kRi, kRj, Vec3::Zero(), Vec3::Zero(), Vec3::Zero(),
                                         Vec3::Zero(), h, out));
    // The law recomputes the overlap as (R_i + R_j) - |x_j - x_i| from centres at |x| ~ 0.37 m: each
    // rounding of a coordinate is ~eps * 0.37 = 8e-17 m, so the overlap is good to ~5e-16 m absolute
    // (5e-9 relative at the smallest overlap 1e-7 m), plus 1e-12 relative for the product K_n d_n.
    EXPECT_NEAR(out.normal_force, kn * overlap, kn * (1e-12 * overlap + 5e-16)) << "overlap " << overlap;
    EXPECT_NEAR((out.force + out.normal_force * kNormal).norm(), 0.0, 1e-12 * out.normal_force);
    EXPECT_DOUBLE_EQ(h.shear_force.norm(), 0.0);
  }

  // Linearity: the secant slope between two overlaps is K_n (1e-9 relative: the two forces carry the
  // cancellation error above, amplified by d2/(d2-d1) = 2).
  auto fn_at = [&](double overlap) {
    ContactHistory h;
    PairForce out;
    dem::sphere_sphere_force(p, 1e-7, Vec3::Zero(), (kRi + kRj - overlap) * kNormal, kRi, kRj, Vec3::Zero(),
                             Vec3::Zero(), Vec3::Zero(), Vec3::Zero(), h, out);
    return out.normal_force;
  };
  const double slope = (fn_at(2e-5) - fn_at(1e-5)) / 1e-5;
  EXPECT_NEAR(slope, kn, 1e-9 * kn);
}

TEST(ContactLaw, NoTensionAndHistoryResetWhenApart) {
  const ContactParams p = params();
  const double dt = 1e-7;
  const Vec3 t = perpendicular(kNormal);
  ContactHistory h;
  PairForce out;
  // Load a tangential force at overlap 1e-5.
  const Vec3 xj = (kRi + kRj - 1e-5) * kNormal;
  for (int k = 0; k < 5; ++k)
    ASSERT_TRUE(dem::sphere_sphere_force(p, dt, Vec3::Zero(), xj, kRi, kRj, 0.01 * t, Vec3::Zero(), Vec3::Zero(),
                                         Vec3::Zero(), h, out));
  ASSERT_GT(h.shear_force.norm(), 0.0);

  // Separated by a hair, or just touching (distance == R_i + R_j): no force at all, history cleared.
  for (double gap : {1e-9, 0.0}) {
    ContactHistory hh = h;
    PairForce o;
    o.normal_force = -1.0;  // must not be written as a "force" when apart
    EXPECT_FALSE(dem::sphere_sphere_force(p, dt, Vec3::Zero(), (kRi + kRj + gap) * Vec3::UnitX(), kRi, kRj,
                                          0.01 * t, Vec3::Zero(), Vec3::Zero(), Vec3::Zero(), hh, o))
        << "gap " << gap;
    EXPECT_EQ(hh.shear_force.norm(), 0.0);
  }

  // Apart then back in contact: the old tangential force is forgotten; the first step gives only
  // -K_s dt v_t (exact arithmetic up to a few ulps: 1e-12 relative).
  EXPECT_FALSE(dem::sphere_sphere_force(p, dt, Vec3::Zero(), 2.0 * xj, kRi, kRj, 0.01 * t, Vec3::Zero(),
                                        Vec3::Zero(), Vec3::Zero(), h, out));
  ASSERT_TRUE(dem::sphere_sphere_force(p, dt, Vec3::Zero(), xj, kRi, kRj, 0.01 * t, Vec3::Zero(), Vec3::Zero(),
                                       Vec3::Zero(), h, out));
  const double ks = kAlpha * dem::pair_normal_stiffness(kEc, kRi, kRj);
  const Vec3 expected = -ks * dt * 0.01 * t;
  EXPECT_NEAR((h.shear_force - expected).norm(), 0.0, 1e-12 * expected.norm());
}

TEST(ContactLaw, WallStiffnessEq6) {
  const double r = 1.3e-3;
  const double kw = kEc * r / 2.0;  // eq. 6
  EXPECT_NEAR(dem::wall_normal_stiffness(kEc, r), kw, 1e-15 * kw);
  for (double overlap : {1e-8, 1e-6, 3e-5}) {
    // Overlap recomputed as r - gap: cancellation eps * r / overlap (<= 3e-11 at 1e-8): 1e-10.
    EXPECT_NEAR(dem::sphere_wall_force(kEc, r, r - overlap), kw * overlap, 1e-10 * kw * overlap);
  }
  // No tension: touching or apart gives exactly zero.
  EXPECT_EQ(dem::sphere_wall_force(kEc, r, r), 0.0);
  EXPECT_EQ(dem::sphere_wall_force(kEc, r, 2.0 * r), 0.0);
  // Slope between two overlaps (1e-9: cancellation in both values, see above).
  const double slope = (dem::sphere_wall_force(kEc, r, r - 2e-5) - dem::sphere_wall_force(kEc, r, r - 1e-5)) / 1e-5;
  EXPECT_NEAR(slope, kw, 1e-9 * kw);
}

// --------------------------------------------------------------------------------------- tangential

// (3) Constant normal force, constant tangential relative velocity: elastic branch of slope
// K_s = alpha K_n per unit tangential displacement, then Coulomb sliding at exactly tan(phi) F_n,
// the force always opposing i's motion relative to j. Then reversal: elastic unloading at K_s.
TEST(ContactLaw, TangentialLoadingElasticThenSliding) {
  const ContactParams p = params();
  const double dt = 1e-7;                     // [s]
  const double overlap = 1e-5;                // [m]
  const Vec3 xi(0.01, 0.02, -0.03);
  const Vec3 xj = xi + (kRi + kRj - overlap) * kNormal;
  const Vec3 t = (perpendicular(kNormal) + 0.3 * kNormal.cross(perpendicular(kNormal))).normalized();
  const double speed = 0.02;                  // [m/s], of i relative to j, tangential
  // Put the motion on both spheres (i forward, j backward) so both velocities enter vrel.
  const Vec3 vi = 0.4 * speed * t, vj = -0.6 * speed * t;

  const double kn = dem::pair_normal_stiffness(kEc, kRi, kRj);
  const double ks = kAlpha * kn;
  const double fn = kn * overlap;
  const double cap = p.friction * fn;
  const double step_disp = speed * dt;  // tangential displacement per step [m]
  const int steps_to_cap = static_cast<int>(std::ceil(cap / (ks * step_disp)));
  ASSERT_GT(steps_to_cap, 100);  // the elastic branch is resolved by many steps

  ContactHistory h;
  PairForce out;
  int elastic_checked = 0, sliding_checked = 0;
  double max_elastic_err = 0.0, max_slide_err = 0.0;
  for (int k = 1; k <= 2 * steps_to_cap; ++k) {
    ASSERT_TRUE(dem::sphere_sphere_force(p, dt, xi, xj, kRi, kRj, vi, vj, Vec3::Zero(), Vec3::Zero(), h, out));
    // Normal force constant (overlap fixed): cancellation in the overlap, 1e-10 relative.
    ASSERT_NEAR(out.normal_force, fn, 1e-10 * fn);
    const Vec3 fs = h.shear_force;  // tangential force on i
    // The force on i is F_s - F_n n; n is recomputed from positions, rounding ~1e-15 rad: 1e-13 F_n.
    ASSERT_NEAR((out.force - (fs - out.normal_force * kNormal)).norm(), 0.0, 1e-13 * fn);
    // F_s lies in the contact plane (rounding of n only, 1e-12 relative).
    ASSERT_NEAR(fs.dot(kNormal), 0.0, 1e-12 * fs.norm());
    // It opposes the motion of i relative to j: antiparallel to t (angle ~ rounding, 1e-9 rad).
    ASSERT_LT(angle_between(fs, -t), 1e-9) << "step " << k;
    const double elastic = ks * step_disp * k;  // K_s * accumulated tangential displacement
    if (elastic < cap * (1.0 - 1e-9)) {
      // Elastic branch: |F_s| = K_s u_s, within 1e-9 relative (k summed increments of rounding).
      max_elastic_err = std::max(max_elastic_err, std::abs(fs.norm() - elastic) / elastic);
      ASSERT_NEAR(fs.norm(), elastic, 1e-9 * elastic) << "step " << k;
      ++elastic_checked;
    } else if (elastic > cap * (1.0 + 1e-9)) {
      // Sliding: exactly the Coulomb cap tan(phi) F_n (1e-12: a rescale by cap/|F_s|).
      max_slide_err = std::max(max_slide_err, std::abs(fs.norm() - cap) / cap);
      ASSERT_NEAR(fs.norm(), cap, 1e-12 * cap) << "step " << k;
      ++sliding_checked;
    }
  }
  EXPECT_GT(elastic_checked, 100);
  EXPECT_GT(sliding_checked, 100);
  std::printf("  elastic |Fs| max rel err %.2e, sliding |Fs| max rel err %.2e (%d steps to cap)\n",
              max_elastic_err, max_slide_err, steps_to_cap);

  // Reversal: the force unloads elastically from the cap with the same slope K_s, passes zero and
  // ends up sliding the other way (opposing the new motion).
  for (int k = 1; k <= 2 * steps_to_cap; ++k) {
    ASSERT_TRUE(dem::sphere_sphere_force(p, dt, xi, xj, kRi, kRj, -vi, -vj, Vec3::Zero(), Vec3::Zero(), h, out));
    const Vec3 fs = h.shear_force;
    const double signed_fs = fs.dot(-t);  // + while still pointing as in the loading
    const double expected = std::max(cap - ks * step_disp * k, -cap);
    // 1e-9 * cap: accumulated rounding of k increments, as in the loading branch.
    ASSERT_NEAR(signed_fs, expected, 1e-9 * cap) << "reversal step " << k;
  }
  EXPECT_NEAR(h.shear_force.dot(t), cap, 1e-12 * cap);  // now opposes the -t motion, at the cap
}

// The tangential velocity at the contact includes the spins, with the lever arm from each centre to
// the middle of the overlap: a_i = R_i - d_n/2, a_j = R_j - d_n/2.
TEST(ContactLaw, SpinContributesWithMidOverlapLever) {
  const ContactParams p = params();
  const double dt = 1e-7, overlap = 2e-5;
  const Vec3 xj = (kRi + kRj - overlap) * kNormal;
  const Vec3 wi = 30.0 * perpendicular(kNormal) + 50.0 * kNormal;    // the normal part does not slide
  const Vec3 wj = -20.0 * kNormal.cross(perpendicular(kNormal)) + 10.0 * kNormal;
  const double ai = kRi - 0.5 * overlap, aj = kRj - 0.5 * overlap;
  const Vec3 vrel = wi.cross(ai * kNormal) - wj.cross(-aj * kNormal);  // of i relative to j at c
  const double ks = kAlpha * dem::pair_normal_stiffness(kEc, kRi, kRj);
  ContactHistory h;
  PairForce out;
  ASSERT_TRUE(dem::sphere_sphere_force(p, dt, Vec3::Zero(), xj, kRi, kRj, Vec3::Zero(), Vec3::Zero(), wi, wj, h, out));
  const Vec3 expected = -ks * dt * vrel;
  // 1e-9 relative: rounding of the normal (1e-16) times lever; a wrong lever (R instead of R - d/2)
  // would be off by d/(2R) = 1e-2 or more.
  EXPECT_NEAR((h.shear_force - expected).norm(), 0.0, 1e-9 * expected.norm());
}

// When F_n drops while sliding, the cap follows F_n at once.
TEST(ContactLaw, FrictionCapFollowsNormalForce) {
  const ContactParams p = params();
  const double dt = 1e-7;
  const Vec3 t = perpendicular(kNormal);
  ContactHistory h;
  PairForce out;
  const double kn = dem::pair_normal_stiffness(kEc, kRi, kRj);
  for (int k = 0; k < 20000; ++k)
    dem::sphere_sphere_force(p, dt, Vec3::Zero(), (kRi + kRj - 2e-5) * kNormal, kRi, kRj, 0.05 * t, Vec3::Zero(),
                             Vec3::Zero(), Vec3::Zero(), h, out);
  ASSERT_NEAR(h.shear_force.norm(), p.friction * kn * 2e-5, 1e-9 * p.friction * kn * 2e-5);  // sliding
  // Unload to half the overlap with no tangential motion: |F_s| = tan(phi) K_n d_n/2 (1e-9: overlap
  // cancellation, see NormalStiffness).
  dem::sphere_sphere_force(p, dt, Vec3::Zero(), (kRi + kRj - 1e-5) * kNormal, kRi, kRj, Vec3::Zero(), Vec3::Zero(),
                           Vec3::Zero(), Vec3::Zero(), h, out);
  EXPECT_NEAR(h.shear_force.norm(), p.friction * kn * 1e-5, 1e-9 * p.friction * kn * 1e-5);
  EXPECT_LT(angle_between(h.shear_force, -t), 1e-9);
}

TEST(ContactLaw, TorquesAboutCentresFromMidOverlapPoint) {
  const ContactParams p = params();
  const double dt = 1e-7, overlap = 3e-5;
  const Vec3 xi(0.5e-3, -0.2e-3, 0.1e-3);
  const Vec3 xj = xi + (kRi + kRj - overlap) * kNormal;
  const Vec3 t = perpendicular(kNormal);
  ContactHistory h;
  PairForce out;
  for (int k = 0; k < 50; ++k)
    ASSERT_TRUE(dem::sphere_sphere_force(p, dt, xi, xj, kRi, kRj, 0.03 * t, Vec3::Zero(), Vec3(1, 2, 3),
                                         Vec3(-3, 1, 0.5), h, out));
  ASSERT_GT((out.force + out.normal_force * kNormal).norm(), 0.0);  // a real tangential force
  const Vec3 c = xi + (kRi - 0.5 * overlap) * kNormal;  // middle of the overlap
  // Equivalently c = x_j - (R_j - d/2) n: check that the point is the same from both sides.
  ASSERT_NEAR((c - (xj - (kRj - 0.5 * overlap) * kNormal)).norm(), 0.0, 1e-17);
  const Vec3 ti = (c - xi).cross(out.force);
  const Vec3 tj = (c - xj).cross(-out.force);  // j receives -F
  // Lever errors of ~1e-17 m (above) over levers of ~1e-3 m: 1e-13 * |r| |F|.
  const double scale = kRj * out.force.norm();
  const Vec3 law_ti = out.torque_i, law_tj = out.torque_j;
  EXPECT_NEAR((law_ti - ti).norm(), 0.0, 1e-13 * scale);
  EXPECT_NEAR((law_tj - tj).norm(), 0.0, 1e-13 * scale);
  // The normal part of the force has no moment about either centre; the tangential part gives
  // a_i n x F_s and a_j n x F_s (F_s = h.shear_force, a = R - d/2).
  EXPECT_NEAR(law_ti.dot(kNormal), 0.0, 1e-13 * scale);
  const Vec3 nxfs = kNormal.cross(h.shear_force);
  EXPECT_NEAR((law_ti - (kRi - 0.5 * overlap) * nxfs).norm(), 0.0, 1e-13 * scale);
  EXPECT_NEAR((law_tj - (kRj - 0.5 * overlap) * nxfs).norm(), 0.0, 1e-13 * scale);
}

// ------------------------------------------------------------------------------------- objectivity

struct ObjectivityResult {
  double max_mag_err;       // max over steps of | |F_s| - |F_s0| | / |F_s0|
  double max_normal_comp;   // max over steps of |F_s . n| / |F_s|
  double final_angle_err;   // angle between F_s and the rigidly rotated F_s0 at the end [rad]
  double final_rotation;    // angle of F_s0 vs F_s at the end: how far it really turned [rad]
};

// (11) A loaded contact rotated rigidly about an oblique axis through the contact point by `steps`
// steps of `dtheta` radians: both centres rotated exactly, both spheres spinning with the same omega,
// centre velocities omega x (x - c) so the relative velocity at the contact is zero.
ObjectivityResult rotate_loaded_contact(double dtheta, double total_angle) {
  const ContactParams p = params();
  const double dt = 1e-7;
  const double overlap = 1e-5;
  const Vec3 n0 = kNormal;
  const Vec3 xi0(0.2e-3, 0.1e-3, -0.3e-3);
  const Vec3 xj0 = xi0 + (kRi + kRj - overlap) * n0;
  const Vec3 c = xi0 + (kRi - 0.5 * overlap) * n0;
  const Vec3 t = (perpendicular(n0) - 0.7 * n0.cross(perpendicular(n0))).normalized();

  // Build up F_s (well below the cap) with a few tangential steps.
  ContactHistory h;
  PairForce out;
  for (int k = 0; k < 50; ++k)
    dem::sphere_sphere_force(p, dt, xi0, xj0, kRi, kRj, 1.0 * t, Vec3::Zero(), Vec3::Zero(), Vec3::Zero(), h, out);
  const Vec3 fs0 = h.shear_force;
  const double cap = p.friction * dem::pair_normal_stiffness(kEc, kRi, kRj) * overlap;
  EXPECT_LT(fs0.norm(), 0.8 * cap);
  EXPECT_GT(fs0.norm(), 0.05 * cap);

  // Oblique axis: components along n (twist) and across it (tilt).
  const Vec3 axis = (0.6 * n0 + 0.8 * perpendicular(n0) + 0.3 * t).normalized();
  const Vec3 omega = (dtheta / dt) * axis;
  const int steps = static_cast<int>(std::lround(total_angle / dtheta));
  ObjectivityResult r{0.0, 0.0, 0.0, 0.0};
  for (int k = 1; k <= steps; ++k) {
    const Eigen::AngleAxisd rot(k * dtheta, axis);
    const Vec3 xi = c + rot * (xi0 - c);
    const Vec3 xj = c + rot * (xj0 - c);
    const Vec3 vi = omega.cross(xi - c), vj = omega.cross(xj - c);
    EXPECT_TRUE(dem::sphere_sphere_force(p, dt, xi, xj, kRi, kRj, vi, vj, omega, omega, h, out));
    const Vec3 n = (xj - xi).normalized();
    const Vec3 fs = h.shear_force;
    r.max_mag_err = std::max(r.max_mag_err, std::abs(fs.norm() - fs0.norm()) / fs0.norm());
    r.max_normal_comp = std::max(r.max_normal_comp, std::abs(fs.dot(n)) / fs.norm());
  }
  const Eigen::AngleAxisd rot(steps * dtheta, axis);
  r.final_angle_err = angle_between(h.shear_force, rot * fs0);
  r.final_rotation = angle_between(h.shear_force, fs0);
  return r;
}

TEST(ContactLaw, ObjectivityUnderRigidRotationOfThePair) {
  const double total = 0.5 * kPi;  // 90 degrees
  const ObjectivityResult a = rotate_loaded_contact(1e-3, total);
  std::printf("  dtheta 1e-3: |Fs| err %.2e, Fs.n/|Fs| %.2e, direction err %.3e rad (turned %.3f rad)\n",
              a.max_mag_err, a.max_normal_comp, a.final_angle_err, a.final_rotation);
  // |F_s| is restored after each rotation: only rounding (and relative velocity ~1e-16): 1e-9.
  EXPECT_LT(a.max_mag_err, 1e-9);
  // F_s is projected on the contact plane each step: rounding only, 1e-9.
  EXPECT_LT(a.max_normal_comp, 1e-9);
  // The force really turned (a law that kept F_s fixed in space would fail the next check by ~1 rad).
  EXPECT_GT(a.final_rotation, 0.5);
  // Direction follows the rigid rotation. The update is first order per step (tilt from the two
  // normals, twist from the mean spin about the new normal), so the error per step is O(dtheta^2) and
  // the accumulated error O(total * dtheta) ~ 1.6e-3 rad for dtheta = 1e-3: allow 2e-3 rad.
  EXPECT_LT(a.final_angle_err, 2e-3);

  // Halving the step must not make it worse (first-order convergence or better: error at dtheta/2 at
  // most 0.6x the error at dtheta, or below rounding-level 1e-9 rad).
  const ObjectivityResult b = rotate_loaded_contact(0.5e-3, total);
  std::printf("  dtheta 5e-4: direction err %.3e rad\n", b.final_angle_err);
  EXPECT_LT(b.max_mag_err, 1e-9);
  EXPECT_LT(b.max_normal_comp, 1e-9);
  EXPECT_TRUE(b.final_angle_err <= 0.6 * a.final_angle_err || b.final_angle_err < 1e-9)
      << a.final_angle_err << " -> " << b.final_angle_err;
}

// --------------------------------------------------------------------------------- via Simulation

dem::Material sim_material() {
  dem::Material m;
  m.contact_modulus = kEc;
  m.stiffness_ratio = kAlpha;
  m.friction_deg = kPhiDeg;
  m.density = 2650.0;
  m.local_damping = 0.0;
  return m;
}

// Two prescribed 1R spheres at rest with a fixed overlap: the element forces are +-K_n d_n n (eq. 3).
TEST(ContactLawSimulation, StaticPairForceEq3) {
  dem::Simulation sim(sim_material());
  const int t1 = sim.add_template(dem::ElementTemplate::standard(1, 0.0));
  const double overlap = 1e-5;
  const Vec3 xi(0.0, 0.0, 0.0);
  const Vec3 xj = xi + (kRi + kRj - overlap) * kNormal;
  const int a = sim.add_element(t1, kRi, xi);
  const int b = sim.add_element(t1, kRj, xj);
  sim.set_prescribed(a, true);
  sim.set_prescribed(b, true);
  sim.set_time_step(1e-7);
  sim.step(3);
  ASSERT_EQ(sim.sphere_contact_count(), 1);
  const double fn = dem::pair_normal_stiffness(kEc, kRi, kRj) * overlap;
  // Overlap cancellation (see NormalStiffnessIsHarmonicMeanEq3): 1e-10 relative.
  EXPECT_NEAR((sim.forces()[a] - (-fn * kNormal)).norm(), 0.0, 1e-10 * fn);
  EXPECT_NEAR((sim.forces()[b] - (fn * kNormal)).norm(), 0.0, 1e-10 * fn);
  EXPECT_NEAR(sim.torques()[a].norm(), 0.0, 1e-12 * fn * kRi);
  // Prescribed elements at rest stay at rest.
  EXPECT_EQ(sim.positions()[a], xi);
  EXPECT_EQ(sim.velocities()[b], Vec3::Zero());
}

// A prescribed sphere overlapping the low x wall of a box: force E_c R / 2 * d_n along +x (eq. 6).
TEST(ContactLawSimulation, StaticWallForceEq6) {
  dem::Simulation sim(sim_material());
  const int t1 = sim.add_template(dem::ElementTemplate::standard(1, 0.0));
  sim.set_walls(dem::WallBox(Vec3(0, 0, 0), Vec3(0.02, 0.02, 0.02)));
  const double r = 1.2e-3, overlap = 2e-5;
  const int e = sim.add_element(t1, r, Vec3(r - overlap, 0.01, 0.01));
  sim.set_prescribed(e, true);
  sim.set_time_step(1e-7);
  sim.step(2);
  ASSERT_EQ(sim.wall_contact_count(), 1);
  const double f = kEc * r / 2.0 * overlap;
  // Overlap cancellation r - gap: 1e-10 relative.
  EXPECT_NEAR((sim.forces()[e] - f * Vec3::UnitX()).norm(), 0.0, 1e-10 * f);
  EXPECT_NEAR(sim.walls().wall(0, 0).force, f, 1e-10 * f);
  EXPECT_NEAR(sim.walls().wall(0, 0).stiffness, kEc * r / 2.0, 1e-14 * kEc * r);
  EXPECT_NEAR(sim.torques()[e].norm(), 0.0, 1e-14 * f * r);  // frictionless wall, no moment
}

// Sphere i spins in place against sphere j at rest (both prescribed, centres fixed): the tangential
// force grows by K_s a_i omega dt per step, then slides at tan(phi) F_n; the element torques are
// a_i n x F_s and a_j n x F_s and oppose the spin of i; the forces are equal and opposite.
TEST(ContactLawSimulation, SpinDrivenShearAndTorquesThroughSimulation) {
  dem::Simulation sim(sim_material());
  const int t1 = sim.add_template(dem::ElementTemplate::standard(1, 0.0));
  const double overlap = 1e-5, dt = 1e-7;
  const Vec3 n = Vec3::UnitX();
  const int a = sim.add_element(t1, kRi, Vec3::Zero());
  const int b = sim.add_element(t1, kRj, (kRi + kRj - overlap) * n);
  const Vec3 spin = 40.0 * Vec3::UnitZ();  // [rad/s], perpendicular to n: no twist
  sim.set_angular_velocity(a, spin);
  sim.set_prescribed(a, true);
  sim.set_prescribed(b, true);
  sim.set_time_step(dt);

  const double kn = dem::pair_normal_stiffness(kEc, kRi, kRj);
  const double ks = kAlpha * kn, fn = kn * overlap, cap = std::tan(kPhiDeg * kPi / 180.0) * fn;
  const double ai = kRi - 0.5 * overlap, aj = kRj - 0.5 * overlap;
  const Vec3 vc = spin.cross(ai * n);  // velocity of i's surface at the contact point
  const double per_step = ks * vc.norm() * dt;
  const int to_cap = static_cast<int>(cap / per_step);
  ASSERT_GT(to_cap, 50);
  for (int k = 1; k <= 2 * to_cap; ++k) {
    sim.step();
    ASSERT_EQ(sim.sphere_contact_count(), 1);
    const Vec3 fa = sim.forces()[a], fb = sim.forces()[b];
    ASSERT_NEAR((fa + fb).norm(), 0.0, 1e-15 * fn);  // action = reaction (exact negation)
    const Vec3 fs = fa + fn * n;
    const double expected = std::min(per_step * k, cap);
    // Elastic: k summed increments, 1e-9 relative; sliding: rescaled to the cap, 1e-10 (overlap
    // cancellation in F_n, see StaticPairForceEq3).
    if (std::abs(per_step * k - cap) > 1e-6 * cap) {
      ASSERT_NEAR(fs.norm(), expected, 1e-9 * expected) << "step " << k;
    }
    ASSERT_LT(angle_between(fs, -vc), 1e-9) << "F_s opposes i's surface motion, step " << k;
    // Torques about the centres (the centre is the centre of mass for 1R): a n x F_s.
    ASSERT_NEAR((sim.torques()[a] - ai * n.cross(fs)).norm(), 0.0, 1e-10 * kRi * fs.norm());
    ASSERT_NEAR((sim.torques()[b] - aj * n.cross(fs)).norm(), 0.0, 1e-10 * kRj * fs.norm());
    ASSERT_LT(sim.torques()[a].dot(spin), 0.0);  // friction brakes the spin of i
  }
  EXPECT_EQ(sim.angular_velocities()[a], spin);  // prescribed: kept despite the braking torque
}

// Objectivity through Simulation, pure twist: two prescribed 1R spheres with fixed centres, loaded
// tangentially, then both spinning about the contact normal at the same rate. The pair turns rigidly
// about the line of centres, so F_s must turn with it: F_s(t) = rot(n, Omega t) F_s(0), |F_s| fixed.
TEST(ContactLawSimulation, TwistOfLoadedContactFollowsCommonSpinAboutNormal) {
  dem::Simulation sim(sim_material());
  const int t1 = sim.add_template(dem::ElementTemplate::standard(1, 0.0));
  const double overlap = 1e-5, dt = 1e-7;
  const Vec3 n = Vec3(1.0, 1.0, 0.0).normalized();
  const int a = sim.add_element(t1, kRi, Vec3::Zero());
  const int b = sim.add_element(t1, kRj, (kRi + kRj - overlap) * n);
  sim.set_prescribed(a, true);
  sim.set_prescribed(b, true);
  sim.set_time_step(dt);
  // Load: spin a about z (perpendicular to n) for 1000 steps, below the cap.
  sim.set_angular_velocity(a, 40.0 * Vec3::UnitZ());
  sim.step(1000);
  const double fn = dem::pair_normal_stiffness(kEc, kRi, kRj) * overlap;
  const double cap = std::tan(kPhiDeg * kPi / 180.0) * fn;
  ASSERT_EQ(sim.sphere_contact_count(), 1);
  const Vec3 fs0 = sim.forces()[a] + fn * n;
  ASSERT_GT(fs0.norm(), 0.1 * cap);
  ASSERT_LT(fs0.norm(), 0.9 * cap);
  // Twist: both spin at Omega about n, Omega dt = 1e-3 rad, for 90 degrees.
  const double dtheta = 1e-3;
  const Vec3 omega = (dtheta / dt) * n;
  sim.set_angular_velocity(a, omega);
  sim.set_angular_velocity(b, omega);
  const int steps = static_cast<int>(std::lround(0.5 * kPi / dtheta));
  double max_mag_err = 0.0;
  for (int k = 0; k < steps; ++k) {
    sim.step();
    const Vec3 fs = sim.forces()[a] + fn * n;
    max_mag_err = std::max(max_mag_err, std::abs(fs.norm() - fs0.norm()) / fs0.norm());
  }
  const Vec3 fs = sim.forces()[a] + fn * n;
  const Vec3 expected = Eigen::AngleAxisd(steps * dtheta, n) * fs0;
  const double err = angle_between(fs, expected);
  std::printf("  twist via Simulation: |Fs| err %.2e, direction err %.2e rad\n", max_mag_err, err);
  // |F_s| restored each step; F_s recovered as F + F_n n carries the rounding of F_n n (~1e-16 F_n,
  // i.e. ~1e-15 of |F_s|): 1e-9.
  EXPECT_LT(max_mag_err, 1e-9);
  // About the normal the update is the rotation by atan(dtheta) (first-order rotation, then
  // rescaled): error dtheta^3/3 per step, 5e-7 rad over 1571 steps; allow 1e-5 rad. A law without
  // the twist term leaves F_s in place: 1.57 rad off.
  EXPECT_LT(err, 1e-5);
}

}  // namespace
