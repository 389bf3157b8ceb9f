// Rigid-body dynamics of dem::Simulation against analytic answers (DESIGN.md 3): linear-spring impacts
// (duration pi sqrt(m*/K), restitution 1 without damping and sqrt((1-l)/(1+l)) with Cundall local
// damping l), torque-free rotation of non-spherical elements (energy and angular momentum conserved,
// precession of a symmetric top, an asymmetric top against a fine reference integration), prescribed
// elements, gravity and the stable time step.
//
// Each tolerance states its reason. Measured errors are printed so they can be reported.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <numbers>
#include <vector>

#include "dem/element_template.hpp"
#include "dem/material.hpp"
#include "dem/simulation.hpp"
#include "dem/walls.hpp"

namespace {

using dem::Quat;
using dem::Vec3;

constexpr double kPi = std::numbers::pi;

dem::Material material(double damping = 0.0) {
  dem::Material m;
  m.contact_modulus = 800e6;  // [Pa]
  m.stiffness_ratio = 0.1;
  m.friction_deg = 19.0;
  m.density = 2650.0;  // [kg/m^3]
  m.local_damping = damping;
  return m;
}

double sphere_mass(double r, double rho = 2650.0) { return rho * 4.0 / 3.0 * kPi * r * r * r; }

double angle_between(const Vec3& a, const Vec3& b) { return std::atan2(a.cross(b).norm(), a.dot(b)); }

// ------------------------------------------------------------------------------------------ impacts

struct Impact {
  double duration;     // measured: contact steps * dt [s]
  double expected;     // pi sqrt(m*/K) [s]
  double restitution;  // separation speed / approach speed
  double momentum_err; // |p_after - p_before| / |p_before| (or / m v scale when p = 0)
  double energy_ratio; // KE after / KE before
  int contact_steps;
};

// Two 1R spheres, radii r1, r2, approaching head-on along `dir` with velocities v1, v2 (along dir),
// no walls. dt = expected duration / steps_per_contact.
Impact pair_impact(double r1, double r2, double v1, double v2, double damping, const Vec3& dir,
                   int steps_per_contact = 1000) {
  const dem::Material mat = material(damping);
  dem::Simulation sim(mat);
  const int t1 = sim.add_template(dem::ElementTemplate::standard(1, 0.0));
  const Vec3 d = dir.normalized();
  const double gap = 0.02 * std::min(r1, r2);
  const Vec3 x1(0.01, -0.02, 0.005);
  const int a = sim.add_element(t1, r1, x1, Quat::Identity(), v1 * d);
  const int b = sim.add_element(t1, r2, x1 + (r1 + r2 + gap) * d, Quat::Identity(), v2 * d);
  const double m1 = sphere_mass(r1), m2 = sphere_mass(r2);
  // The element mass of a 1R template is the sphere's (union volume accurate to ~1e-10).
  EXPECT_NEAR(sim.element_mass(a), m1, 1e-9 * m1);
  EXPECT_NEAR(sim.element_mass(b), m2, 1e-9 * m2);
  const double mstar = m1 * m2 / (m1 + m2);
  const double kn = mat.contact_modulus * r1 * r2 / (r1 + r2);  // eq. 3
  Impact res{};
  res.expected = kPi * std::sqrt(mstar / kn);
  const double dt = res.expected / steps_per_contact;
  sim.set_time_step(dt);
  const double approach = v1 - v2;
  const Vec3 p0 = sim.linear_momentum();
  const double ke0 = sim.kinetic_energy();
  bool touched = false;
  const long max_steps = static_cast<long>(gap / approach / dt) + 4L * steps_per_contact;
  for (long k = 0; k < max_steps; ++k) {
    sim.step();
    const int c = sim.sphere_contact_count();
    if (c > 0) {
      touched = true;
      ++res.contact_steps;
    } else if (touched) {
      break;  // separated
    }
  }
  EXPECT_TRUE(touched);
  res.duration = res.contact_steps * dt;
  const Vec3 va = sim.velocities()[a], vb = sim.velocities()[b];
  res.restitution = (vb - va).dot(d) / approach;
  const double pscale = std::max(p0.norm(), m1 * std::abs(v1));
  res.momentum_err = (sim.linear_momentum() - p0).norm() / pscale;
  res.energy_ratio = sim.kinetic_energy() / ke0;
  // Head-on: nothing across the line of centres, no spin. The line of centres is recomputed from
  // positions near |x| ~ 0.02 m that carry ~1e4 steps of rounding (~1e4 * eps * 0.02 = 4e-14 m over a
  // distance of 2e-3 m: a tilt of ~2e-11 rad), so the transverse velocity is ~1e-11 of the velocity
  // change: 1e-10 relative.
  EXPECT_NEAR((va - va.dot(d) * d).norm(), 0.0, 1e-10 * (std::abs(v1) + std::abs(v2)));
  EXPECT_NEAR(sim.angular_velocities()[a].norm(), 0.0, 1e-9);
  return res;
}

// (1) Undamped sphere-sphere impact: duration pi sqrt(m*/K_n), restitution 1.
TEST(Dynamics, SphereSphereImpactUndampedEqualRadii) {
  const Impact r = pair_impact(1e-3, 1e-3, 0.1, -0.1, 0.0, Vec3(1, 0, 0));
  const double derr = std::abs(r.duration - r.expected) / r.expected;
  std::printf("  equal: %d steps, duration err %.3e, restitution %.8f, momentum err %.1e\n", r.contact_steps, derr,
              r.restitution, r.momentum_err);
  // Contact is sampled once per step: duration is known to +-1 step = 1e-3 of it (dt = T/1000); the
  // leapfrog frequency shift is (w dt)^2/24 ~ 4e-7. 1% is the spec; it would catch a wrong K_n or m*
  // (a factor 2 in K_n moves it by 41%).
  EXPECT_LT(derr, 0.01);
  // Leapfrog (symplectic) with a force switching on at a small overlap: the energy error at exit is
  // O((w dt)^2) ~ 1e-5; 1e-3 is the spec.
  EXPECT_NEAR(r.restitution, 1.0, 1e-3);
  // Pair forces are exactly equal and opposite: momentum to rounding.
  EXPECT_LT(r.momentum_err, 1e-12);
}

TEST(Dynamics, SphereSphereImpactUndampedUnequalRadiiOblique) {
  // Radii 1 mm and 1.7 mm (masses 1 : 4.9), unequal speeds, oblique line of centres.
  const Impact r = pair_impact(1e-3, 1.7e-3, 0.15, -0.02, 0.0, Vec3(1, -2, 0.7));
  const double derr = std::abs(r.duration - r.expected) / r.expected;
  std::printf("  unequal: %d steps, duration err %.3e, restitution %.8f, momentum err %.1e, KE ratio %.8f\n",
              r.contact_steps, derr, r.restitution, r.momentum_err, r.energy_ratio);
  EXPECT_LT(derr, 0.01);                   // see the equal-radii case
  EXPECT_NEAR(r.restitution, 1.0, 1e-3);   // see the equal-radii case
  EXPECT_NEAR(r.energy_ratio, 1.0, 2e-3);  // e = 1 within 1e-3 => KE within ~2e-3
  EXPECT_LT(r.momentum_err, 1e-12);
}

// (10) Cundall local damping lambda on a head-on pair with the centre of mass at rest: both
// spheres are loaded by (1 + lambda) F while approaching and (1 - lambda) F while separating, so
// e = sqrt((1 - lambda) / (1 + lambda)).
TEST(Dynamics, SphereSphereImpactLocalDampingRestitution) {
  const double lambda = 0.2;
  const double e_expected = std::sqrt((1.0 - lambda) / (1.0 + lambda));  // 0.8165
  for (double r2 : {1e-3, 1.5e-3}) {
    const double m1 = sphere_mass(1e-3), m2 = sphere_mass(r2);
    const double vrel = 0.2;  // approach speed [m/s]; velocities chosen so that m1 v1 + m2 v2 = 0
    const Impact r = pair_impact(1e-3, r2, vrel * m2 / (m1 + m2), -vrel * m1 / (m1 + m2), lambda, Vec3(0, 1, 1));
    const double eerr = std::abs(r.restitution - e_expected) / e_expected;
    std::printf("  damped pair r2=%.1e: restitution %.6f (expected %.6f, err %.2e), momentum %.1e\n", r2,
                r.restitution, e_expected, eerr, r.momentum_err);
    // The damping sign switches with the sampled velocity: +-1 step of 1000 in the turning point,
    // O(1e-3) in e. 1% is the spec; no damping would give e = 1 (22% off).
    EXPECT_LT(eerr, 0.01);
    // Damped forces stay equal and opposite (the sign of v flips on both spheres at once): momentum
    // stays zero to rounding, relative to m1 v1.
    EXPECT_LT(r.momentum_err, 1e-12);
  }
}

struct WallImpact {
  double duration, expected, restitution, tangential_change;
  int contact_steps;
};

// (2) One 1R sphere thrown at the low-x wall of a large fixed box, with a tangential velocity too.
WallImpact wall_impact(double r, double vn, double damping, int steps_per_contact = 1000) {
  const dem::Material mat = material(damping);
  dem::Simulation sim(mat);
  const int t1 = sim.add_template(dem::ElementTemplate::standard(1, 0.0));
  sim.set_walls(dem::WallBox(Vec3(-0.05, -0.05, -0.05), Vec3(0.05, 0.05, 0.05)));
  const double gap = 0.02 * r;
  const Vec3 vt(0.0, 0.03, -0.01);  // along the wall: a frictionless wall must not change it
  const int e = sim.add_element(t1, r, Vec3(-0.05 + r + gap, 0.0, 0.0), Quat::Identity(), Vec3(-vn, 0, 0) + vt);
  const double m = sphere_mass(r);
  const double kw = mat.contact_modulus * r / 2.0;  // eq. 6
  WallImpact res{};
  res.expected = kPi * std::sqrt(m / kw);
  const double dt = res.expected / steps_per_contact;
  sim.set_time_step(dt);
  bool touched = false;
  const long max_steps = static_cast<long>(gap / vn / dt) + 4L * steps_per_contact;
  for (long k = 0; k < max_steps; ++k) {
    sim.step();
    EXPECT_EQ(sim.sphere_contact_count(), 0);
    if (sim.wall_contact_count() > 0) {
      touched = true;
      ++res.contact_steps;
    } else if (touched) {
      break;
    }
  }
  EXPECT_TRUE(touched);
  res.duration = res.contact_steps * dt;
  const Vec3 v = sim.velocities()[e];
  res.restitution = v.x() / vn;
  res.tangential_change = (Vec3(0, v.y(), v.z()) - vt).norm() / vt.norm();
  return res;
}

TEST(Dynamics, SphereWallImpactUndamped) {
  for (double r : {1e-3, 2e-3}) {
    const WallImpact w = wall_impact(r, 0.1, 0.0);
    const double derr = std::abs(w.duration - w.expected) / w.expected;
    std::printf("  wall r=%.0e: %d steps, duration err %.3e, restitution %.8f\n", r, w.contact_steps, derr,
                w.restitution);
    // +-1 step of 1000 in the sampled duration; 1% spec. K = E_c R (no 1/2) would be 29% off.
    EXPECT_LT(derr, 0.01);
    // Symplectic leapfrog, energy error O((w dt)^2): 1e-3 spec.
    EXPECT_NEAR(w.restitution, 1.0, 1e-3);
    // Frictionless wall: the tangential velocity is untouched (exactly: zero force components).
    EXPECT_EQ(w.tangential_change, 0.0);
  }
}

// (10) Same on a wall with lambda = 0.2.
TEST(Dynamics, SphereWallImpactLocalDampingRestitution) {
  const double lambda = 0.2;
  const double e_expected = std::sqrt((1.0 - lambda) / (1.0 + lambda));
  const WallImpact w = wall_impact(1e-3, 0.1, lambda);
  const double eerr = std::abs(w.restitution - e_expected) / e_expected;
  std::printf("  damped wall: restitution %.6f (expected %.6f, err %.2e)\n", w.restitution, e_expected, eerr);
  EXPECT_LT(eerr, 0.01);  // +-1 step in the damping switch, O(1e-3); 1% spec
  // Damping acts per component on the force; the tangential force is zero, so vt is untouched.
  EXPECT_EQ(w.tangential_change, 0.0);
}

// A spinning 3R element hitting a frictionless wall obliquely: the contact forces derive from the
// potential sum K d^2 / 2, so with no damping the kinetic energy after the bounce equals the one
// before (several spheres touch at different times; leapfrog energy error O((w dt)^2)).
TEST(Dynamics, ClumpWallBounceConservesEnergyUndamped) {
  dem::Simulation sim(material(0.0));
  const int t3 = sim.add_template(dem::ElementTemplate::standard(3, 0.6));
  sim.set_walls(dem::WallBox(Vec3(-0.05, -0.05, -0.05), Vec3(0.05, 0.05, 0.05)));
  const double r = 1e-3;
  const Quat q(Eigen::AngleAxisd(0.7, Vec3(1, 2, 3).normalized()));
  const double reach = sim.element_template(t3).bounding_radius() * r;
  const int e = sim.add_element(t3, r, Vec3(-0.05 + reach + 0.05 * r, 0.0, 0.0), q, Vec3(-0.2, 0.05, 0.0),
                                Vec3(30.0, -50.0, 80.0));
  const double m = sim.element_mass(e);
  const double t_contact = kPi * std::sqrt(m / (800e6 * r / 2.0));  // one sphere on the wall
  sim.set_time_step(t_contact / 2000.0);
  const double ke0 = sim.kinetic_energy();
  int contact_steps = 0;
  bool touched = false;
  for (int k = 0; k < 200000; ++k) {
    sim.step();
    if (sim.wall_contact_count() > 0) {
      touched = true;
      ++contact_steps;
    } else if (touched) {
      break;
    }
  }
  ASSERT_TRUE(touched);
  ASSERT_GT(sim.velocities()[e].x(), 0.0);  // bounced
  const double err = std::abs(sim.kinetic_energy() / ke0 - 1.0);
  std::printf("  3R wall bounce: %d contact steps, KE rel change %.2e, spin change %.2e rad/s\n", contact_steps, err,
              (sim.angular_velocities()[e] - Vec3(30.0, -50.0, 80.0)).norm());
  // O((w dt)^2) with dt = T/2000 is ~3e-6; allow 1e-4 (an energy-injecting rotation update or a
  // wrong torque lever shows up at the 1e-2 level here).
  EXPECT_LT(err, 1e-4);
}

// --------------------------------------------------------------------------------- free rotation

struct FreeSpin {
  double max_ke_err;       // max |KE - KE0| / KE0 over the run
  double max_l_err;        // max |L - L0| / |L0|
  double max_omega_turn;   // largest angle between omega(t) and omega(0) [rad]
  double max_ref_err;      // max |omega - omega_ref| / |omega_ref| against the reference solution
  double max_q_err;        // max rotation angle between the orientation and the reference one [rad]
  double rotation_per_step;
};

// Symmetric top: body axis e3 (moment I3), transverse moment I1. L is fixed, e3 precesses about L at
// |L| / I1, and omega = L / I1 + (1/I3 - 1/I1) (L . e3) e3: precession about L at |L| / I1 composed
// with a spin about the body axis e3 at (1/I3 - 1/I1) (L . e3), so the orientation is
// q(t) = rot(L, |L| t / I1) q0 rot_body(e3, (1/I3 - 1/I1) (L . e3) t).
Vec3 symmetric_top_omega(const Vec3& L, const Vec3& e3_0, double i1, double i3, double t) {
  const Vec3 e3 = Eigen::AngleAxisd(L.norm() / i1 * t, L.normalized()) * e3_0;
  return L / i1 + (1.0 / i3 - 1.0 / i1) * L.dot(e3) * e3;
}

// Reference for any top: RK4 on the Euler equations (body frame) and q' = q (0, w_b) / 2, with
// `sub` sub-steps per simulation step. Advances (q, wb) by dt.
void rk4_top(Quat& q, Vec3& wb, const Vec3& inertia, double dt, int sub) {
  auto deriv = [&](const Eigen::Vector4d& qc, const Vec3& w, Eigen::Vector4d& dq, Vec3& dw) {
    const Quat qq(qc[0], qc[1], qc[2], qc[3]);
    const Quat d = qq * Quat(0.0, w.x(), w.y(), w.z());
    dq = 0.5 * Eigen::Vector4d(d.w(), d.x(), d.y(), d.z());
    const Vec3 iw = inertia.cwiseProduct(w);
    dw = iw.cross(w).cwiseQuotient(inertia);
  };
  const double h = dt / sub;
  Eigen::Vector4d qc(q.w(), q.x(), q.y(), q.z());
  for (int s = 0; s < sub; ++s) {
    Eigen::Vector4d k1q, k2q, k3q, k4q;
    Vec3 k1w, k2w, k3w, k4w;
    deriv(qc, wb, k1q, k1w);
    deriv(qc + 0.5 * h * k1q, wb + 0.5 * h * k1w, k2q, k2w);
    deriv(qc + 0.5 * h * k2q, wb + 0.5 * h * k2w, k3q, k3w);
    deriv(qc + h * k3q, wb + h * k3w, k4q, k4w);
    qc += h / 6.0 * (k1q + 2.0 * k2q + 2.0 * k3q + k4q);
    wb += h / 6.0 * (k1w + 2.0 * k2w + 2.0 * k3w + k4w);
    qc.normalize();
  }
  q = Quat(qc[0], qc[1], qc[2], qc[3]);
}

// One free element (no contacts, no gravity, no damping), angular velocity w0 of magnitude
// chosen so that it turns by `rot_per_step` rad per step of dt = 1e-6 s, for `steps` steps; its
// direction is given in the element's principal (body) frame, so it is non-principal by choice.
// The reference is analytic for a symmetric top (symmetric = true) or RK4 with 20 sub-steps.
FreeSpin free_spin(const dem::ElementTemplate& tmpl, const Vec3& w_body_dir, double rot_per_step, long steps,
                   bool symmetric) {
  dem::Simulation sim(material(0.0));
  const int t = sim.add_template(tmpl);
  const double dt = 1e-6;  // fixed: no contacts, so only the rotation per step matters
  const double r = 1e-3;
  const Quat q0(Eigen::AngleAxisd(0.4, Vec3(-1, 2, 0.5).normalized()));
  const Vec3 w0 = (rot_per_step / dt) * (q0 * w_body_dir.normalized());  // world frame
  const Vec3 v0(0.01, -0.02, 0.03);
  const int e = sim.add_element(t, r, Vec3(0.001, 0.002, -0.003), q0, v0, w0);
  sim.set_time_step(dt);
  const Vec3 inertia = sim.element_principal_inertia(e);
  std::printf("  principal moments (R = 1 mm) %.4e %.4e %.4e kg m^2\n", inertia[0], inertia[1], inertia[2]);
  const double ke0 = sim.kinetic_energy();
  const Vec3 L0 = sim.angular_momentum();
  const Vec3 spin_l0 = q0 * inertia.cwiseProduct(q0.conjugate() * w0);  // about the centre of mass

  // Symmetric top: the odd moment and the transverse one.
  int k3 = 0;
  if (symmetric) {
    for (int k = 0; k < 3; ++k) {
      const double a = inertia[(k + 1) % 3], b = inertia[(k + 2) % 3];
      if (std::abs(a - b) <= 1e-8 * a) k3 = k;
    }
  }
  const double i3 = inertia[k3], i1 = inertia[(k3 + 1) % 3];
  const Vec3 e3_0 = q0 * Vec3::Unit(k3);
  Quat qref = q0;
  Vec3 wb_ref = q0.conjugate() * w0;

  FreeSpin res{0, 0, 0, 0, 0, rot_per_step};
  const long chunk = 100;
  for (long done = 0; done < steps; done += chunk) {
    sim.step(static_cast<int>(chunk));
    const double time = (done + chunk) * dt;
    const Vec3 w = sim.angular_velocities()[e];
    res.max_ke_err = std::max(res.max_ke_err, std::abs(sim.kinetic_energy() - ke0) / ke0);
    res.max_l_err = std::max(res.max_l_err, (sim.angular_momentum() - L0).norm() / L0.norm());
    res.max_omega_turn = std::max(res.max_omega_turn, angle_between(w, w0));
    Vec3 wref;
    if (symmetric) {
      wref = symmetric_top_omega(spin_l0, e3_0, i1, i3, time);
      const double spin_rate = (1.0 / i3 - 1.0 / i1) * spin_l0.dot(e3_0);
      qref = Quat(Eigen::AngleAxisd(spin_l0.norm() / i1 * time, spin_l0.normalized())) * q0 *
             Quat(Eigen::AngleAxisd(spin_rate * time, Vec3::Unit(k3)));
    } else {
      rk4_top(qref, wb_ref, inertia, chunk * dt, static_cast<int>(chunk) * 20);
      wref = qref * wb_ref;
    }
    res.max_ref_err = std::max(res.max_ref_err, (w - wref).norm() / wref.norm());
    res.max_q_err = std::max(res.max_q_err, qref.angularDistance(sim.orientations()[e]));
  }
  // The centre of mass moves uniformly (exact up to rounding of the position sums).
  const Vec3 x_expected = Vec3(0.001, 0.002, -0.003) + steps * dt * v0;
  EXPECT_NEAR((sim.positions()[e] - x_expected).norm(), 0.0, 1e-12);
  EXPECT_EQ(sim.velocities()[e], v0);
  return res;
}

void report(const char* name, const FreeSpin& f) {
  std::printf("  %s: %.0e rad/step, KE err %.2e, L err %.2e, omega turned up to %.3f rad, vs reference: omega "
              "%.2e, orientation %.2e rad\n",
              name, f.rotation_per_step, f.max_ke_err, f.max_l_err, f.max_omega_turn, f.max_ref_err, f.max_q_err);
}

// Tolerances of the free-spin tests (100,000 steps at 3e-3 rad/step, i.e. 300 rad of rotation):
// - kinetic energy: the splitting integrator is symplectic, its energy error is bounded,
//   O((w dt)^2) ~ 1e-5: 1e-4 (the spec). A non-symplectic update (e.g. explicit Euler on omega)
//   drifts by far more over 300 rad.
// - angular momentum (world): exactly conserved by construction up to rounding: 1e-4 spec, 1e-10
//   would do.
// - omega turns: the top must precess (> 0.3 rad), else the inertia asymmetry is ignored.
// - reference (omega relative, orientation in rad): second-order phase error ~ (w dt)^2 * 300 rad
//   ~ 3e-3 at most: 2e-2. The orientation check also catches a wrong spin about the symmetry axis of
//   a symmetric top, which leaves omega (world) and the energy unchanged.
void expect_free_spin(const FreeSpin& f) {
  EXPECT_LT(f.max_ke_err, 1e-4);
  EXPECT_LT(f.max_l_err, 1e-4);
  EXPECT_GT(f.max_omega_turn, 0.3);
  EXPECT_LT(f.max_ref_err, 2e-2);
  EXPECT_LT(f.max_q_err, 2e-2);
}

// (4) 3R element (a symmetric top: the triangle's two in-plane moments are equal) spinning about a
// non-principal axis.
TEST(Dynamics, FreeSpin3RConservesEnergyAndMomentumAndPrecesses) {
  const FreeSpin f = free_spin(dem::ElementTemplate::standard(3, 0.6), Vec3(1.0, 0.5, 1.0), 3e-3, 100000, true);
  report("3R ang 0.6", f);
  expect_free_spin(f);
}

TEST(Dynamics, FreeSpin2RConservesEnergyAndMomentumAndPrecesses) {
  const FreeSpin f = free_spin(dem::ElementTemplate::standard(2, 1.0), Vec3(1.0, 0.8, -0.5), 3e-3, 100000, true);
  report("2R ang 1.0", f);
  expect_free_spin(f);
}

// A genuinely asymmetric top (three different moments), compared with a fine RK4 integration.
TEST(Dynamics, FreeSpinAsymmetricCustomTemplate) {
  const dem::ElementTemplate tmpl = dem::ElementTemplate::custom(
      "asym", {{Vec3(0, 0, 0), 1.0}, {Vec3(1.1, 0, 0), 0.7}, {Vec3(0.2, 0.9, 0.3), 0.55}});
  const Vec3 in = tmpl.principal_inertia();
  ASSERT_GT(std::abs(in[0] - in[1]), 0.05 * in.maxCoeff());
  ASSERT_GT(std::abs(in[1] - in[2]), 0.05 * in.maxCoeff());
  ASSERT_GT(std::abs(in[0] - in[2]), 0.05 * in.maxCoeff());
  const FreeSpin f = free_spin(tmpl, Vec3(1.0, 0.8, 0.6), 3e-3, 100000, false);
  report("custom asymmetric", f);
  expect_free_spin(f);
}

// 4R regular tetrahedron: isotropic inertia, so omega is constant (exactly, on the isotropic path).
TEST(Dynamics, FreeSpin4RIsotropicKeepsOmega) {
  dem::Simulation sim(material(0.0));
  const int t = sim.add_template(dem::ElementTemplate::standard(4, 0.8));
  const Vec3 w0(1000.0, -2000.0, 500.0);
  const int e = sim.add_element(t, 1e-3, Vec3::Zero(), Quat(Eigen::AngleAxisd(1.0, Vec3::UnitY())), Vec3::Zero(), w0);
  sim.set_time_step(1e-6);
  const double ke0 = sim.kinetic_energy();
  sim.step(10000);
  // Isotropic moments (to the ~1e-10 of the union integration): omega = L / I stays; 1e-9 relative.
  EXPECT_NEAR((sim.angular_velocities()[e] - w0).norm(), 0.0, 1e-9 * w0.norm());
  EXPECT_NEAR(sim.kinetic_energy(), ke0, 1e-9 * ke0);
  // And it has really turned by |w| t (mod 2 pi): rotation angle of the net quaternion, 1e-9 rad
  // (10,000 compositions of exact rotations: rounding).
  const double angle = std::fmod(w0.norm() * 10000 * 1e-6, 2.0 * kPi);
  const double expected = angle > kPi ? 2.0 * kPi - angle : angle;
  EXPECT_NEAR(sim.element_rotation(e), expected, 1e-9);
}

// ------------------------------------------------------------- prescribed, gravity, time step

TEST(Dynamics, PrescribedElementKeepsItsVelocityUnderLoad) {
  dem::Simulation sim(material(0.2));
  sim.set_gravity(Vec3(0, 0, -9.81));
  const int t1 = sim.add_template(dem::ElementTemplate::standard(1, 0.0));
  const int t3 = sim.add_template(dem::ElementTemplate::standard(3, 0.6));
  const double r = 1e-3;
  const Vec3 vp(0.05, 0.0, 0.0), wp(0.0, 0.0, 20.0);
  const Vec3 xp0(0.0, 0.0, 0.0);
  const int p = sim.add_element(t3, r, xp0, Quat::Identity(), vp, wp);
  sim.set_prescribed(p, true);
  // A free sphere thrown at the prescribed element, aimed at its sphere farthest along +x, starting 2% of r from touching it.
  int target = sim.sphere_begin(p);
  for (int s = sim.sphere_begin(p); s < sim.sphere_begin(p + 1); ++s)
    if (sim.sphere_positions()[s].x() > sim.sphere_positions()[target].x()) target = s;
  const Vec3 start = sim.sphere_positions()[target] + (2.02 * r) * Vec3::UnitX();
  const int f = sim.add_element(t1, r, start, Quat::Identity(), Vec3(-0.3, 0, 0));
  const double dt = 2e-8;
  sim.set_time_step(dt);
  int contact_steps = 0;
  const int n = 20000;
  for (int k = 0; k < n; ++k) {
    sim.step();
    contact_steps += sim.sphere_contact_count() > 0 ? 1 : 0;
    ASSERT_EQ(sim.velocities()[p], vp);          // exactly: forces and gravity do not act on it
    ASSERT_EQ(sim.angular_velocities()[p], wp);
  }
  ASSERT_GT(contact_steps, 0);                 // it was really hit
  EXPECT_GT(sim.velocities()[f].x(), 0.0);     // and the free sphere bounced off it
  // Position advances by v dt per step: n additions, 1e-12 relative to the displacement.
  EXPECT_NEAR((sim.positions()[p] - (xp0 + n * dt * vp)).norm(), 0.0, 1e-12 * (n * dt * vp.norm()));
  // Orientation advances at wp: net rotation |wp| n dt (well below pi), 1e-9 rad of rounding.
  EXPECT_NEAR(sim.element_rotation(p), wp.norm() * n * dt, 1e-9);
}

TEST(Dynamics, GravityAcceleratesFreeSphereAtG) {
  dem::Simulation sim(material(0.0));
  const Vec3 g(0.0, 0.0, -9.81);
  sim.set_gravity(g);
  const int t1 = sim.add_template(dem::ElementTemplate::standard(1, 0.0));
  const Vec3 x0(0.0, 0.0, 0.0), v0(0.1, 0.0, 0.2);
  const int e = sim.add_element(t1, 1e-3, x0, Quat::Identity(), v0);
  const double dt = 1e-5;
  sim.set_time_step(dt);
  const int n = 5000;
  sim.step(n);
  EXPECT_EQ(sim.sphere_contact_count(), 0);
  // v_n = v_0 + n dt g: n additions of the same increment, rounding ~n eps: 1e-12 relative.
  const Vec3 v_expected = v0 + n * dt * g;
  EXPECT_NEAR((sim.velocities()[e] - v_expected).norm(), 0.0, 1e-12 * v_expected.norm());
  // Leapfrog positions: x_n = x_0 + dt sum_{k=1..n} v_k = x_0 + n dt v_0 + dt^2 g n (n + 1) / 2.
  const Vec3 x_expected = x0 + n * dt * v0 + dt * dt * g * (0.5 * n * (n + 1.0));
  EXPECT_NEAR((sim.positions()[e] - x_expected).norm(), 0.0, 1e-12 * (x_expected - x0).norm());
  EXPECT_NEAR(sim.forces()[e].z(), sim.element_mass(e) * g.z(), 1e-14 * sim.element_mass(e) * 9.81);
}

TEST(Dynamics, StableTimeStepScalesAsSqrtDensityOverModulus) {
  auto dt_for = [](double rho, double ec, int n_spheres) {
    dem::Material m = material(0.0);
    m.density = rho;
    m.contact_modulus = ec;
    dem::Simulation sim(m);
    const int t = sim.add_template(dem::ElementTemplate::standard(n_spheres, n_spheres == 1 ? 0.0 : 0.7));
    sim.add_element(t, 1e-3, Vec3::Zero());
    sim.add_element(t, 2e-3, Vec3(0.01, 0, 0));
    return sim.stable_time_step();
  };
  for (int n : {1, 2, 3, 4}) {
    const double base = dt_for(2650.0, 800e6, n);
    EXPECT_GT(base, 0.0);
    EXPECT_TRUE(std::isfinite(base));
    // dt ~ sqrt(m / k) with m ~ rho, k ~ E_c: ratios exact up to rounding (1e-12).
    EXPECT_NEAR(dt_for(4.0 * 2650.0, 800e6, n) / base, 2.0, 1e-12) << n << "R";
    EXPECT_NEAR(dt_for(2650.0, 9.0 * 800e6, n) / base, 1.0 / 3.0, 1e-12) << n << "R";
    EXPECT_NEAR(dt_for(2.0 * 2650.0, 2.0 * 800e6, n) / base, 1.0, 1e-12) << n << "R";
  }
  // 1R closed form: safety 0.3 times sqrt(m / (E_c R)) of the smallest element (the rotational
  // criterion sqrt(I / (alpha E_c R^3)) = sqrt(0.4 m / (0.1 E_c R)) is larger). 1e-9: union volume.
  const double r = 1e-3;
  EXPECT_NEAR(dt_for(2650.0, 800e6, 1), 0.3 * std::sqrt(sphere_mass(r) / (800e6 * r)),
              1e-9 * 0.3 * std::sqrt(sphere_mass(r) / (800e6 * r)));
  // It resolves a contact: the undamped pair oscillation period 2 pi sqrt(m*/K_n) spans > 20 steps.
  const double period = 2.0 * kPi * std::sqrt(0.5 * sphere_mass(r) / (800e6 * r / 2.0));
  EXPECT_GT(period / dt_for(2650.0, 800e6, 1), 20.0);

  // Without set_time_step the first step uses stable_time_step().
  dem::Simulation sim(material(0.0));
  const int t = sim.add_template(dem::ElementTemplate::standard(1, 0.0));
  sim.add_element(t, r, Vec3::Zero());
  const double expected = sim.stable_time_step();
  sim.step();
  EXPECT_EQ(sim.time_step(), expected);
}

}  // namespace
