// FIRE relaxation (dem/fire_relaxation.hpp) against an analytic static state: a sphere pressed
// between two frictionless walls, whose only minimum of the elastic energy is the centre of the gap.
// Without damping the sphere oscillates about it for ever (the linear springs conserve energy);
// FIRE brings it to rest there. Plus the time-step bound and the checkpoint round trip.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "dem/checkpoint.hpp"
#include "dem/element_template.hpp"
#include "dem/fire_relaxation.hpp"
#include "dem/material.hpp"
#include "dem/sample_preparation.hpp"
#include "dem/simulation.hpp"
#include "dem/walls.hpp"

namespace {

using dem::Vec3;

constexpr double kR = 1e-3;           // sphere radius [m]
constexpr double kOverlap = 1e-3 * kR;  // each wall's overlap with the sphere at the centre [m]
constexpr double kGap = 2.0 * kR - 2.0 * kOverlap;  // wall to wall along x [m]
constexpr double kOffset = 0.5 * kOverlap;           // start this far from the centre [m]

// The sphere between the two x walls (the others far away), at rest, kOffset from the centre.
dem::Simulation pressed_sphere() {
  dem::Material m;
  m.local_damping = 0.0;
  dem::Simulation sim(m);
  const int t = sim.add_template(dem::ElementTemplate::standard(1, 0.0));
  sim.set_walls(dem::WallBox(Vec3(0.0, -5 * kR, -5 * kR), Vec3(kGap, 5 * kR, 5 * kR)));
  sim.add_element(t, kR, Vec3(0.5 * kGap + kOffset, 0.0, 0.0));
  sim.set_time_step(sim.stable_time_step());
  return sim;
}

double offset(const dem::Simulation& sim) { return sim.positions()[0][0] - 0.5 * kGap; }

// Largest |offset| over the last `window` of `steps` steps (FIRE after each step when given).
double last_amplitude(dem::Simulation& sim, dem::FireRelaxation* fire, int steps, int window) {
  double amp = 0.0;
  for (int k = 0; k < steps; ++k) {
    sim.step();
    if (fire) fire->after_step(sim);
    if (k >= steps - window) amp = std::max(amp, std::abs(offset(sim)));
  }
  return amp;
}

TEST(FireRelaxation, BringsAnUndampedSphereBetweenWallsToRestAtTheCentre) {
  // The oscillation period is 2 pi sqrt(m / 2k), ~15 stable time steps: 3,000 steps are ~200 periods.
  dem::Simulation free = pressed_sphere();
  const double free_amp = last_amplitude(free, nullptr, 3000, 100);
  dem::Simulation relaxed = pressed_sphere();
  dem::FireRelaxation fire(2.0);
  const double fire_amp = last_amplitude(relaxed, &fire, 3000, 100);
  std::printf("amplitude over the last 100 of 3,000 steps: free %.3g, FIRE %.3g (start %.3g m)\n", free_amp,
              fire_amp, kOffset);
  // Energy is conserved without damping: the amplitude stays the start offset (leapfrog's energy
  // error is bounded; 10 % margin).
  EXPECT_GT(free_amp, 0.9 * kOffset);
  // FIRE: at rest at the centre, 1e-6 of the start offset (the forces there are 1e-6 of the start's).
  EXPECT_LT(fire_amp, 1e-6 * kOffset);
  EXPECT_LT(relaxed.velocities()[0].norm() * relaxed.time_step(), 1e-6 * kOffset);
  // The time step stays within [0.25, 2] stable steps and is the factor times the stable one.
  EXPECT_GE(fire.time_step_factor(), 0.25);
  EXPECT_LE(fire.time_step_factor(), 2.0);
  EXPECT_DOUBLE_EQ(relaxed.time_step(), fire.time_step_factor() * relaxed.stable_time_step());
}

TEST(FireRelaxation, ResumesFromItsCheckpointBitForBit) {
  dem::Simulation a = pressed_sphere();
  dem::FireRelaxation fa(2.0);
  last_amplitude(a, &fa, 7, 1);  // mid-way: a few positive steps and a stop behind it
  dem::BinaryWriter w;
  fa.save(w);
  a.save_state(w);
  const std::string blob = w.take();
  dem::BinaryReader r(blob);
  dem::FireRelaxation fb(3.0);
  fb.load(r);
  dem::Simulation b = pressed_sphere();
  b.load_state(r);
  EXPECT_EQ(fb.time_step_factor(), fa.time_step_factor());
  last_amplitude(a, &fa, 200, 1);
  last_amplitude(b, &fb, 200, 1);
  EXPECT_EQ(a.positions()[0][0], b.positions()[0][0]);
  EXPECT_EQ(a.velocities()[0][0], b.velocities()[0][0]);
  EXPECT_EQ(a.time_step(), b.time_step());
}

// REFD's FIRE stages defer each step's mix to the next step's radius update (one pass over the
// elements, RefdRunner::one_step): that path must leave the state after_step leaves, bit for bit.
// 400 3R elements of a generated cloud, thrown together, radii growing 0.1 % a step; tolerance 0.
TEST(FireRelaxation, TheMixAppliedWithTheNextRadiiIsAfterStepBitForBit) {
  dem::SampleSpec spec;
  spec.elements = 400;
  spec.box_volume = 1e-6;
  spec.seed = 3;
  dem::Simulation a = dem::generate_sample(spec, dem::Material{});
  const double speed = 0.05 * 0.01 / (300 * a.time_step());
  for (int e = 0; e < a.element_count(); ++e)
    a.set_motion(e, speed * Vec3(std::sin(e), std::cos(3.0 * e), std::sin(7.0 * e)), Vec3::Zero());
  std::vector<double> base(a.element_count());
  for (int e = 0; e < a.element_count(); ++e) base[e] = a.element_radius(e);
  dem::Simulation b = a;
  dem::FireRelaxation fa(2.0), fb(2.0);
  dem::FireRelaxation::Mix mix;
  bool pending = false;
  int stops = 0;
  for (int k = 1; k <= 400; ++k) {
    const double scale = std::pow(1.001, k);
    a.scale_element_radii(base, scale);
    a.step();
    fa.after_step(a);
    if (pending) {
      b.scale_element_radii(base, scale, [&](int e, Vec3& v, Vec3& w) { mix(b, e, v, w); });
    } else {
      b.scale_element_radii(base, scale);
    }
    b.step();
    mix = fb.next_mix(b);
    pending = true;
    stops += mix.stop;
  }
  dem::FireRelaxation::apply(b, mix);
  EXPECT_GT(stops, 0);       // both branches of FIRE ran
  EXPECT_LT(stops, 400);
  EXPECT_GT(a.sphere_contact_count(), 0);
  EXPECT_EQ(fa.time_step_factor(), fb.time_step_factor());
  EXPECT_EQ(a.time_step(), b.time_step());
  for (int e = 0; e < a.element_count(); ++e) {
    ASSERT_EQ(a.positions()[e], b.positions()[e]) << "element " << e;
    ASSERT_EQ(a.velocities()[e], b.velocities()[e]) << "element " << e;
    ASSERT_EQ(a.angular_velocities()[e], b.angular_velocities()[e]) << "element " << e;
  }
  ASSERT_EQ(a.sphere_positions(), b.sphere_positions());
}

TEST(FireRelaxation, RefusesABadFactorAndABadState) {
  EXPECT_THROW(dem::FireRelaxation(0.5), std::invalid_argument);
  EXPECT_THROW(dem::FireRelaxation(11.0), std::invalid_argument);
  dem::BinaryWriter w;
  w.u32(0x46495245);  // "FIRE", then a factor above its maximum
  w.f64(2.0);
  w.f64(0.1);
  w.f64(5.0);
  w.i64(0);
  const std::string blob = w.take();
  dem::BinaryReader r(blob);
  dem::FireRelaxation f;
  EXPECT_THROW(f.load(r), dem::CheckpointError);
}

}  // namespace
