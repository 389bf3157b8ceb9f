// Drained triaxial compression on small packings: servo accuracy, strain control, sampling, cycles,
// reproducibility, dilatancy of a dense sample and contraction of a loose one.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <map>
#include <stdexcept>

#include "dem/triaxial_test.hpp"
#include "test_support.hpp"

namespace {

using dem::Simulation;
using dem::TriaxialParams;
using dem::TriaxialResult;

// 200 mixed elements compacted by six servo walls to 100 kPa at the given friction, then set to the
// shearing friction 19 deg. Compaction without friction gives a dense sample, with high friction a
// loose one. Each packing is made once per test binary and copied.
Simulation compacted(double compaction_friction_deg) {
  static std::map<double, Simulation> made;
  auto it = made.find(compaction_friction_deg);
  if (it == made.end()) {
    dem::test::PackingOptions o;
    o.count = 200;
    o.max_steps = 30000;
    o.friction_deg = compaction_friction_deg;
    o.stress = 100e3;
    it = made.emplace(compaction_friction_deg, dem::test::make_packing(o)).first;
  }
  Simulation sim = it->second;
  sim.set_friction_deg(19.0);
  return sim;
}

// Quasi-static enough for a small sample (I = 2e-3: about 6,000 steps per 1% of axial strain).
TriaxialParams params(double final_strain) {
  TriaxialParams p;
  p.sigma3 = 100e3;
  p.inertial_number = 2e-3;
  p.final_strain = final_strain;
  p.sample_interval = 1e-3;
  p.initial_sample_interval = 2e-4;
  return p;
}

TEST(Triaxial, HoldsSigma3AndReachesTheFinalStrain) {
  Simulation sim = compacted(19.0);
  const TriaxialResult r = dem::run_triaxial(sim, params(0.02));
  ASSERT_GE(r.samples.size(), 10u);
  std::printf("steps %ld, I %.3g, rate %.3g 1/s, sigma3 max dev %.4f, q_end %.1f Pa, phi_peak %.2f deg\n",
              r.steps, r.inertial_number, r.strain_rate, r.sigma3_max_deviation, r.samples.back().q,
              r.macro.phi_peak_deg);
  // The bound: sigma3 held within 1% at every step of the shear.
  EXPECT_LE(r.sigma3_max_deviation, 0.01);
  // The achieved inertial number is the requested one (same definition, round-off).
  EXPECT_NEAR(r.inertial_number, 2e-3, 1e-12);
  EXPECT_GE(r.samples.back().eps1, 0.02);
  EXPECT_LT(r.samples.back().eps1, 0.02 + 1e-3);
  EXPECT_GT(r.samples.back().q, 0.0);
  EXPECT_GT(r.macro.phi_peak_deg, 10.0);  // a frictional packing has real strength
  for (std::size_t k = 1; k < r.samples.size(); ++k) {
    EXPECT_GT(r.samples[k].eps1, r.samples[k - 1].eps1) << k;  // monotone without cycles
    EXPECT_GT(r.samples[k].step, r.samples[k - 1].step);
  }
  // Sampling: every 2e-4 in the first 1%, then every 1e-3 (within one step's strain).
  EXPECT_NEAR(r.samples[1].eps1, 2e-4, 1e-5);
  // Definitions: q = sigma1 - sigma3, p = (sigma1 + 2 sigma3)/3.
  const auto& s = r.samples.back();
  EXPECT_DOUBLE_EQ(s.q, s.sigma1 - s.sigma3);
  EXPECT_NEAR(s.p, (s.sigma1 + 2.0 * s.sigma3) / 3.0, 1e-9 * s.p);
}

TEST(Triaxial, UnloadReloadCycleAndReproducibility) {
  TriaxialParams p = params(0.02);
  p.cycles.push_back({0.012, 0.5});
  Simulation a = compacted(19.0);
  Simulation b = compacted(19.0);
  const TriaxialResult ra = dem::run_triaxial(a, p);
  const TriaxialResult rb = dem::run_triaxial(b, p);
  // Same packing and parameters: identical samples, bit for bit.
  ASSERT_EQ(ra.samples.size(), rb.samples.size());
  for (std::size_t k = 0; k < ra.samples.size(); ++k)
    ASSERT_EQ(std::memcmp(&ra.samples[k], &rb.samples[k], sizeof(dem::TriaxialSample)), 0) << k;
  // The cycle: eps1 rises to ~1.2%, falls while q drops to half, then rises again past 1.2%.
  std::size_t top = 0;
  while (top + 1 < ra.samples.size() && ra.samples[top + 1].eps1 > ra.samples[top].eps1) ++top;
  ASSERT_LT(top + 2, ra.samples.size());
  // The reversal starts at 1.2% and the walls decelerate over 400 steps (half a ramp of strain
  // beyond it, ~6e-4 here), so the top of the cycle lies within 1e-3 above 1.2%.
  EXPECT_GE(ra.samples[top].eps1, 0.012);
  EXPECT_LT(ra.samples[top].eps1, 0.013);
  std::size_t bottom = top;
  while (bottom + 1 < ra.samples.size() && ra.samples[bottom + 1].eps1 < ra.samples[bottom].eps1) ++bottom;
  EXPECT_GT(bottom, top);                                   // there is an unloading branch
  EXPECT_LT(ra.samples[bottom].q, 0.65 * ra.samples[top].q);  // unloaded to about half (one sample late)
  for (std::size_t k = bottom + 1; k < ra.samples.size(); ++k) EXPECT_GT(ra.samples[k].eps1, ra.samples[k - 1].eps1);
  EXPECT_GE(ra.samples.back().eps1, 0.02);
  EXPECT_LE(ra.sigma3_max_deviation, 0.01);
}

TEST(Triaxial, DenseSampleDilatesLooseSampleContracts) {
  // Compacted without friction (dense) vs at 40 deg (loose), both sheared at 19 deg to 5%.
  Simulation dense = compacted(0.0);
  Simulation loose = compacted(40.0);
  const double n_dense = dense.porosity(), n_loose = loose.porosity();
  const TriaxialResult rd = dem::run_triaxial(dense, params(0.05));
  const TriaxialResult rl = dem::run_triaxial(loose, params(0.05));
  std::printf("dense n0 %.4f eps_v end %.4f; loose n0 %.4f eps_v min %.4f\n", n_dense, rd.samples.back().eps_v,
              n_loose, rl.samples[rl.samples.size() / 4].eps_v);
  ASSERT_LT(n_dense, n_loose);
  EXPECT_GT(rd.samples.back().eps_v, 0.0);  // dilation at the end (eps_v positive for dilation)
  // The loose sample contracts first: eps_v < 0 over the first quarter of the test.
  double min_ev = 0.0;
  for (std::size_t k = 0; k < rl.samples.size() / 4; ++k) min_ev = std::min(min_ev, rl.samples[k].eps_v);
  EXPECT_LT(min_ev, 0.0);
}

TEST(Triaxial, BadParametersAreRejectedWithTheFieldNamed) {
  Simulation sim = compacted(19.0);
  const auto message = [&](const TriaxialParams& p) {
    try {
      dem::run_triaxial(sim, p);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  TriaxialParams p = params(0.02);
  p.sigma3 = -5.0;
  EXPECT_NE(message(p).find("sigma3"), std::string::npos);
  p = params(0.02);
  p.final_strain = 2.0;
  EXPECT_NE(message(p).find("final_strain = 2"), std::string::npos) << message(p);
  p = params(0.02);
  p.cycles.push_back({0.05, 0.5});
  EXPECT_NE(message(p).find("cycles[0].at_strain"), std::string::npos) << message(p);
  p = params(0.02);
  p.inertial_number = std::nan("");
  EXPECT_NE(message(p).find("inertial_number"), std::string::npos);
  EXPECT_EQ(sim.walls().wall(2, 0).mode, dem::WallMode::Stress);  // nothing was changed by the rejects
}

}  // namespace
