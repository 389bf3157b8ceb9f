// Tests of the wall box: geometry, velocity-driven and servo-controlled walls, input validation, and the
// frictionless sphere-wall contact law (paper eq. 6).
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "dem/contact_law.hpp"
#include "dem/element_template.hpp"
#include "dem/simulation.hpp"
#include "dem/walls.hpp"
#include "test_support.hpp"

namespace dem {
namespace {

// Expects `f` to throw std::invalid_argument whose message contains `field`.
template <class F>
void expect_invalid(F&& f, const std::string& field) {
  try {
    f();
    ADD_FAILURE() << "no exception; expected std::invalid_argument naming '" << field << "'";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find(field), std::string::npos)
        << "message '" << e.what() << "' does not name '" << field << "'";
  } catch (...) {
    ADD_FAILURE() << "wrong exception type; expected std::invalid_argument naming '" << field << "'";
  }
}

// Geometry is plain arithmetic on dyadic numbers: exact (tolerance 0).
TEST(WallBox, GeometryLengthsVolumeAreas) {
  const WallBox box(Vec3(-1.0, 0.5, 2.0), Vec3(3.0, 2.5, 2.25));
  EXPECT_EQ(box.length(0), 4.0);
  EXPECT_EQ(box.length(1), 2.0);
  EXPECT_EQ(box.length(2), 0.25);
  EXPECT_EQ(box.volume(), 2.0);
  EXPECT_EQ(box.face_area(0), 2.0 * 0.25);
  EXPECT_EQ(box.face_area(1), 4.0 * 0.25);
  EXPECT_EQ(box.face_area(2), 4.0 * 2.0);
  for (int a = 0; a < 3; ++a)
    for (int s = 0; s < 2; ++s) {
      const Wall& w = box.wall(a, s);
      EXPECT_EQ(w.axis, a);
      EXPECT_EQ(w.side, s);
      EXPECT_EQ(w.mode, WallMode::Fixed);
      EXPECT_EQ(w.velocity, 0.0);
      EXPECT_EQ(&w, &box.walls()[2 * a + s]);
    }
  EXPECT_EQ(box.wall(0, 0).position, -1.0);
  EXPECT_EQ(box.wall(0, 1).position, 3.0);
  EXPECT_EQ(box.wall(2, 1).position, 2.25);
}

// Dyadic speed, time step and positions: every velocity * dt increment and every partial sum is
// exactly representable, so the positions after n advance() calls are exact (tolerance 0).
TEST(WallBox, VelocityModeMovesBothWallsInwardExactly) {
  WallBox box(Vec3(0.0, 0.0, 0.0), Vec3(1.0, 1.0, 1.0));
  const double speed = 0.125, dt = 1.0 / 1024.0;
  box.set_velocity(1, speed);
  box.set_velocity(2, -speed);  // negative closing speed separates the walls
  EXPECT_EQ(box.wall(1, 0).mode, WallMode::Velocity);
  EXPECT_EQ(box.wall(1, 0).velocity, speed);
  EXPECT_EQ(box.wall(1, 1).velocity, -speed);
  const int n = 100;
  for (int k = 0; k < n; ++k) box.advance(dt);
  const double moved = n * speed * dt;
  EXPECT_EQ(box.wall(1, 0).position, moved);
  EXPECT_EQ(box.wall(1, 1).position, 1.0 - moved);
  EXPECT_EQ(box.wall(2, 0).position, -moved);
  EXPECT_EQ(box.wall(2, 1).position, 1.0 + moved);
  EXPECT_EQ(box.length(1), 1.0 - 2.0 * moved);
  // Fixed walls did not move.
  EXPECT_EQ(box.wall(0, 0).position, 0.0);
  EXPECT_EQ(box.wall(0, 1).position, 1.0);
  // set_fixed stops them.
  box.set_fixed(1);
  box.advance(dt);
  EXPECT_EQ(box.wall(1, 0).position, moved);
  EXPECT_EQ(box.wall(1, 0).velocity, 0.0);
  EXPECT_EQ(box.wall(1, 0).mode, WallMode::Fixed);
}

// A stress-controlled wall with no contact closes in at exactly its cap; a wall loaded above its target
// with a huge error is clamped to exactly the cap outward (the cap bounds the final velocity).
TEST(WallBox, ServoVelocityIsClampedToTheCap) {
  WallBox box(Vec3(0.0, 0.0, 0.0), Vec3(1.0, 1.0, 1.0));
  box.set_stress(0, 1e5, 0.5, 1.0);
  box.set_stress(1, 1e5, 0.5, 1.0);
  // Axis 0: no contact (stiffness 0) -> close at the cap.
  // Axis 1: stress 100x the target with a soft contact -> the unclamped speed would be enormous.
  for (int s = 0; s < 2; ++s) {
    box.wall(1, s).force = 1e7;
    box.wall(1, s).stiffness = 1.0;
    box.wall(1, s).contacts = 1;
  }
  box.update_stresses();
  box.advance(1e-6);
  EXPECT_EQ(box.wall(0, 0).velocity, 0.5);   // low wall moves +x, inward
  EXPECT_EQ(box.wall(0, 1).velocity, -0.5);  // high wall moves -x, inward
  EXPECT_EQ(box.wall(1, 0).velocity, -0.5);  // outward
  EXPECT_EQ(box.wall(1, 1).velocity, 0.5);
}

TEST(WallBox, BadInputsThrowNamingTheField) {
  WallBox box(Vec3::Zero(), Vec3::Ones());
  expect_invalid([&] { box.set_stress(0, -1.0, 1.0); }, "stress");
  expect_invalid([&] { box.set_stress(0, std::numeric_limits<double>::quiet_NaN(), 1.0); }, "stress");
  expect_invalid([&] { box.set_stress(0, 1e5, 0.0); }, "max_speed");
  expect_invalid([&] { box.set_stress(0, 1e5, -2.0); }, "max_speed");
  expect_invalid([&] { box.set_stress(0, 1e5, std::numeric_limits<double>::infinity()); }, "max_speed");
  expect_invalid([&] { box.set_stress(1, 1e5, 1.0, 0.0); }, "gain");
  expect_invalid([&] { box.set_stress(1, 1e5, 1.0, -0.3); }, "gain");
  expect_invalid([&] { box.set_stress(1, 1e5, 1.0, 1.5); }, "gain");
  expect_invalid([&] { box.set_stress(1, 1e5, 1.0, std::numeric_limits<double>::quiet_NaN()); }, "gain");
  expect_invalid([&] { box.set_velocity(2, std::numeric_limits<double>::quiet_NaN()); }, "closing_speed");
  expect_invalid([] { WallBox(Vec3(0, 0, 0), Vec3(1, -1, 1)); }, "axis 1");
  expect_invalid([] { WallBox(Vec3(0, 0, 0), Vec3(1, 1, 0)); }, "axis 2");  // zero thickness
  expect_invalid([] { WallBox(Vec3(0, 0, 0), Vec3(std::numeric_limits<double>::infinity(), 1, 1)); }, "axis 0");
  // Boundary values are accepted: zero stress, gain exactly 1.
  EXPECT_NO_THROW(box.set_stress(0, 0.0, 1.0, 1.0));
  // A rejected call leaves the wall untouched.
  EXPECT_EQ(box.wall(1, 0).mode, WallMode::Fixed);
  EXPECT_EQ(box.wall(2, 0).mode, WallMode::Fixed);
}

// Eq. 6: a sphere pushed into a wall by a known overlap gets F = (E_c R / 2) overlap, normal to the wall,
// whatever its sliding or spinning (frictionless). Dyadic R and overlap: the gap R - overlap is exact,
// so the only rounding is in the product: relative tolerance 1e-12.
TEST(SphereWall, FrictionlessLinearForceOnEveryWall) {
  Material m;
  m.friction_deg = 30.0;  // friction is on for sphere-sphere contacts; walls must ignore it
  const double R = 1.0 / 1024.0, overlap = 1.0 / (1024.0 * 1024.0), L = 16.0 * R;
  const double k = 0.5 * m.contact_modulus * R;
  for (int a = 0; a < 3; ++a)
    for (int side = 0; side < 2; ++side) {
      Simulation sim(m);
      const int t = sim.add_template(ElementTemplate::standard(1, 0.0));
      Vec3 x = Vec3::Constant(0.5 * L);
      x[a] = side == 0 ? R - overlap : L - R + overlap;
      // Sliding along the wall and spinning: a frictional wall would push back tangentially.
      Vec3 v = Vec3(0.3, -0.2, 0.1);
      v[a] = 0.0;
      const int e = sim.add_element(t, R, x, Quat::Identity(), v, Vec3(50.0, -70.0, 90.0));
      sim.set_prescribed(e, true);  // hold the kinematics so the overlap is the one set
      sim.set_walls(WallBox(Vec3::Zero(), Vec3::Constant(L)));
      sim.step();
      const Wall& w = sim.walls().wall(a, side);
      EXPECT_NEAR(w.force, k * overlap, 1e-12 * k * overlap) << "axis " << a << " side " << side;
      EXPECT_NEAR(w.stiffness, k, 1e-12 * k);
      EXPECT_EQ(w.contacts, 1);
      EXPECT_NEAR(w.stress, w.force / sim.walls().face_area(a), 1e-12 * w.stress);
      EXPECT_EQ(sim.wall_contact_count(), 1);
      for (const Wall& other : sim.walls().walls())
        if (&other != &w) {
          EXPECT_EQ(other.contacts, 0);
          EXPECT_EQ(other.force, 0.0);
        }
      // The force on the sphere is exactly normal to the wall, inward, and there is no torque.
      const Vec3 f = sim.forces()[e];
      EXPECT_NEAR(f[a], side == 0 ? k * overlap : -k * overlap, 1e-12 * k * overlap);
      EXPECT_EQ(f[(a + 1) % 3], 0.0);
      EXPECT_EQ(f[(a + 2) % 3], 0.0);
      EXPECT_EQ(sim.torques()[e], Vec3::Zero());
    }
}

// Each sphere of a clump touching a wall is a contact of its own with its own stiffness E_c r / 2;
// a non-touching sphere (exactly at zero overlap) is not a contact.
TEST(SphereWall, ClumpSpheresAreSeparateContacts) {
  Material m;
  Simulation sim(m);
  const int t = sim.add_template(ElementTemplate::standard(2, 1.0));  // spheres at +-R along an axis
  const double R = 1.0 / 1024.0, overlap = R / 1024.0, L = 16.0 * R;
  sim.set_walls(WallBox(Vec3::Zero(), Vec3::Constant(L)));
  // The two sphere centres lie on a line parallel to the low z wall, both at height R - overlap.
  const int e = sim.add_element(t, R, Vec3(0.5 * L, 0.5 * L, R - overlap));
  sim.set_prescribed(e, true);
  const Vec3 c0 = sim.sphere_positions()[0], c1 = sim.sphere_positions()[1];
  ASSERT_NEAR(c0[2], c1[2], 1e-15) << "template axis not perpendicular to z; adapt the test";
  sim.step();
  const Wall& w = sim.walls().wall(2, 0);
  const double k = 0.5 * m.contact_modulus * R;
  EXPECT_EQ(w.contacts, 2);
  EXPECT_NEAR(w.stiffness, 2.0 * k, 1e-12 * k);
  EXPECT_NEAR(w.force, k * (R - c0[2]) + k * (R - c1[2]), 1e-9 * k * overlap);
  EXPECT_NEAR(w.force, 2.0 * k * overlap, 1e-6 * k * overlap);
  EXPECT_EQ(sim.wall_contact_count(), 2);
}

// Six servo walls on a dense mixed packing (600 elements) at 100 kPa. Checks:
//  - the cap is a cap (YADE issue 217): max over all steps and walls of |v| / max_speed <= 1 exactly
//    (the clamp is the last operation), and the cap was actually reached (>= 0.999) during the
//    contact-free approach, so the check is not vacuous;
//  - after settling every wall's stress is within 1% of the target, and stays within 1% at every one
//    of the next 2000 steps (the servo keeps correcting while the packing creeps).
TEST(Servo, SixWallsReachTargetWithinOnePercentAndNeverExceedTheCap) {
  test::PackingOptions o;
  o.stress = 100e3;
  double max_ratio = 0.0;
  auto track = [&](const Simulation& s) {
    for (const Wall& w : s.walls().walls()) max_ratio = std::max(max_ratio, std::abs(w.velocity) / w.max_speed);
  };
  test::PackingResult r;
  Simulation sim = test::make_packing(o, &r, track);
  ASSERT_TRUE(r.converged) << "packing did not settle in " << r.steps << " steps";
  EXPECT_LE(max_ratio, 1.0);
  EXPECT_GE(max_ratio, 0.999);
  double worst = 0.0;
  for (int s = 0; s < 2000; ++s) {
    sim.step();
    track(sim);
    for (const Wall& w : sim.walls().walls()) worst = std::max(worst, std::abs(w.stress / o.stress - 1.0));
  }
  EXPECT_LT(worst, 0.01);
  EXPECT_LE(max_ratio, 1.0);
  for (const Wall& w : sim.walls().walls()) {
    EXPECT_GT(w.contacts, 10);
    EXPECT_NEAR(w.stress, o.stress, 0.01 * o.stress);
  }
  RecordProperty("settle_steps", r.steps);
  RecordProperty("worst_stress_error_ppm", static_cast<int>(worst * 1e6));
  std::printf("servo: settled in %d steps, worst stress error over hold %.3g, max |v|/cap %.17g\n", r.steps, worst,
              max_ratio);
}

}  // namespace
}  // namespace dem
