// Early stop of calibration candidates (dem/early_stop.hpp): the rule against synthetic curves (it
// stops when it must, never while the final value could still land within the tolerance, and its
// verdict does not depend on how much of the curve it saw), the replicates' combination, and the
// planner with early-stopped evaluations (dem/calibration.hpp).
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <optional>
#include <string>
#include <vector>

#include "dem/calibration.hpp"
#include "dem/early_stop.hpp"
#include "dem/random.hpp"
#include "dem/triaxial_analysis.hpp"

namespace {

using dem::MacroParameters;
using dem::TriaxialCurve;
using namespace dem::calibration;

constexpr double kSigma3 = 100e3;  // [Pa]
constexpr double kDeg = std::numbers::pi / 180.0;

/// A drained triaxial curve to eps1 = 20 % in `n` samples: the mobilised angle rises to `peak_deg` at
/// eps1 = `peak_at` and softens to `critical_deg`, plus uniform noise of +- `noise_deg` per sample.
TriaxialCurve curve(double peak_deg, double critical_deg, double peak_at, int n = 400, double noise_deg = 0.0,
                    std::uint64_t seed = 1) {
  dem::PortableRng rng(seed);
  TriaxialCurve c;
  for (int k = 0; k < n; ++k) {
    const double eps1 = 0.2 * k / (n - 1);
    const double x = eps1 / peak_at;
    double phi = x <= 1.0 ? peak_deg * (2.0 * x - x * x)
                          : critical_deg + (peak_deg - critical_deg) * std::exp(-(eps1 - peak_at) / 0.03);
    phi += noise_deg * (2.0 * rng.uniform() - 1.0);
    const double s = std::sin(std::max(phi, 0.0) * kDeg);
    c.eps1.push_back(eps1);
    c.eps_v.push_back(0.3 * eps1);
    c.sigma3.push_back(kSigma3);
    c.sigma1.push_back(kSigma3 * (1.0 + s) / (1.0 - s));  // sin phi = q / (sigma1 + sigma3)
  }
  return c;
}

TriaxialCurve prefix(const TriaxialCurve& c, std::size_t n) {
  TriaxialCurve p;
  p.eps1.assign(c.eps1.begin(), c.eps1.begin() + n);
  p.eps_v.assign(c.eps_v.begin(), c.eps_v.begin() + n);
  p.sigma1.assign(c.sigma1.begin(), c.sigma1.begin() + n);
  p.sigma3.assign(c.sigma3.begin(), c.sigma3.begin() + n);
  return p;
}

Targets targets_with_peak(double phi_peak_deg) {
  Targets t;
  t.phi_c_deg = 30.0;
  t.nu0 = 0.25;
  t.E0 = 50e6;
  t.phi_peak_deg = phi_peak_deg;
  return t;
}

TEST(EarlyStop, StopsStepDOnceTheSmoothedPeakPassesTargetPlusTolerance) {
  const TriaxialCurve c = curve(42.0, 33.0, 0.03);
  const double final_peak = dem::analyse_triaxial(c).phi_peak_deg;
  const Settings s;  // tolerance 0.5 deg
  const Targets t = targets_with_peak(38.0);
  const auto v = early_stop(Step::Friction, t, s, c);
  ASSERT_TRUE(v.has_value());
  EXPECT_GT(v->bound, 38.5);
  EXPECT_LE(v->bound, final_peak);  // a lower bound of what the full run gives
  EXPECT_DOUBLE_EQ(v->limit, 38.5);
  EXPECT_LT(v->eps1, 0.03);  // before the peak: most of the run saved
  EXPECT_EQ(v->eps1, c.eps1[v->samples - 1]);
  EXPECT_NE(describe(*v).find("phi_peak >= "), std::string::npos) << describe(*v);
  EXPECT_NE(describe(*v).find("38.50 deg"), std::string::npos) << describe(*v);
  // The same verdict from every prefix that holds it, none from a shorter one.
  for (std::size_t n = 0; n <= c.eps1.size(); ++n) {
    const auto w = early_stop(Step::Friction, t, s, prefix(c, n));
    if (n < v->samples) {
      EXPECT_FALSE(w.has_value()) << n;
    } else {
      ASSERT_TRUE(w.has_value()) << n;
      EXPECT_EQ(w->bound, v->bound);
      EXPECT_EQ(w->samples, v->samples);
    }
  }
}

TEST(EarlyStop, NeverStopsACandidateThatLandsWithinTheToleranceOrBelow) {
  const Settings s;
  for (double peak : {36.0, 40.0, 44.0}) {
    const TriaxialCurve c = curve(peak, peak - 6.0, 0.04, 300, 0.3, 7);
    const double final_peak = dem::analyse_triaxial(c).phi_peak_deg;
    // Targets whose tolerance band holds the final value (at its edges too), and targets above it.
    for (double target : {final_peak - 0.5, final_peak, final_peak + 0.5, final_peak + 3.0}) {
      const Targets t = targets_with_peak(target);
      for (std::size_t n = 0; n <= c.eps1.size(); ++n)
        ASSERT_FALSE(early_stop(Step::Friction, t, s, prefix(c, n)).has_value())
            << "peak " << final_peak << " target " << target << " prefix " << n;
    }
  }
}

TEST(EarlyStop, IsConservativeOnNoisyCurvesForAnyTarget) {
  // Whatever the curve and the target: a verdict means the final phi_peak lies above target + tol,
  // and the final curve gives the same verdict (a job that ended before the driver looked).
  Settings s;
  s.tolerance_phi_peak_deg = 0.3;
  int stopped = 0;
  for (std::uint64_t seed = 1; seed <= 40; ++seed) {
    dem::PortableRng rng(seed);
    const double peak = 30.0 + 15.0 * rng.uniform();
    const TriaxialCurve c = curve(peak, peak - 8.0 * rng.uniform(), 0.01 + 0.15 * rng.uniform(), 200, 1.5, seed);
    const double final_peak = dem::analyse_triaxial(c).phi_peak_deg;
    const Targets t = targets_with_peak(28.0 + 20.0 * rng.uniform());
    const auto full = early_stop(Step::Friction, t, s, c);
    for (std::size_t n = 5; n <= c.eps1.size(); n += 7) {
      const auto v = early_stop(Step::Friction, t, s, prefix(c, n));
      if (!v) continue;
      EXPECT_GT(final_peak, t.phi_peak_deg + s.tolerance_phi_peak_deg) << seed;
      EXPECT_LE(v->bound, final_peak) << seed;
      ASSERT_TRUE(full.has_value()) << seed;
      EXPECT_EQ(v->bound, full->bound) << seed;
    }
    stopped += full.has_value();
  }
  EXPECT_GT(stopped, 5);  // the test exercised stops, not only their absence
}

TEST(EarlyStop, StepsABAndCHaveNoRule) {
  // phi_c needs the end of the curve; E0 and nu0 a window set by the final peak of q.
  const TriaxialCurve c = curve(45.0, 40.0, 0.02);
  const MacroParameters m = dem::analyse_triaxial(c);
  Targets t = targets_with_peak(30.0);
  t.phi_c_deg = m.phi_c_deg - 8.0;
  t.nu0 = m.nu0 - 0.3;
  t.E0 = m.E0 * 0.1;
  for (Step step : {Step::Angularity, Step::StiffnessRatio, Step::ContactModulus})
    EXPECT_FALSE(early_stop(step, t, Settings{}, c).has_value()) << step_label(step);
}

TEST(EarlyStop, RefusesColumnsOfDifferentLengths) {
  TriaxialCurve c = curve(40.0, 35.0, 0.03, 20);
  c.sigma3.pop_back();
  try {
    early_stop(Step::Friction, targets_with_peak(30.0), Settings{}, c);
    FAIL() << "no error";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("(20, 20, 20, 19)"), std::string::npos) << e.what();
  }
}

EarlyStop fired(double bound, double eps1) {
  EarlyStop s;
  s.bound = bound;
  s.limit = 36.5;
  s.eps1 = eps1;
  s.samples = static_cast<std::size_t>(eps1 * 1000);
  return s;
}

TEST(EarlyStop, ACandidateStopsOnlyWhenEveryReplicateWithAResultFired) {
  ReplicateProgress a{fired(38.0, 0.02), false}, b{fired(37.0, 0.03), false};
  ReplicateProgress running{std::nullopt, false}, failed{std::nullopt, true};
  EXPECT_FALSE(candidate_early_stop({}).has_value());
  EXPECT_FALSE(candidate_early_stop({a, running}).has_value());  // the running one may pull the mean back
  EXPECT_FALSE(candidate_early_stop({failed}).has_value());
  const auto both = candidate_early_stop({a, failed, b});
  ASSERT_TRUE(both.has_value());
  EXPECT_DOUBLE_EQ(both->bound, 37.5);  // the mean of the two that will have a result
  EXPECT_EQ(both->replicates, 2);
  EXPECT_DOUBLE_EQ(both->eps1, 0.03);
  EXPECT_NE(describe(*both).find("the mean phi_peak of 2 replicates >= 37.50 deg"), std::string::npos)
      << describe(*both);
}

// --- The planner with early-stopped candidates ------------------------------------------------------

// A model with the signs of the paper's Table 1; phi_peak = 18 + 0.6 phi_mu + 4 ang.
MacroParameters trend(const Parameters& p) {
  MacroParameters m;
  m.phi_c_deg = 20.0 + 8.0 * p.angularity;
  m.nu0 = 0.35 - 0.3 * p.stiffness_ratio;
  m.E0 = 0.03 * p.contact_modulus;
  m.phi_peak_deg = 18.0 + 0.6 * p.friction_deg + 4.0 * p.angularity;
  m.psi_deg = 10.0;
  return m;
}

Parameters start() {
  Parameters p;
  p.angularity = 0.5;
  p.stiffness_ratio = 0.2;
  p.contact_modulus = 300e6;
  p.friction_deg = 35.0;  // phi_peak 41 against a target of 36.8: step (d) walks down
  return p;
}

Targets truth_targets() {
  Parameters truth = start();
  truth.angularity = 0.8;
  truth.stiffness_ratio = 0.3;
  truth.contact_modulus = 500e6;
  truth.friction_deg = 23.0;
  return targets_from(trend(truth));
}

/// Drives a campaign; with `stop`, step (d) candidates above target + tolerance are recorded as
/// stopped early with a bound halfway between that limit and their value (what a partial curve
/// shows). Returns the plan; `history` receives the evaluations.
Plan drive(const Settings& s, const Targets& t, bool stop, std::vector<Evaluation>& history,
           const Parameters& from = start()) {
  history.clear();
  for (int round = 0; round < 200; ++round) {
    const Plan p = plan(s, t, from, history);
    if (p.done) return p;
    for (const Parameters& c : p.candidates) {
      Evaluation e;
      e.step = p.step;
      e.params = c;
      e.ok = true;
      e.macro = trend(c);
      const double limit = t.phi_peak_deg + s.tolerance_phi_peak_deg;
      if (stop && e.step == Step::Friction && e.macro.phi_peak_deg > limit)
        e.early_stop_bound = 0.5 * (limit + e.macro.phi_peak_deg);
      history.push_back(e);
    }
  }
  ADD_FAILURE() << "no end";
  return {};
}

TEST(EarlyStopPlanner, UsesStoppedCandidatesAsPointsAboveTheTargetAndNeverAsTheBest) {
  const Targets t = truth_targets();
  Settings s;
  s.budget = 60;
  s.candidates_per_round = 2;
  std::vector<Evaluation> h;
  const Plan p = drive(s, t, true, h);
  ASSERT_TRUE(p.done);
  EXPECT_FALSE(p.failed);
  ASSERT_GE(p.steps.size(), 4u);
  const StepOutcome& d = p.steps.at(3);
  EXPECT_EQ(d.status, StepStatus::Converged);
  EXPECT_NEAR(d.reached, t.phi_peak_deg, s.tolerance_phi_peak_deg);
  int stopped = 0;
  for (const Evaluation& e : h) stopped += e.early_stop_bound.has_value();
  EXPECT_GE(stopped, 1);
  ASSERT_GE(p.best_index, 0);
  EXPECT_FALSE(h[p.best_index].early_stop_bound.has_value());
  EXPECT_FALSE(h[d.best_index].early_stop_bound.has_value());
  // The closing check ran on the best candidate's full value.
  EXPECT_NE(d.note.find("psi = 10"), std::string::npos) << d.note;
  // The replay of that history is the same plan (the server's restart).
  const Plan again = plan(s, t, start(), h);
  EXPECT_EQ(again.best, p.best);
  EXPECT_EQ(again.message, p.message);
}

TEST(EarlyStopPlanner, ABracketWithAStoppedEndIsSplitEvenlyNotBySecant) {
  // Truth phi_mu 22 (phi_peak target about 34.4); step (d) starts at 20 (below, a value) and walks up:
  // 24 and 28, both above the limit (stopped). The bracket [20, 24] has a stopped end, so the next
  // round is its thirds, not a secant root through the bound.
  Parameters truth = start();
  truth.angularity = 0.8;
  truth.stiffness_ratio = 0.3;
  truth.contact_modulus = 500e6;
  truth.friction_deg = 22.0;
  const Targets t = targets_from(trend(truth));
  Parameters from = start();
  from.friction_deg = 20.0;
  Settings s;
  s.candidates_per_round = 2;
  s.budget = 60;
  std::vector<Evaluation> h;
  const Plan full = drive(s, t, true, h, from);
  ASSERT_TRUE(full.done);
  std::size_t first = 0;
  while (first < h.size() && h[first].step != Step::Friction) ++first;
  ASSERT_LE(first + 3, h.size());
  EXPECT_DOUBLE_EQ(h[first].params.friction_deg, 24.0);
  EXPECT_TRUE(h[first].early_stop_bound.has_value());
  EXPECT_DOUBLE_EQ(h[first + 1].params.friction_deg, 28.0);
  EXPECT_TRUE(h[first + 1].early_stop_bound.has_value());
  ASSERT_EQ(h[first + 2].step, Step::Friction);
  EXPECT_NEAR(h[first + 2].params.friction_deg, 20.0 + 4.0 / 3.0, 1e-9);
  if (h.size() > first + 3 && h[first + 3].step == Step::Friction) {
    EXPECT_NEAR(h[first + 3].params.friction_deg, 20.0 + 8.0 / 3.0, 1e-9);
  }
}

TEST(EarlyStopPlanner, WithoutStopsTheCampaignIsTheSameAsBefore) {
  // Early stop on but nothing stopped, against early stop off: the same history and result.
  const Targets t = truth_targets();
  Settings on, off;
  off.early_stop = false;
  std::vector<Evaluation> a, b;
  const Plan pa = drive(on, t, false, a);
  const Plan pb = drive(off, t, false, b);
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) EXPECT_EQ(a[i].params, b[i].params) << i;
  EXPECT_EQ(pa.message, pb.message);
}

TEST(EarlyStopPlanner, RefusesStopsItDoesNotMake) {
  const Targets t = truth_targets();
  Settings s;
  std::vector<Evaluation> h;
  drive(s, t, true, h);
  // Step (a) candidates are never stopped early.
  std::vector<Evaluation> bad(h.begin(), h.begin() + 1);
  ASSERT_EQ(bad[0].step, Step::Angularity);
  bad[0].early_stop_bound = 40.0;
  EXPECT_THROW(plan(s, t, start(), bad), std::invalid_argument);
  // A campaign with early stop off has none.
  Settings off = s;
  off.early_stop = false;
  bool any = false;
  for (const Evaluation& e : h) any = any || e.early_stop_bound.has_value();
  ASSERT_TRUE(any);
  try {
    plan(off, t, start(), h);
    FAIL() << "no error";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("early stop is off"), std::string::npos) << e.what();
  }
}

TEST(EarlyStopPlanner, EveryCandidateStoppedLeavesABoundAsTheResultAndNoPsiCheck) {
  // The friction range's bottom still lands above the target, and the start of step (d) is not
  // evaluated (step (c) fixed at another E_c): every step (d) point is a bound.
  Targets t = truth_targets();
  t.phi_peak_deg = 20.0;  // below what phi_mu = 15 reaches (18 + 9 + 4 ang)
  Settings s;
  s.budget = 80;
  s.contact_modulus = {400e6, 400e6};  // fixed at a value other than the start's: no evaluated start
  std::vector<Evaluation> h;
  const Plan p = drive(s, t, true, h);
  ASSERT_TRUE(p.done);
  ASSERT_GE(p.steps.size(), 4u);
  const StepOutcome& d = p.steps.at(3);
  EXPECT_EQ(d.status, StepStatus::OutOfRange);
  ASSERT_GE(d.best_index, 0);
  EXPECT_TRUE(h[d.best_index].early_stop_bound.has_value());
  EXPECT_NE(d.note.find("every candidate was stopped early"), std::string::npos) << d.note;
  EXPECT_NE(d.note.find("psi not checked: the calibrated candidate was stopped early"), std::string::npos) << d.note;
  EXPECT_FALSE(d.interval.available);
}

}  // namespace
