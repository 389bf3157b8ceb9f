// StallWatch (dem/stall_watch.hpp): a stage that stops getting nearer to its end fails early, one
// that still converges however slowly does not; and the protocols that wait for a state use it.
#include <gtest/gtest.h>

#include <functional>
#include <stdexcept>
#include <string>

#include "dem/sample_preparation.hpp"
#include "dem/stall_watch.hpp"
#include "test_support.hpp"

namespace dem {
namespace {

TEST(StallWatch, AConstantDistanceStallsAfterTheWindow) {
  StallWatch w(1000, 0);
  long stalled_at = -1;
  for (long step = 50; step <= 5000; step += 50)
    if (w.stalled(step, 3.0, 0.5)) {
      stalled_at = step;
      break;
    }
  // The first check sets the mark (step 50); more than 1000 steps without progress after it.
  EXPECT_EQ(stalled_at, 1100);
}

TEST(StallWatch, TenPercentNearerOrADenserPackingIsProgress) {
  StallWatch w(1000, 0);
  EXPECT_FALSE(w.stalled(100, 10.0, 0.5));
  EXPECT_FALSE(w.stalled(1000, 9.5, 0.5));      // 5 % nearer: not progress
  EXPECT_FALSE(w.stalled(1050, 8.9, 0.5));      // 11 % nearer: progress, the mark moves
  EXPECT_EQ(w.steps_since_progress(1050), 0);
  EXPECT_FALSE(w.stalled(2000, 20.0, 0.49995)); // farther, 5e-5 denser: not progress
  EXPECT_FALSE(w.stalled(2040, 20.0, 0.4998));  // 2e-4 denser: progress
  EXPECT_EQ(w.steps_since_progress(2040), 0);
  EXPECT_EQ(w.longest_plateau(), 950);
  // The window is now half the stage's steps: 1550 at step 3100 (1060 since progress), 2100 at
  // 4200 (2160 since progress).
  EXPECT_FALSE(w.stalled(3100, 19.0, 0.4998));
  EXPECT_TRUE(w.stalled(4200, 19.0, 0.4998));
}

TEST(StallWatch, ASlowlyConvergingStageIsNotStalledTheWindowGrowsWithIt) {
  // distance ~ 1e4 / t: 10 % nearer each time the stage runs 11 % longer, never within 1000 steps
  // once t > 10,000, but within half the stage's steps.
  StallWatch w(1000, 0);
  for (long t = 100; t <= 10'000'000; t += 100) ASSERT_FALSE(w.stalled(t, 1e4 / static_cast<double>(t), 0.5)) << t;
  EXPECT_GT(w.longest_plateau(), 1000);
  EXPECT_EQ(w.window(10'000'000), 5'000'000);
}

TEST(StallWatch, ANewStageStartsAFreshWindow) {
  StallWatch w(1000, 0);
  for (long t = 100; t <= 900; t += 100) EXPECT_FALSE(w.stalled(t, 5.0, 0.5));
  w.start(1000);
  for (long t = 1100; t <= 2000; t += 100) EXPECT_FALSE(w.stalled(t, 5.0, 0.5));
  EXPECT_EQ(w.steps_in_stage(2000), 1000);
  EXPECT_TRUE(w.stalled(2200, 5.0, 0.5));
}

std::string runtime_error_of(const std::function<void()>& f) { return test::message_of<std::runtime_error>(f); }

/// 40 1R elements, seed 1, growth rate 1e-3, E_c 10 MPa, phi_mu 30 deg (dem-fault-load-bench's jobs).
struct FortyElements {
  SampleSpec sample;
  Material material;
  RefdParams refd;
  FortyElements() {
    sample.spheres_per_element = 1;
    sample.angularity = 0.0;
    sample.elements = 40;
    sample.seed = 1;
    material.contact_modulus = 10e6;
    material.friction_deg = 30.0;
    refd.growth_rate = 1e-3;
  }
};

// 40 1R elements at sigma0 1 kPa, E_c 10 MPa, damping 0.05 (the defaults of dem-fault-load-bench's
// jobs before it prepared at 0.2): the wall stress settles within 5 % of sigma0 but the rattlers keep
// the unbalanced-force ratio at 0.05-0.07, above 0.01, for ever. Before the watch, this ran the
// 20-million-step budget (minutes here, hours at 8,000 elements); now it fails at 1.5 times the
// step where it stopped improving, naming the phase and every criterion.
TEST(StallWatch, AnREFDPhaseThatNeverSettlesFailsNamingWhatItWaitsOn) {
  FortyElements f;
  const SampleSpec& s = f.sample;
  const Material& m = f.material;
  RefdParams& p = f.refd;
  p.stall_steps = 20'000;
  long steps = 0;
  const std::string e = runtime_error_of([&] {
    find_porosity_bounds(s, m, p, [&](const Progress& pr) { steps = pr.step; });
  });
  std::printf("%s\n(last progress report at step %ld)\n", e.c_str(), steps);
  EXPECT_NE(e.find("REFD: phase growth at phi_mu = 30 deg made no progress towards a stable state in "),
            std::string::npos);
  EXPECT_NE(e.find("stall_steps = 20000"), std::string::npos);
  EXPECT_NE(e.find("unbalanced-force ratio"), std::string::npos);
  EXPECT_NE(e.find("(below 0.01)"), std::string::npos);
  EXPECT_LT(steps, 2'000'000);
  // The same sample with the old preparation damping settles: the watch does not fail a good run.
  p.damping = 0.2;
  const PorosityBounds b = find_porosity_bounds(s, m, p);
  EXPECT_GT(b.n_max, b.n_min);
}

TEST(StallWatch, IsotropicCompressionThatCannotMeetItsToleranceFails) {
  FortyElements f;
  const SampleSpec& s = f.sample;
  const Material& m = f.material;
  RefdParams& p = f.refd;
  p.damping = 0.2;
  const PorosityBounds b = find_porosity_bounds(s, m, p);
  Simulation sim(m);
  prepare_sample(s, m, p, b, 0.5, &sim);
  // An unbalanced-force ratio of 1e-12 is below what a 40-element packing's rattlers allow.
  const std::string e = runtime_error_of([&] {
    compress_isotropically(sim, 20e3, 0.01, 1e-12, 20'000'000, {}, Resumable{}, 20'000);
  });
  std::printf("%s\n", e.c_str());
  EXPECT_NE(e.find("compress_isotropically: no progress towards sigma3 in "), std::string::npos);
  EXPECT_NE(e.find("stall_steps = 20000"), std::string::npos);
  EXPECT_NE(e.find("(below 1e-12)"), std::string::npos);
}

TEST(StallWatch, TheStallStepsAreChecked) {
  RefdParams p;
  p.stall_steps = 0;
  try {
    p.validate();
    FAIL() << "stall_steps = 0 accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("stall_steps = 0"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace dem
