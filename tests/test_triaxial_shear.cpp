// Drained triaxial compression on small packings: servo accuracy, strain control, sampling, cycles,
// reproducibility, dilatancy of a dense sample and contraction of a loose one.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <map>
#include <numbers>
#include <stdexcept>

#include "dem/triaxial_shear.hpp"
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

// Quasi-static enough for a small sample: Roux's I = 2e-3 at the time step safety 0.3 these tests
// were written for, so the same strain per step at the shear's (about a thousand steps per 1 %).
constexpr double kTestI = 2e-3 * 0.3 / TriaxialParams::kShearTimeStepSafety;
constexpr double kSigma3 = 100e3;  // [Pa]
TriaxialParams params(double final_strain) {
  TriaxialParams p;
  p.inertial_number = kTestI;
  p.final_strain = final_strain;
  p.sample_interval = 1e-3;
  p.initial_sample_interval = 2e-4;
  return p;
}

// Roux's reduced strain rate (paper 5.2, ref. 57): I = rate sqrt(m / (a sigma3)), m the mean element
// mass, a the diameter of the sphere of that mass. For one sphere a is its diameter exactly; for a
// clump a is below its bounding diameter, so the same I shears faster than with the bounding one.
TEST(Triaxial, InertialNumberIsRouxsWithTheEqualMassSphereDiameter) {
  Simulation one(dem::Material{});
  one.add_element(one.add_template(dem::ElementTemplate::standard(1, 0.0)), 2e-3, dem::Vec3::Zero());
  EXPECT_NEAR(one.grain_diameter(), 4e-3, 1e-15);
  Simulation clump(dem::Material{});
  const dem::ElementTemplate three = dem::ElementTemplate::standard(3, 1.3);
  clump.add_element(clump.add_template(three), 2e-3, dem::Vec3::Zero());
  EXPECT_LT(clump.grain_diameter(), 2.0 * 2e-3 * three.bounding_radius());

  Simulation sim = compacted(19.0);
  double mass = 0.0;
  for (int e = 0; e < sim.element_count(); ++e) mass += sim.element_mass(e);
  mass /= sim.element_count();
  const double rho = sim.material().density;
  const double a = std::cbrt(6.0 * mass / (std::numbers::pi * rho));
  TriaxialParams p = params(2e-4);
  p.sample_interval = 1e-4;
  p.initial_sample_interval = 5e-5;
  const TriaxialResult r = dem::run_triaxial(sim, kSigma3, p);
  EXPECT_NEAR(r.grain_diameter, a, 1e-12 * a);
  // I = rate sqrt(m / (a sigma3)) with the mass itself, not through a.
  EXPECT_NEAR(r.strain_rate * std::sqrt(mass / (a * kSigma3)), p.inertial_number, 1e-9 * p.inertial_number);
}

TEST(Triaxial, HoldsSigma3AndReachesTheFinalStrain) {
  Simulation sim = compacted(19.0);
  const TriaxialResult r = dem::run_triaxial(sim, kSigma3, params(0.02));
  ASSERT_GE(r.samples.size(), 10u);
  std::printf("steps %ld, I %.3g, rate %.3g 1/s, sigma3 max dev %.4f, q_end %.1f Pa, phi_peak %.2f deg\n",
              r.steps, r.inertial_number, r.strain_rate, r.sigma3_max_deviation, r.samples.back().q,
              r.macro.phi_peak_deg);
  // The bound: sigma3 held within 1% at every step of the shear.
  EXPECT_LE(r.sigma3_max_deviation, 0.01);
  // The achieved inertial number is the requested one (same definition, round-off).
  EXPECT_NEAR(r.inertial_number, kTestI, 1e-12);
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
  const TriaxialResult ra = dem::run_triaxial(a, kSigma3, p);
  const TriaxialResult rb = dem::run_triaxial(b, kSigma3, p);
  // Same packing and parameters: identical samples, bit for bit.
  ASSERT_EQ(ra.samples.size(), rb.samples.size());
  for (std::size_t k = 0; k < ra.samples.size(); ++k)
    ASSERT_EQ(std::memcmp(&ra.samples[k], &rb.samples[k], sizeof(dem::TriaxialSample)), 0) << k;
  // The cycle: eps1 rises to ~1.2%, falls while q drops to half, then rises again past 1.2%.
  std::size_t top = 0;
  while (top + 1 < ra.samples.size() && ra.samples[top + 1].eps1 > ra.samples[top].eps1) ++top;
  ASSERT_LT(top + 2, ra.samples.size());
  // The reversal starts at 1.2% and the walls decelerate over 400 steps: half a ramp, 200 steps at
  // the full rate's strain per step, beyond it (~1e-3 here), so the top of the cycle lies within
  // that (with half of it again as margin) above 1.2%.
  const double strain_per_step = ra.strain_rate * a.time_step();
  EXPECT_GE(ra.samples[top].eps1, 0.012);
  EXPECT_LT(ra.samples[top].eps1, 0.012 + 1.5 * 200.0 * strain_per_step) << strain_per_step;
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
  const TriaxialResult rd = dem::run_triaxial(dense, kSigma3, params(0.05));
  const TriaxialResult rl = dem::run_triaxial(loose, kSigma3, params(0.05));
  std::printf("dense n0 %.4f eps_v end %.4f; loose n0 %.4f eps_v min %.4f\n", n_dense, rd.samples.back().eps_v,
              n_loose, rl.samples[rl.samples.size() / 4].eps_v);
  ASSERT_LT(n_dense, n_loose);
  EXPECT_GT(rd.samples.back().eps_v, 0.0);  // dilation at the end (eps_v positive for dilation)
  // The loose sample contracts first: eps_v < 0 over the first quarter of the test.
  double min_ev = 0.0;
  for (std::size_t k = 0; k < rl.samples.size() / 4; ++k) min_ev = std::min(min_ev, rl.samples[k].eps_v);
  EXPECT_LT(min_ev, 0.0);
}

// The shear sets its own time step, stable_time_step(time_step_safety) (default 0.45, 1.5 times the
// preparation's 0.3); 0 keeps the one the simulation has.
TEST(Triaxial, TheShearStepsAtItsOwnTimeStepSafetyOrKeepsTheSimulations) {
  Simulation sim = compacted(19.0);
  const double own = sim.stable_time_step(TriaxialParams::kShearTimeStepSafety);
  EXPECT_DOUBLE_EQ(TriaxialParams{}.time_step_safety, 0.45);
  sim.set_time_step(0.5 * own);
  TriaxialParams p = params(2e-3);
  EXPECT_EQ(dem::run_triaxial(sim, kSigma3, p).time_step, own);
  EXPECT_EQ(sim.time_step(), own);
  Simulation kept = compacted(19.0);
  kept.set_time_step(0.5 * own);
  p.time_step_safety = 0.0;
  EXPECT_EQ(dem::run_triaxial(kept, kSigma3, p).time_step, 0.5 * own);
}

// The shear's larger time step must not change the curve beyond what any small perturbation does. The
// dense sample sheared to 2 % (past its peak at ~1.4 %) at the old time step (safety 0.3) and at the
// default: up to the peak, q within
// 1 % of the peak q sample by sample; after it, where a 200-element sample's q jumps by a few % with
// any perturbation (the old settings with dt 1 % longer print how much), the mean q within 2 % of the
// peak; eps_v within 1e-3 throughout.
TEST(Triaxial, TheCurveDoesNotDependOnTheTimeStep) {
  const auto shear = [](double safety_over_old) {
    Simulation sim = compacted(0.0);
    TriaxialParams p = params(0.02);
    if (safety_over_old > 0.0) p.time_step_safety = 0.3 * safety_over_old;
    return dem::run_triaxial(sim, kSigma3, p);
  };
  const TriaxialResult base = shear(1.0), near = shear(1.01), now = shear(0.0);
  EXPECT_LT(now.steps, 0.7 * base.steps);  // 1 / 1.5, and the fixed 400-step ramp
  std::size_t peak = 0;
  for (std::size_t k = 0; k < base.samples.size(); ++k)
    if (base.samples[k].q > base.samples[peak].q) peak = k;
  const double q_peak = base.samples[peak].q;
  ASSERT_LT(peak + 3, base.samples.size());  // the shear goes past the peak
  struct Gap {
    double before = 0.0, after = 0.0, eps_v = 0.0;
  };
  // Samples are taken at fixed eps1 (within one step's strain), so the k-th samples compare.
  const auto gap = [&](const TriaxialResult& r) {
    Gap g;
    const std::size_t n = std::min(r.samples.size(), base.samples.size());
    double mean_r = 0.0, mean_base = 0.0;
    for (std::size_t k = 0; k < n; ++k) {
      const double dq = std::abs(r.samples[k].q - base.samples[k].q) / q_peak;
      if (k <= peak) g.before = std::max(g.before, dq);
      if (k > peak) mean_r += r.samples[k].q, mean_base += base.samples[k].q;
      g.eps_v = std::max(g.eps_v, std::abs(r.samples[k].eps_v - base.samples[k].eps_v));
    }
    g.after = std::abs(mean_r - mean_base) / ((n - peak - 1) * q_peak);
    return g;
  };
  const Gap g_near = gap(near), g_now = gap(now);
  std::printf("q_peak %.1f kPa at eps1 %.2f %%; dt 1 %% longer / the defaults: before the peak %.2f / %.2f %%, "
              "after (means) %.2f / %.2f %%, eps_v %.2e / %.2e; sigma3 within %.2f / %.2f %%\n",
              q_peak / 1e3, 100 * base.samples[peak].eps1, 100 * g_near.before, 100 * g_now.before,
              100 * g_near.after, 100 * g_now.after, g_near.eps_v, g_now.eps_v, 100 * base.sigma3_max_deviation,
              100 * now.sigma3_max_deviation);
  EXPECT_LT(g_now.before, 0.01);
  EXPECT_LT(g_now.after, 0.02);
  EXPECT_LT(g_now.eps_v, 1e-3);
  EXPECT_LE(now.sigma3_max_deviation, 0.01);
}

TEST(Triaxial, BadParametersAreRejectedWithTheFieldNamed) {
  Simulation sim = compacted(19.0);
  const auto message = [&](const TriaxialParams& p, double sigma3 = kSigma3) {
    try {
      dem::run_triaxial(sim, sigma3, p);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  TriaxialParams p = params(0.02);
  EXPECT_NE(message(p, -5.0).find("sigma3"), std::string::npos);
  p = params(0.02);
  p.final_strain = 2.0;
  EXPECT_NE(message(p).find("final_strain = 2"), std::string::npos) << message(p);
  p = params(0.02);
  p.cycles.push_back({0.05, 0.5});
  EXPECT_NE(message(p).find("cycles[0].at_strain"), std::string::npos) << message(p);
  p = params(0.02);
  p.inertial_number = std::nan("");
  EXPECT_NE(message(p).find("inertial_number"), std::string::npos);
  p = params(0.02);
  p.time_step_safety = 1.5;
  EXPECT_NE(message(p).find("time_step_safety = 1.5"), std::string::npos) << message(p);
  p.time_step_safety = -0.1;
  EXPECT_NE(message(p).find("time_step_safety = -0.1"), std::string::npos) << message(p);
  EXPECT_EQ(sim.walls().wall(2, 0).mode, dem::WallMode::Stress);  // nothing was changed by the rejects
}

}  // namespace
