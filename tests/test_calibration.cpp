// The calibration planner (dem/calibration.hpp): the paper's four steps against analytic models whose
// answer is known, the 2R -> 3R switch, ranges, budget, failures, the replay contract, and a small
// self-consistency campaign on the DEM itself.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <numbers>
#include <string>
#include <vector>

#include "dem/calibration.hpp"
#include "calibration_support.hpp"
#include "dem/element_template.hpp"
#include "dem/job.hpp"
#include "dem/random.hpp"

namespace {

using dem::MacroParameters;
using dem::calibration::Evaluation;
using dem::calibration::Parameters;
using dem::calibration::Plan;
using dem::calibration::Settings;
using dem::calibration::Step;
using dem::calibration::StepStatus;
using dem::calibration::Targets;

using Model = std::function<std::optional<MacroParameters>(const Parameters&)>;

/// A driver like the server's: evaluate each proposed round, append, plan again.
Plan drive(const Settings& s, const Targets& t, const Parameters& start, const Model& model,
           std::vector<Evaluation>* history_out = nullptr, int* rounds = nullptr) {
  std::vector<Evaluation> history;
  int r = 0;
  for (;;) {
    const Plan p = dem::calibration::plan(s, t, start, history);
    if (p.done) {
      if (history_out) *history_out = history;
      if (rounds) *rounds = r;
      return p;
    }
    EXPECT_FALSE(p.candidates.empty());
    EXPECT_LE(static_cast<int>(p.candidates.size()), s.candidates_per_round);
    ++r;
    for (const Parameters& c : p.candidates) {
      Evaluation e;
      e.step = p.step;
      e.params = c;
      const auto m = model(c);
      e.ok = m.has_value();
      if (m) e.macro = *m;
      history.push_back(e);
    }
    if (r > 400) {
      ADD_FAILURE() << "no end after 400 rounds";
      return p;
    }
  }
}

// Analytic trends with the signs of the paper's Table 1: phi_c rises with ang (more with 3R), nu0
// falls with alpha, E0 proportional to E_c, phi_peak rises with phi_mu; weak cross-dependences so
// that the sequential steps matter.
MacroParameters analytic(const Parameters& p) {
  MacroParameters m;
  const double model = p.spheres_per_element == 3 ? 4.0 : 0.0;
  m.phi_c_deg = 22.0 + model + 7.0 * p.angularity + 0.02 * (p.friction_deg - 25.0);
  m.nu0 = 0.32 - 0.25 * p.stiffness_ratio + 0.01 * p.angularity;
  m.E0 = 0.02 * p.contact_modulus * (1.0 + 0.5 * p.stiffness_ratio);
  m.phi_peak_deg = m.phi_c_deg + 0.35 * (p.friction_deg - 15.0) + 0.5 * p.angularity;
  return m;
}

Targets targets_of(const MacroParameters& m) { return dem::calibration::targets_from(m); }

Parameters params(int model, double ang, double alpha, double ec, double phi) {
  Parameters p;
  p.spheres_per_element = model;
  p.angularity = ang;
  p.stiffness_ratio = alpha;
  p.contact_modulus = ec;
  p.friction_deg = phi;
  return p;
}

/// What plan() says of `s` at the start of a campaign: its refusal's message, or "accepted".
std::string plan_error(const Settings& s, const Targets& t) {
  try {
    dem::calibration::plan(s, t, params(2, 0.4, 0.1, 800e6, 20.0), {});
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "accepted";
}

TEST(CalibrationPlanner, RecoversKnownParametersOfAnAnalyticModel) {
  const Parameters truth = params(2, 0.9, 0.3, 400e6, 28.0);
  const Targets t = targets_of(analytic(truth));
  Settings s;
  s.budget = 60;
  s.candidates_per_round = 3;
  int rounds = 0;
  std::vector<Evaluation> h;
  const Plan p = drive(s, t, params(2, 0.4, 0.1, 800e6, 20.0), analytic, &h, &rounds);
  ASSERT_TRUE(p.done);
  EXPECT_FALSE(p.failed);
  ASSERT_EQ(p.steps.size(), 4u);
  for (const auto& o : p.steps) EXPECT_EQ(o.status, StepStatus::Converged) << step_label(o.step);
  const MacroParameters got = analytic(p.best);
  // Each target within its tolerance (the later steps do not undo the earlier ones much: small
  // cross-dependences in this model).
  EXPECT_NEAR(got.nu0, t.nu0, s.tolerance_nu0);
  EXPECT_NEAR(got.E0 / t.E0, 1.0, s.tolerance_E0);
  EXPECT_NEAR(got.phi_peak_deg, t.phi_peak_deg, s.tolerance_phi_peak_deg);
  EXPECT_NEAR(got.phi_c_deg, t.phi_c_deg, s.tolerance_phi_c_deg + 0.02 * 10);  // phi_mu moved phi_c
  // The parameters, within what the tolerances allow: dphi_c/dang = 7 -> 0.5/7 = 0.07, and so on.
  EXPECT_EQ(p.best.spheres_per_element, 2);
  EXPECT_NEAR(p.best.angularity, truth.angularity, 0.1);
  EXPECT_NEAR(p.best.stiffness_ratio, truth.stiffness_ratio, 0.02 / 0.25 + 0.01);
  EXPECT_NEAR(p.best.contact_modulus / truth.contact_modulus, 1.0, 0.08);
  EXPECT_NEAR(p.best.friction_deg, truth.friction_deg, 0.5 / 0.35 + 0.5);
  EXPECT_LE(p.evaluated, s.budget);
  std::printf("analytic campaign: %d jobs in %d rounds; ang %.3f alpha %.3f E_c %.4g phi_mu %.2f\n", p.evaluated,
              rounds, p.best.angularity, p.best.stiffness_ratio, p.best.contact_modulus, p.best.friction_deg);
}

TEST(CalibrationPlanner, ContactModulusStepUsesTheLinearTrendAndReusesBounds) {
  const Parameters truth = params(2, 0.5, 0.1, 3e9, 25.0);
  const Targets t = targets_of(analytic(truth));
  Settings s;
  s.candidates_per_round = 1;
  s.budget = 100;
  std::vector<Evaluation> h;
  const Plan p = drive(s, t, params(2, 0.5, 0.1, 50e6, 25.0), analytic, &h);
  ASSERT_TRUE(p.done);
  int ec_jobs = 0;
  for (const auto& e : h) ec_jobs += e.step == Step::ContactModulus;
  // E0 is proportional to E_c here: the prior slope d lnE0 / d lnE_c = 1 lands in one job.
  EXPECT_EQ(ec_jobs, 1);
  EXPECT_NEAR(p.best.contact_modulus / truth.contact_modulus, 1.0, 1e-9);
  // While step (c) runs, its candidates must take the porosity bounds of step (b)'s best job.
  std::vector<Evaluation> prefix;
  for (const auto& e : h) {
    if (e.step == Step::ContactModulus) break;
    prefix.push_back(e);
  }
  const Plan mid = dem::calibration::plan(s, t, params(2, 0.5, 0.1, 50e6, 25.0), prefix);
  ASSERT_FALSE(mid.done);
  EXPECT_EQ(mid.step, Step::ContactModulus);
  ASSERT_GE(mid.bounds_from, 0);
  EXPECT_EQ(h[mid.bounds_from].params.stiffness_ratio, mid.candidates.at(0).stiffness_ratio);
  EXPECT_EQ(h[mid.bounds_from].params.angularity, mid.candidates.at(0).angularity);
  EXPECT_EQ(h[mid.bounds_from].params.friction_deg, mid.candidates.at(0).friction_deg);
  const Plan first = dem::calibration::plan(s, t, params(2, 0.5, 0.1, 50e6, 25.0), {});
  EXPECT_EQ(first.bounds_from, -1);
}

TEST(CalibrationPlanner, SwitchesFrom2RTo3RWhenPhiCIsOutOfReach) {
  // 2R reaches at most 22 + 7 * 1.4 = 31.8 deg; the target needs 3R.
  const Parameters truth = params(3, 1.2, 0.2, 500e6, 25.0);
  const Targets t = targets_of(analytic(truth));
  ASSERT_GT(t.phi_c_deg, 31.8 + 1.0);
  Settings s;
  s.budget = 80;
  const Plan p = drive(s, t, params(2, 0.6, 0.2, 500e6, 25.0), analytic);
  ASSERT_TRUE(p.done);
  EXPECT_EQ(p.best.spheres_per_element, 3);
  EXPECT_NE(p.steps.at(0).note.find("switched to 3R"), std::string::npos) << p.steps.at(0).note;
  EXPECT_EQ(p.steps.at(0).status, StepStatus::Converged);
  EXPECT_NEAR(p.best.angularity, truth.angularity, 0.1);

  // Without the switch, step (a) ends out of range at the top of the range and the campaign goes on.
  s.switch_to_3r = false;
  const Plan q = drive(s, t, params(2, 0.6, 0.2, 500e6, 25.0), analytic);
  ASSERT_TRUE(q.done);
  EXPECT_EQ(q.best.spheres_per_element, 2);
  EXPECT_EQ(q.steps.at(0).status, StepStatus::OutOfRange);
  EXPECT_DOUBLE_EQ(q.best.angularity, s.angularity.max);
  EXPECT_EQ(q.steps.size(), 4u);
}

TEST(CalibrationPlanner, BudgetEndsTheCampaignWithTheBestSoFar) {
  const Targets t = targets_of(analytic(params(2, 0.9, 0.3, 400e6, 28.0)));
  Settings s;
  s.budget = 5;
  s.candidates_per_round = 2;
  std::vector<Evaluation> h;
  const Plan p = drive(s, t, params(2, 0.2, 0.1, 800e6, 20.0), analytic, &h);
  ASSERT_TRUE(p.done);
  EXPECT_EQ(static_cast<int>(h.size()), 5);
  EXPECT_EQ(p.steps.back().status, StepStatus::Budget);
  EXPECT_NE(p.message.find("budget of 5 jobs"), std::string::npos) << p.message;
  // The best so far is the evaluated candidate nearest the running step's target.
  ASSERT_GE(p.best_index, 0);
  EXPECT_EQ(p.best, h[p.best_index].params);
}

TEST(CalibrationPlanner, FailedCandidatesAreNotProposedAgain) {
  const Parameters truth = params(2, 0.9, 0.3, 400e6, 28.0);
  const Targets t = targets_of(analytic(truth));
  Settings s;
  s.budget = 80;
  s.candidates_per_round = 2;
  // Every candidate with alpha above 0.5 "fails" (its job fails).
  const Model flaky = [](const Parameters& p) -> std::optional<MacroParameters> {
    if (p.stiffness_ratio > 0.5) return std::nullopt;
    return analytic(p);
  };
  std::vector<Evaluation> h;
  const Plan p = drive(s, t, params(2, 0.4, 0.1, 800e6, 20.0), flaky, &h);
  ASSERT_TRUE(p.done);
  EXPECT_FALSE(p.failed);
  for (std::size_t i = 0; i < h.size(); ++i)
    for (std::size_t j = 0; j < i; ++j) EXPECT_FALSE(h[i].params == h[j].params) << i << " repeats " << j;
  EXPECT_NEAR(analytic(p.best).nu0, t.nu0, s.tolerance_nu0);

  // A step whose every candidate fails ends the campaign as failed, saying which step.
  const Model broken = [](const Parameters&) -> std::optional<MacroParameters> { return std::nullopt; };
  const Plan f = drive(s, t, params(2, 0.4, 0.1, 800e6, 20.0), broken);
  EXPECT_TRUE(f.done);
  EXPECT_TRUE(f.failed);
  EXPECT_NE(f.message.find("ang -> phi_c"), std::string::npos) << f.message;
}

// Issue 21, robust rounds: a failed candidate is replaced by the next point of the search. A first
// round that fails whole (every ang below 0.65 fails here; the start is 0.4, 2 per round) goes on
// with the first round's sequence (0.2, 0.8, ...) instead of ending the campaign, which the planner
// did before; a hole around the answer (ang 0.86-0.94 fails) is stepped around by halving back
// toward the evaluated points. Failures count against the budget; nothing is proposed twice.
TEST(CalibrationPlanner, AFailedCandidateIsReplacedByTheNextPointOfTheSearch) {
  const Parameters truth = params(2, 0.9, 0.3, 400e6, 28.0);
  const Targets t = targets_of(analytic(truth));
  Settings s;
  s.budget = 80;
  s.candidates_per_round = 2;
  s.switch_to_3r = false;
  const auto failing_where = [](double lo, double hi) -> Model {
    return [lo, hi](const Parameters& p) -> std::optional<MacroParameters> {
      if (p.angularity > lo && p.angularity < hi) return std::nullopt;
      return analytic(p);
    };
  };
  for (const auto& [lo, hi] : {std::pair{-1.0, 0.65}, std::pair{0.86, 0.94}}) {
    SCOPED_TRACE("ang in (" + std::to_string(lo) + ", " + std::to_string(hi) + ") fails");
    std::vector<Evaluation> h;
    const Plan p = drive(s, t, params(2, 0.4, 0.1, 800e6, 20.0), failing_where(lo, hi), &h);
    ASSERT_TRUE(p.done);
    EXPECT_FALSE(p.failed) << p.message;
    int failures = 0;
    for (std::size_t i = 0; i < h.size(); ++i) {
      failures += !h[i].ok;
      for (std::size_t j = 0; j < i; ++j) EXPECT_FALSE(h[i].params == h[j].params) << i << " repeats " << j;
    }
    EXPECT_GE(failures, lo < 0.0 ? 2 : 1);  // the whole first round; the point on the hole
    std::printf("%zu candidates, %d failed, step (a) %s at ang %.3f\n", h.size(), failures,
                dem::calibration::step_status_name(p.steps[0].status), p.steps[0].best.angularity);
    ASSERT_FALSE(p.steps.empty());
    EXPECT_NE(p.steps[0].status, StepStatus::Running);
    // The step lands within 1 deg of phi_c (its tolerance is 0.5: the hole may keep the answer out).
    EXPECT_NEAR(analytic(p.best).phi_c_deg, t.phi_c_deg, 1.0);
    EXPECT_TRUE(p.best.angularity <= lo || p.best.angularity >= hi);
  }
}

TEST(CalibrationPlanner, NoisyModelStillLandsWithinToleranceOfTheTargets) {
  // Deterministic pseudo-noise of DEM size (+-0.3 deg on angles, +-0.01 on nu0, 3% on E0).
  const auto noisy = [](const Parameters& p) -> std::optional<MacroParameters> {
    MacroParameters m = analytic(p);
    const double r = std::sin(1e3 * p.angularity + 37 * p.stiffness_ratio + 1e-7 * p.contact_modulus + p.friction_deg);
    m.phi_c_deg += 0.3 * r;
    m.nu0 += 0.01 * r;
    m.E0 *= 1.0 + 0.03 * r;
    m.phi_peak_deg += 0.3 * r;
    return m;
  };
  const Targets t = targets_of(analytic(params(2, 0.7, 0.25, 600e6, 30.0)));
  Settings s;
  s.budget = 60;
  const Plan p = drive(s, t, params(2, 0.3, 0.1, 800e6, 20.0), noisy);
  ASSERT_TRUE(p.done);
  for (const auto& o : p.steps) EXPECT_EQ(o.status, StepStatus::Converged) << step_label(o.step) << ": " << o.note;
  const MacroParameters got = *noisy(p.best);
  // phi_peak is the last step's own evaluation: within its tolerance. E0 converged in step (c), then
  // step (d) moved phi_mu, which redraws E0's noise: within the tolerance plus twice the noise (3%).
  EXPECT_NEAR(got.phi_peak_deg, t.phi_peak_deg, s.tolerance_phi_peak_deg);
  EXPECT_NEAR(got.E0 / t.E0, 1.0, s.tolerance_E0 + 2 * 0.03);
}

TEST(CalibrationPlanner, ReplayIsDeterministicAndRefusesAForeignHistory) {
  const Targets t = targets_of(analytic(params(2, 0.9, 0.3, 400e6, 28.0)));
  Settings s;
  s.candidates_per_round = 3;
  const Parameters start = params(2, 0.4, 0.1, 800e6, 20.0);
  std::vector<Evaluation> h;
  const Plan full = drive(s, t, start, analytic, &h);
  // Any prefix of whole rounds replays to the same next round as the first time.
  for (std::size_t n = 0; n <= h.size(); ++n) {
    const std::vector<Evaluation> prefix(h.begin(), h.begin() + static_cast<long>(n));
    const Plan p = dem::calibration::plan(s, t, start, prefix);
    if (n == h.size()) {
      EXPECT_TRUE(p.done);
      EXPECT_EQ(p.best, full.best);
    } else {
      ASSERT_FALSE(p.done) << n;
      EXPECT_EQ(p.candidates.front(), h[n].params) << n;
    }
  }
  // A history the planner did not propose is refused (e.g. the wrong start or an edited entry).
  std::vector<Evaluation> edited = h;
  edited.at(1).params.angularity += 0.05;
  EXPECT_THROW(dem::calibration::plan(s, t, start, edited), std::invalid_argument);
  std::vector<Evaluation> longer = h;
  longer.push_back(h.back());
  EXPECT_THROW(dem::calibration::plan(s, t, start, longer), std::invalid_argument);
}

TEST(CalibrationPlanner, ARangeOfOneValueFixesItsParameterAndSkipsTheStep) {
  const Parameters truth = params(2, 0.9, 0.3, 400e6, 28.0);
  const Targets t = targets_of(analytic(truth));
  Settings s;
  s.angularity = {0.9, 0.9};
  s.stiffness_ratio = {0.3, 0.3};
  std::vector<Evaluation> h;
  const Plan p = drive(s, t, params(2, 0.4, 0.1, 800e6, 20.0), analytic, &h);
  ASSERT_TRUE(p.done);
  EXPECT_EQ(p.steps.at(0).status, StepStatus::Fixed);
  EXPECT_EQ(p.steps.at(1).status, StepStatus::Fixed);
  for (const auto& e : h) EXPECT_TRUE(e.step == Step::ContactModulus || e.step == Step::Friction);
  EXPECT_EQ(p.best.angularity, 0.9);
  EXPECT_EQ(p.best.stiffness_ratio, 0.3);
  EXPECT_NEAR(p.best.contact_modulus / truth.contact_modulus, 1.0, 0.06);
  EXPECT_NEAR(p.best.friction_deg, truth.friction_deg, 0.5 / 0.35 + 0.1);
  // Step (c) has no evaluated candidate of these parameters yet: it finds its own bounds.
  const Plan first = dem::calibration::plan(s, t, params(2, 0.4, 0.1, 800e6, 20.0), {});
  EXPECT_EQ(first.step, Step::ContactModulus);
  EXPECT_EQ(first.bounds_from, -1);
  EXPECT_EQ(first.candidates.at(0).angularity, 0.9);
}

TEST(CalibrationPlanner, BadSettingsNameTheField) {
  const Targets t = targets_of(analytic(params(2, 0.9, 0.3, 400e6, 28.0)));
  const auto message = [&](const std::function<void(Settings&)>& change) {
    Settings s;
    change(s);
    try {
      dem::calibration::plan(s, t, params(2, 0.4, 0.1, 800e6, 20.0), {});
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message([](Settings& s) { s.budget = 0; }).find("budget = 0"), std::string::npos);
  EXPECT_NE(message([](Settings& s) { s.candidates_per_round = 40; }).find("candidates_per_round = 40"),
            std::string::npos);
  EXPECT_NE(message([](Settings& s) { s.angularity = {1.0, 0.5}; }).find("angularity.max = 0.5"), std::string::npos);
  EXPECT_EQ(message([](Settings& s) { s.angularity = {1.0, 1.0}; }), "no error");
  EXPECT_NE(message([](Settings& s) { s.tolerance_E0 = -1; }).find("settings.tolerance_e0 = -1"), std::string::npos);
  Targets bad = t;
  bad.E0 = 0;
  EXPECT_THROW(dem::calibration::plan(Settings{}, bad, params(2, 0.4, 0.1, 800e6, 20.0), {}), std::invalid_argument);
  EXPECT_THROW(dem::calibration::plan(Settings{}, t, params(4, 0.4, 0.1, 800e6, 20.0), {}), std::invalid_argument);
}

// --- Replicates and intervals (issue 21, part 1) ------------------------------------------------------

/// One replicate's macro parameters (nullopt: that replicate's job failed).
using ReplicateModel = std::function<std::optional<MacroParameters>(const Parameters&, int replicate)>;

/// drive() with s.replicates replicates per candidate, as the server records them: each candidate's
/// succeeded replicates in replicate order, ok when one did.
Plan drive_replicated(const Settings& s, const Targets& t, const Parameters& start, const ReplicateModel& model,
                      std::vector<Evaluation>* history_out = nullptr) {
  std::vector<Evaluation> history;
  for (int round = 0; round < 400; ++round) {
    const Plan p = dem::calibration::plan(s, t, start, history);
    if (p.done) {
      if (history_out) *history_out = history;
      return p;
    }
    for (const Parameters& c : p.candidates) {
      Evaluation e;
      e.step = p.step;
      e.params = c;
      for (int r = 0; r < s.replicates; ++r)
        if (const auto m = model(c, r)) e.replicates.push_back(*m);
      e.ok = !e.replicates.empty();
      history.push_back(e);
    }
  }
  ADD_FAILURE() << "no end after 400 rounds";
  return {};
}

/// Standard normal deviates from PortableRng (Box-Muller): the same on every platform.
double normal(dem::PortableRng& rng) {
  const double u1 = 1.0 - rng.uniform(), u2 = rng.uniform();
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
}

TEST(CalibrationReplicates, SummaryIsTheMeanAndTheSampleStandardDeviation) {
  std::vector<MacroParameters> m(4);
  const double phi[] = {30.0, 31.0, 32.0, 35.0};
  for (int i = 0; i < 4; ++i) {
    m[i].phi_c_deg = phi[i];
    m[i].E0 = 1e6 * (i + 1);
  }
  const auto r = dem::calibration::summarize(m);
  EXPECT_EQ(r.n, 4);
  EXPECT_DOUBLE_EQ(r.mean.phi_c_deg, 32.0);
  EXPECT_NEAR(r.sd.phi_c_deg, std::sqrt((4.0 + 1.0 + 0.0 + 9.0) / 3.0), 1e-12);
  EXPECT_DOUBLE_EQ(r.mean.E0, 2.5e6);
  const auto one = dem::calibration::summarize({m[0]});
  EXPECT_EQ(one.n, 1);
  EXPECT_EQ(one.sd.phi_c_deg, 0.0);
  Evaluation failed;
  EXPECT_EQ(dem::calibration::summary_of(failed).n, 0);
  Evaluation single;
  single.ok = true;
  single.macro = m[3];
  EXPECT_EQ(dem::calibration::summary_of(single).n, 1);
  EXPECT_EQ(dem::calibration::summary_of(single).mean.phi_c_deg, 35.0);
}

// The planner given R replicates per candidate searches on their mean: replicates spread
// symmetrically around the analytic model (offsets -d, 0, +d) make exactly the decisions of one
// noiseless replicate, the reached values are the means with the offsets' spread, every candidate
// costs R jobs of the budget, and a failed replicate leaves the mean of the others.
TEST(CalibrationReplicates, ReplicatesAreAveragedAndTheirSpreadReported) {
  const Parameters truth = params(2, 0.9, 0.3, 400e6, 28.0);
  const Targets t = targets_of(analytic(truth));
  const Parameters start = params(2, 0.4, 0.1, 800e6, 20.0);
  Settings one;
  one.budget = 60;
  one.candidates_per_round = 3;
  std::vector<Evaluation> h1;
  const Plan p1 = drive(one, t, start, analytic, &h1);

  Settings s = one;
  s.replicates = 3;
  s.budget = 3 * one.budget;
  const double offset[] = {-1.0, 0.0, 1.0};
  const ReplicateModel spread = [&](const Parameters& p, int r) -> std::optional<MacroParameters> {
    MacroParameters m = analytic(p);
    m.phi_c_deg += 0.3 * offset[r];
    m.nu0 += 0.01 * offset[r];
    m.E0 += 0.02 * m.E0 * offset[r];
    m.phi_peak_deg += 0.4 * offset[r];
    return m;
  };
  std::vector<Evaluation> h3;
  const Plan p3 = drive_replicated(s, t, start, spread, &h3);
  ASSERT_TRUE(p3.done);
  ASSERT_EQ(h3.size(), h1.size());
  // The same candidates (to rounding: the mean of x - d, x, x + d is x to the last bits or so).
  const auto same = [](const Parameters& x, const Parameters& y) {
    const auto close = [](double u, double v) { return std::abs(u - v) <= 1e-9 * std::max(1.0, std::abs(v)); };
    return x.spheres_per_element == y.spheres_per_element && close(x.angularity, y.angularity) &&
           close(x.stiffness_ratio, y.stiffness_ratio) && close(x.contact_modulus, y.contact_modulus) &&
           close(x.friction_deg, y.friction_deg);
  };
  for (std::size_t i = 0; i < h1.size(); ++i) {
    EXPECT_TRUE(same(h3[i].params, h1[i].params)) << i;
    EXPECT_EQ(h3[i].replicates.size(), 3u);
  }
  EXPECT_TRUE(same(p3.best, p1.best));
  EXPECT_EQ(p3.runs, 3 * p3.evaluated);
  EXPECT_NE(p3.message.find("calibrated in " + std::to_string(p3.runs) + " jobs"), std::string::npos) << p3.message;
  ASSERT_EQ(p3.steps.size(), 4u);
  const double sd[] = {0.3, 0.01, 0.02, 0.4};  // the offsets' sample sd is 1 (x the scale)
  for (int i = 0; i < 4; ++i) {
    const auto& o = p3.steps[i];
    EXPECT_NEAR(o.reached, p1.steps[i].reached, 1e-9 * std::abs(o.reached)) << step_label(o.step);
    EXPECT_EQ(o.reached_replicates, 3);
    const double want = i == 2 ? sd[i] * o.reached : sd[i];  // E0: 2 % of E0, in Pa
    EXPECT_NEAR(o.reached_sd, want, 1e-6 * want) << step_label(o.step);
    EXPECT_TRUE(o.interval.available) << step_label(o.step) << ": " << o.interval.method;
    EXPECT_EQ(o.interval.replicates, 3);
    EXPECT_LE(o.interval.low, o.interval.estimate);
    EXPECT_GE(o.interval.high, o.interval.estimate);
  }

  // The budget counts jobs: 20 jobs at 3 replicates are 6 candidates.
  Settings tight = s;
  tight.budget = 20;
  const Plan pb = drive_replicated(tight, t, start, spread);
  EXPECT_EQ(pb.evaluated, 6);
  EXPECT_EQ(pb.runs, 18);
  EXPECT_NE(pb.message.find("budget of 20 jobs spent"), std::string::npos) << pb.message;

  // A failed replicate: the candidate's mean is that of the others (here, replicate 0 of every
  // candidate fails: the mean of offsets 0 and +1 is +0.5).
  const ReplicateModel first_fails = [&](const Parameters& p, int r) -> std::optional<MacroParameters> {
    if (r == 0) return std::nullopt;
    return spread(p, r);
  };
  std::vector<Evaluation> hf;
  const Plan pf = drive_replicated(s, t, start, first_fails, &hf);
  ASSERT_TRUE(pf.done);
  ASSERT_FALSE(hf.empty());
  EXPECT_EQ(hf[0].replicates.size(), 2u);
  const auto r0 = dem::calibration::summary_of(hf[0]);
  EXPECT_NEAR(r0.mean.phi_c_deg, analytic(hf[0].params).phi_c_deg + 0.15, 1e-9);

  // With one replicate there is no spread: no interval, said so.
  for (const auto& o : p1.steps) {
    EXPECT_FALSE(o.interval.available);
    EXPECT_EQ(o.interval.method, "no interval (1 replicate)");
    EXPECT_EQ(o.reached_sd, 0.0);
  }
}

// The analytic noisy model of the two interval tests below: phi_c = a + b ang + N(0, sigma) per
// replicate, the other macro parameters constant; only step (a) searches (the others' ranges are
// single points), with R replicates, 2 candidates a round, from ang 0.6.
struct NoisyPhiC {
  static constexpr double a = 22.0, b = 7.0, sigma = 0.4, ang_true = 0.9;
  static constexpr int R = 4, trials = 400;
  static Settings settings(double tolerance, int revision) {
    Settings s;
    s.revision = revision;
    s.replicates = R;
    s.budget = 400;
    s.candidates_per_round = 2;
    s.tolerance_phi_c_deg = tolerance;
    s.stiffness_ratio = {0.3, 0.3};
    s.contact_modulus = {400e6, 400e6};
    s.friction_deg = {28.0, 28.0};
    return s;
  }
  static Targets targets(double phi_c_deg) {
    Targets t;
    t.phi_c_deg = phi_c_deg;
    t.nu0 = 0.2;
    t.E0 = 10e6;
    t.phi_peak_deg = 35.0;
    return t;
  }
  static ReplicateModel model(dem::PortableRng& rng) {
    return [&rng](const Parameters& p, int) -> std::optional<MacroParameters> {
      MacroParameters m;
      m.phi_c_deg = a + b * p.angularity + sigma * normal(rng);
      m.nu0 = 0.2;
      m.E0 = 10e6;
      m.phi_peak_deg = 35.0;
      return m;
    };
  }
  static Plan run(const Settings& s, const Targets& t, dem::PortableRng& rng) {
    return drive_replicated(s, t, params(2, 0.6, 0.3, 400e6, 28.0), model(rng));
  }
};

// The interval against an analytic model with known noise: phi_c = 22 + b ang + N(0, sigma) per
// replicate (sigma = 0.4 deg, b = 7; the other steps fixed by their ranges), true ang 0.9, started
// 33 % away at 0.6, R = 4, 400 seeded trials per case. The half-width divided by t must be, on
// average, sigma / sqrt(R_eff) / |b| within 10 % (R_eff: the replicates the fitted line is worth at
// the estimate, 1 / (1/N + (u^ - ubar)^2 / Sxx); the pooled spread estimates sigma). Coverage of the true ang:
//  - tolerance 0.1 deg (below the noise of a mean, 0.2 deg: the step ends on its bracket, as a
//    search whose tolerance is not met by luck): 95 % +- 3.5 points (three binomial sd, 1.1
//    points, plus the delta method's approximations);
//  - the default 0.5 deg: the step stops at the first candidate whose mean lands within the
//    tolerance, which selects candidates whose noise helped, so the interval covers less often
//    than it says: measured 90.7 %, required >= 87 % (README, "Replicates and intervals").
// With the target itself a noisy sample (revision 3: the experiment is one sample of the material):
// the same model, and each trial's target phi_c drawn as one more replicate at the true ang, a + b
// ang_true + N(0, sigma). The interval counts that noise (its 1/m term, m = 1), so it must cover at
// its stated rate again, with the same width check (R_eff then includes the experiment's 1/m); with
// revision 2 (the target taken as exact) the same trials cover far less often.
TEST(CalibrationReplicates, IntervalCoversTheTrueParameterWhenTheExperimentIsANoisySample) {
  using M = NoisyPhiC;
  const double b = M::b, sigma = M::sigma, ang_true = M::ang_true;
  const int trials = M::trials;
  for (const double tol : {0.1, 0.5}) {
    for (const int revision : {3, 2}) {
      const Settings s = M::settings(tol, revision);
      int covered = 0, with_interval = 0;
      double width_ratio = 0.0;
      for (int trial = 0; trial < trials; ++trial) {
        dem::PortableRng rng(5000 + trial);
        const Targets t = M::targets(M::a + b * ang_true + sigma * normal(rng));
        const Plan p = M::run(s, t, rng);
        ASSERT_TRUE(p.done);
        const auto& iv = p.steps.at(0).interval;
        if (!iv.available) continue;
        ++with_interval;
        if (iv.low <= ang_true && ang_true <= iv.high) ++covered;
        width_ratio +=
            iv.half_width / dem::calibration::student_t_975(iv.dof) / (sigma / std::sqrt(iv.effective_replicates) / b);
      }
      ASSERT_GE(with_interval, trials * 95 / 100) << tol;
      const double coverage = static_cast<double>(covered) / with_interval;
      width_ratio /= with_interval;
      std::printf("noisy experiment, tol %.1f deg, revision %d: %d with an interval, coverage %.3f, mean "
                  "(half-width / t) / (sigma / sqrt(R_eff) / b) %.3f\n",
                  tol, revision, with_interval, coverage, width_ratio);
      if (revision == 3) {
        EXPECT_NEAR(coverage, 0.95, 0.035) << tol;
        EXPECT_NEAR(width_ratio, 1.0, 0.10) << tol;
      } else {
        EXPECT_LT(coverage, 0.85) << tol << ": an exact-target interval should miss a noisy experiment";
      }
    }
  }
}

TEST(CalibrationReplicates, IntervalCoversTheTrueParameterOfANoisyModelAtItsStatedRate) {
  using M = NoisyPhiC;
  const double b = M::b, sigma = M::sigma, ang_true = M::ang_true;
  const int trials = M::trials;
  const Targets t = M::targets(M::a + b * ang_true);
  for (const double tol : {0.1, 0.5}) {
    const Settings s = M::settings(tol, 2);  // the target exact (a noise-free experiment): no 1/m term
    int covered = 0, with_interval = 0;
    double width_ratio = 0.0, runs = 0.0, reff = 0.0;
    for (int trial = 0; trial < trials; ++trial) {
      dem::PortableRng rng(1000 + trial);
      const Plan p = M::run(s, t, rng);
      ASSERT_TRUE(p.done);
      EXPECT_LE(p.runs, s.budget);
      runs += p.runs;
      const auto& iv = p.steps.at(0).interval;
      if (!iv.available) continue;
      ++with_interval;
      EXPECT_NEAR(iv.high - iv.estimate, iv.half_width, 1e-12);
      EXPECT_NEAR(iv.estimate - iv.low, iv.half_width, 1e-12);
      if (iv.low <= ang_true && ang_true <= iv.high) ++covered;
      width_ratio +=
          iv.half_width / dem::calibration::student_t_975(iv.dof) / (sigma / std::sqrt(iv.effective_replicates) / b);
      reff += iv.effective_replicates;
    }
    ASSERT_GE(with_interval, trials * 95 / 100) << tol;  // the slope is resolved in nearly every trial
    const double coverage = static_cast<double>(covered) / with_interval;
    width_ratio /= with_interval;
    std::printf("noisy model, tol %.1f deg: %d trials, %d with an interval, coverage %.3f (95 %% stated), mean "
                "(half-width / t) / (sigma / sqrt(R_eff) / b) %.3f, mean R_eff %.1f, %.1f jobs per campaign\n",
                tol, trials, with_interval, coverage, width_ratio, reff / with_interval, runs / trials);
    if (tol < 0.2) {
      EXPECT_NEAR(coverage, 0.95, 0.035);
    } else {
      EXPECT_GE(coverage, 0.87);
      EXPECT_LE(coverage, 0.985);
    }
    EXPECT_NEAR(width_ratio, 1.0, 0.10) << tol;
  }
}

TEST(CalibrationReplicates, ReplicatesOutOfRangeAreRefusedNamingTheField) {
  const Targets t = targets_of(analytic(params(2, 0.9, 0.3, 400e6, 28.0)));
  for (int r : {0, 11, 100}) {
    Settings s;
    s.replicates = r;
    const std::string e = plan_error(s, t);
    EXPECT_NE(e.find("settings.replicates = " + std::to_string(r) + ": allowed 1..10"), std::string::npos) << e;
  }
  Settings ok;
  ok.replicates = 10;
  ok.budget = 20;  // two candidates
  EXPECT_NO_THROW(dem::calibration::plan(ok, t, params(2, 0.4, 0.1, 800e6, 20.0), {}));
  // A budget smaller than one candidate's replicates: the campaign ends at once.
  ok.budget = 5;
  const Plan p = dem::calibration::plan(ok, t, params(2, 0.4, 0.1, 800e6, 20.0), {});
  EXPECT_TRUE(p.done);
  EXPECT_EQ(p.steps.at(0).status, StepStatus::Budget);
}

// --- The closing check and the crossing limit (issue 21, part 2) ---------------------------------------

/// analytic() with a dilatancy angle per model (psi_by_model[spheres - 2]) plus a weak trend in phi_mu.
Model with_psi(std::vector<double> psi_by_model) {
  return [psi_by_model](const Parameters& p) -> std::optional<MacroParameters> {
    MacroParameters m = analytic(p);
    m.psi_deg = psi_by_model.at(p.spheres_per_element - 2) + 0.05 * (p.friction_deg - 25.0);
    return m;
  };
}

/// The models in `h` in order, one per pass: 2R, 3R, ...; and each pass's steps never go back.
std::vector<int> passes_of(const std::vector<Evaluation>& h) {
  std::vector<int> models;
  int last_step = -1;
  for (const Evaluation& e : h) {
    if (models.empty() || e.params.spheres_per_element != models.back()) {
      models.push_back(e.params.spheres_per_element);
      last_step = -1;
    }
    EXPECT_GE(static_cast<int>(e.step), last_step);
    last_step = static_cast<int>(e.step);
  }
  return models;
}

TEST(CalibrationClosingCheck, PsiOutsideItsToleranceSwitchesTo3RAndCalibratesAllFourAgain) {
  // phi_c, nu0, E0, phi_peak are reachable with either model; psi is 6 deg with 2R, 11 with 3R.
  const Model model = with_psi({6.0, 11.0, 12.0});
  const Parameters truth = params(3, 0.6, 0.2, 500e6, 24.0);
  const Targets t = targets_of(*model(truth));
  ASSERT_TRUE(t.psi_deg.has_value());
  ASSERT_LT(t.phi_c_deg, 22.0 + 7.0 * 1.4);  // 2R reaches phi_c: only psi asks for 3R
  Settings s;
  s.budget = 120;
  std::vector<Evaluation> h;
  const Plan p = drive(s, t, params(2, 0.5, 0.1, 800e6, 20.0), model, &h);
  ASSERT_TRUE(p.done);
  EXPECT_FALSE(p.failed);
  ASSERT_EQ(p.steps.size(), 8u);  // a-d with 2R, a-d with 3R
  for (int i = 0; i < 8; ++i) {
    EXPECT_EQ(p.steps[i].step, static_cast<Step>(i % 4));
    EXPECT_EQ(p.steps[i].status, StepStatus::Converged) << i << " " << p.steps[i].note;
    EXPECT_EQ(p.steps[i].best.spheres_per_element, i < 4 ? 2 : 3);
  }
  EXPECT_EQ(passes_of(h), (std::vector<int>{2, 3}));
  EXPECT_NE(p.steps[3].note.find("outside the tolerance of 2 deg: switched to 3R, all four steps again"),
            std::string::npos)
      << p.steps[3].note;
  EXPECT_NE(p.steps[7].note.find("within the tolerance"), std::string::npos) << p.steps[7].note;
  EXPECT_EQ(p.best.spheres_per_element, 3);
  EXPECT_LE(std::abs(model(p.best)->psi_deg - *t.psi_deg), s.tolerance_psi_deg);
  EXPECT_NE(p.message.find("calibrated in " + std::to_string(h.size()) + " jobs; psi = "), std::string::npos)
      << p.message;
  // The 3R pass starts from the 2R calibration (its first candidate: 3R at the calibrated values).
  std::size_t first_3r = 0;
  while (h[first_3r].params.spheres_per_element == 2) ++first_3r;
  Parameters from = p.steps[3].best;
  from.spheres_per_element = 3;
  EXPECT_EQ(h[first_3r].params, from);
  // The replay is deterministic: any prefix gives the candidates that followed it.
  for (std::size_t n : {first_3r - 1, first_3r, first_3r + 3}) {
    const Plan mid = dem::calibration::plan(s, t, params(2, 0.5, 0.1, 800e6, 20.0), {h.begin(), h.begin() + n});
    ASSERT_FALSE(mid.done);
    EXPECT_EQ(mid.candidates.at(0), h[n].params) << n;
  }

  // Without model switches: the campaign ends after the 2R steps, the mismatch stated, not failed.
  s.switch_to_3r = false;
  std::vector<Evaluation> h2;
  const Plan q = drive(s, t, params(2, 0.5, 0.1, 800e6, 20.0), model, &h2);
  ASSERT_TRUE(q.done);
  EXPECT_FALSE(q.failed);
  ASSERT_EQ(q.steps.size(), 4u);
  EXPECT_EQ(q.best.spheres_per_element, 2);
  EXPECT_EQ(passes_of(h2), (std::vector<int>{2}));
  EXPECT_NE(q.steps[3].note.find("outside the tolerance of 2 deg; no model switch"), std::string::npos)
      << q.steps[3].note;
  EXPECT_NE(q.message.find("outside the tolerance"), std::string::npos) << q.message;

  // A wider tolerance: 2R is accepted and nothing switches.
  s.switch_to_3r = true;
  s.tolerance_psi_deg = 6.0;
  const Plan w = drive(s, t, params(2, 0.5, 0.1, 800e6, 20.0), model);
  EXPECT_EQ(w.steps.size(), 4u);
  EXPECT_EQ(w.best.spheres_per_element, 2);
}

TEST(CalibrationClosingCheck, TheLastModelWithoutAMatchEndsWithANoteNotAFailure) {
  // psi 5, 9, 7 deg with 2R, 3R, 4R against 20: no model matches; 3R comes nearest.
  const Model model = with_psi({5.0, 9.0, 7.0});
  Targets t = targets_of(*model(params(2, 0.9, 0.2, 500e6, 25.0)));
  t.psi_deg = 20.0;
  Settings s;
  s.budget = 200;
  std::vector<Evaluation> h;
  const Plan p = drive(s, t, params(2, 0.5, 0.1, 800e6, 20.0), model, &h);
  ASSERT_TRUE(p.done);
  EXPECT_FALSE(p.failed);
  ASSERT_EQ(p.steps.size(), 12u);
  EXPECT_EQ(passes_of(h), (std::vector<int>{2, 3, 4}));
  EXPECT_NE(p.steps[3].note.find("switched to 3R"), std::string::npos) << p.steps[3].note;
  EXPECT_NE(p.steps[7].note.find("switched to 4R"), std::string::npos) << p.steps[7].note;
  EXPECT_NE(p.steps[11].note.find("4R is the last model"), std::string::npos) << p.steps[11].note;
  EXPECT_EQ(p.best.spheres_per_element, 3);
  EXPECT_EQ(p.best, p.steps[7].best);
  EXPECT_NE(p.message.find("the result is the 3R calibration"), std::string::npos) << p.message;

  // The budget ends during 4R: the result is the best calibration before it, not the running step's.
  Settings b = s;
  std::size_t first_4r = 0;
  while (h[first_4r].params.spheres_per_element != 4) ++first_4r;
  b.budget = static_cast<int>(first_4r) + 1;
  const Plan q = drive(b, t, params(2, 0.5, 0.1, 800e6, 20.0), model);
  ASSERT_TRUE(q.done);
  EXPECT_FALSE(q.failed);
  EXPECT_EQ(q.best, p.steps[7].best);
  EXPECT_NE(q.message.find("budget of " + std::to_string(b.budget) + " jobs spent in step ang -> phi_c of 4R"),
            std::string::npos)
      << q.message;
  EXPECT_NE(q.message.find("the result is the 3R calibration"), std::string::npos) << q.message;
}

TEST(CalibrationClosingCheck, AngStaysBelowTheModelsCrossingLimitAfterEitherSwitch) {
  const double limit_3r = dem::max_uncrossable_angularity(3, 2.0);
  const auto check_candidates = [&](const std::vector<Evaluation>& h) {
    double top = 0.0;
    for (const Evaluation& e : h) {
      if (e.params.spheres_per_element < 3) continue;
      top = std::max(top, e.params.angularity);
      EXPECT_LT(e.params.angularity, limit_3r) << e.params.spheres_per_element << "R";
      EXPECT_NO_THROW(dem::check_not_crossable(
          dem::ElementTemplate::standard(e.params.spheres_per_element, e.params.angularity), 2.0));
    }
    return top;
  };
  Settings s;
  s.budget = 120;
  s.angularity = {0.0, 1.4};
  s.rmax_over_rmin = 2.0;
  // Step (a)'s switch: 3R at ang 1.4 gives 22 + 4 + 9.8 = 35.8 deg, above 3R's limit; the target
  // needs more than 3R can give below the limit, so the 3R search walks to its clamped top.
  Targets t = targets_of(analytic(params(3, 1.39, 0.2, 500e6, 25.0)));
  std::vector<Evaluation> h;
  const Plan p = drive(s, t, params(2, 0.8, 0.2, 500e6, 25.0), analytic, &h);
  ASSERT_TRUE(p.done);
  EXPECT_NE(p.steps[0].note.find("switched to 3R (ang within its crossing limit: [0, 1.301])"), std::string::npos)
      << p.steps[0].note;
  EXPECT_EQ(p.steps[0].status, StepStatus::OutOfRange);
  const double top = check_candidates(h);
  EXPECT_NEAR(top, limit_3r, 2e-4 * limit_3r);  // the clamped top was tried: "slightly below" the limit
  EXPECT_EQ(p.best.spheres_per_element, 3);

  // The closing check's switch: 2R calibrated at ang > 1.301 (phi_c needs ang ~1.35 with 2R), psi
  // asks for 3R: the 3R pass starts at the clamped top, and no candidate is above it.
  const Model model = with_psi({6.0, 11.0, 12.0});
  Targets t2 = targets_of(*model(params(2, 1.35, 0.2, 500e6, 25.0)));
  t2.psi_deg = 11.0;
  std::vector<Evaluation> h2;
  const Plan q = drive(s, t2, params(2, 1.2, 0.2, 500e6, 25.0), model, &h2);
  ASSERT_TRUE(q.done);
  ASSERT_GE(q.steps.size(), 5u);
  EXPECT_GT(q.steps[3].best.angularity, limit_3r);
  EXPECT_NE(q.steps[3].note.find("switched to 3R"), std::string::npos) << q.steps[3].note;
  check_candidates(h2);
  std::size_t first_3r = 0;
  while (h2[first_3r].params.spheres_per_element == 2) ++first_3r;
  EXPECT_NEAR(h2[first_3r].params.angularity, limit_3r, 2e-4 * limit_3r);

  // Without R_max/R_min (or at revision 0) the range is the settings' (as before the limit).
  EXPECT_EQ(dem::calibration::angularity_range(Settings{}, 3)->max, 1.4);
  Settings r0 = s;
  r0.revision = 0;
  EXPECT_EQ(dem::calibration::angularity_range(r0, 3)->max, 1.4);
  EXPECT_NEAR(dem::calibration::angularity_range(s, 2)->max, 1.4, 0.0);  // 2R's limit 1.5025 is above
  // A range wholly above a model's limit: that model cannot be used, and a start in it is refused.
  Settings high = s;
  high.angularity = {1.35, 1.4};
  EXPECT_FALSE(dem::calibration::angularity_range(high, 3).has_value());
  try {
    dem::calibration::plan(high, t, params(3, 1.38, 0.2, 500e6, 25.0), {});
    ADD_FAILURE() << "a 3R start above its crossing limit accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("settings.angularity.min = 1.35"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("3R's crossing limit"), std::string::npos) << e.what();
  }
}

TEST(CalibrationClosingCheck, RevisionZeroReplaysAsThePlannerBeforeTheCheck) {
  // A campaign stored before the closing check (revision 0): psi is ignored and ang is not clamped,
  // so its history replays to the same decisions as a planner without a psi target.
  const Model model = with_psi({6.0, 11.0, 12.0});
  const Targets t = targets_of(*model(params(3, 1.2, 0.2, 500e6, 25.0)));
  Settings s;
  s.budget = 80;
  s.revision = 0;
  s.rmax_over_rmin = 2.0;
  std::vector<Evaluation> h;
  const Plan p = drive(s, t, params(2, 0.6, 0.2, 500e6, 25.0), model, &h);
  Targets no_psi = t;
  no_psi.psi_deg.reset();
  Settings current = s;
  current.revision = Settings::kRevision;
  current.rmax_over_rmin = 0.0;
  std::vector<Evaluation> h0;
  const Plan q = drive(current, no_psi, params(2, 0.6, 0.2, 500e6, 25.0), model, &h0);
  ASSERT_EQ(h.size(), h0.size());
  for (std::size_t i = 0; i < h.size(); ++i) EXPECT_EQ(h[i].params, h0[i].params) << i;
  EXPECT_EQ(p.steps.size(), 4u);
  EXPECT_EQ(p.message, q.message);
  EXPECT_EQ(p.message, "calibrated in " + std::to_string(h.size()) + " jobs");
  for (std::size_t i = 0; i < p.steps.size(); ++i) EXPECT_EQ(p.steps[i].note, q.steps[i].note) << i;
}

TEST(CalibrationClosingCheck, PsiToleranceAndRevisionOutOfRangeAreRefusedNamingTheField) {
  const Targets t = targets_of(analytic(params(2, 0.9, 0.3, 400e6, 28.0)));
  for (double tol : {0.0, -1.0, 10.5, std::nan("")}) {
    Settings s;
    s.tolerance_psi_deg = tol;
    try {
      dem::calibration::plan(s, t, params(2, 0.4, 0.1, 800e6, 20.0), {});
      ADD_FAILURE() << "tolerance " << tol << " accepted";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find("settings.tolerance_psi_deg = "), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("(0, 10]"), std::string::npos) << e.what();
    }
  }
  Settings edge;
  edge.tolerance_psi_deg = 10.0;
  EXPECT_NO_THROW(dem::calibration::plan(edge, t, params(2, 0.4, 0.1, 800e6, 20.0), {}));
  Settings rev;
  rev.revision = Settings::kRevision + 1;
  try {
    dem::calibration::plan(rev, t, params(2, 0.4, 0.1, 800e6, 20.0), {});
    ADD_FAILURE() << "revision " << rev.revision << " accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("settings.planner_revision = " + std::to_string(rev.revision)),
              std::string::npos)
        << e.what();
    EXPECT_NE(std::string(e.what()).find("0.." + std::to_string(Settings::kRevision)), std::string::npos) << e.what();
  }
}

// --- The second pass (issue 21, part 3) ------------------------------------------------------------------

/// analytic() with phi_c coupled to phi_mu (d phi_c / d phi_mu = 0.15 deg/deg instead of 0.02, phi_peak
/// following phi_c), and psi per model as with_psi({6, 11, 12}). The loop gain of a pass (dem/calibration.hpp)
/// is 0.15 * 7.5 / (7 * 0.5) = 0.32: pass 1 from phi_mu 20 leaves phi_c 0.8 deg off (step (d) moves phi_mu
/// by ~5 deg), pass 2 within 0.5 deg.
MacroParameters coupled(const Parameters& p) {
  MacroParameters m = analytic(p);
  const double extra = 0.13 * (p.friction_deg - 25.0);
  m.phi_c_deg += extra;
  m.phi_peak_deg += extra;
  const double psi[] = {6.0, 11.0, 12.0};
  m.psi_deg = psi[p.spheres_per_element - 2] + 0.05 * (p.friction_deg - 25.0);
  return m;
}

const Model kCoupled = [](const Parameters& p) -> std::optional<MacroParameters> { return coupled(p); };

/// The coupled campaign's targets (truth 2R, ang 0.9, alpha 0.3, E_c 400 MPa, phi_mu 28), without psi.
Targets coupled_targets() {
  Targets t = targets_of(coupled(params(2, 0.9, 0.3, 400e6, 28.0)));
  t.psi_deg.reset();
  return t;
}

const Parameters kCoupledStart = params(2, 0.4, 0.1, 800e6, 20.0);

/// No two candidates of `h` have the same parameters (a later pass reuses, never reruns).
void expect_no_repeats(const std::vector<Evaluation>& h) {
  for (std::size_t i = 0; i < h.size(); ++i)
    for (std::size_t j = 0; j < i; ++j) EXPECT_FALSE(h[i].params == h[j].params) << i << " repeats " << j;
}

TEST(CalibrationSecondPass, PhiCMovedByPhiMuIsBroughtBackByASecondPass) {
  const Targets t = coupled_targets();
  Settings s;
  s.budget = 60;
  // Revision 1: one pass, phi_c left off by step (d)'s phi_mu.
  Settings one = s;
  one.revision = 1;
  const Plan p1 = drive(one, t, kCoupledStart, kCoupled);
  ASSERT_TRUE(p1.done);
  ASSERT_EQ(p1.steps.size(), 4u);
  EXPECT_GT(std::abs(coupled(p1.best).phi_c_deg - t.phi_c_deg), s.tolerance_phi_c_deg);

  std::vector<Evaluation> h;
  const Plan p = drive(s, t, kCoupledStart, kCoupled, &h);
  ASSERT_TRUE(p.done);
  EXPECT_FALSE(p.failed) << p.message;
  ASSERT_EQ(p.steps.size(), 8u);
  for (int i = 0; i < 8; ++i) {
    EXPECT_EQ(p.steps[i].step, static_cast<Step>(i % 4)) << i;
    EXPECT_EQ(p.steps[i].pass, i < 4 ? 1 : 2) << i;
    EXPECT_EQ(p.steps[i].status, StepStatus::Converged) << i << " " << p.steps[i].note;
  }
  // Pass 1 is revision 1's, candidate for candidate; its step (d) says why a second pass started.
  for (int i = 0; i < 4; ++i) EXPECT_EQ(p.steps[i].best, p1.steps[i].best) << i;
  const std::string& why = p.steps[3].note;
  EXPECT_EQ(why,
            "phi_c = 29.56 deg after phi_mu -> phi_peak (step (a) reached 28.75; target 28.75 +- 0.5 deg): second "
            "pass of the four steps from these values");
  EXPECT_NE(p.steps[7].note.find("of pass 2 (target 28.75 +- 0.5 deg): within the tolerance"), std::string::npos)
      << p.steps[7].note;
  // The calibration meets every target, phi_c included.
  const MacroParameters got = coupled(p.best);
  EXPECT_LE(std::abs(got.phi_c_deg - t.phi_c_deg), s.tolerance_phi_c_deg);
  EXPECT_LE(std::abs(got.nu0 - t.nu0), s.tolerance_nu0);
  EXPECT_LE(std::abs(got.E0 / t.E0 - 1.0), s.tolerance_E0);
  EXPECT_LE(std::abs(got.phi_peak_deg - t.phi_peak_deg), s.tolerance_phi_peak_deg);
  EXPECT_EQ(p.best, p.steps[7].best);
  expect_no_repeats(h);
  // Pass 2 starts from pass 1's result (step (a)'s first point: no job) and its step (a) walks with
  // the slope pass 1 measured (7 deg per unit ang): one round of two candidates lands within the tolerance.
  int pass2_ang_jobs = 0;
  for (std::size_t i = p1.evaluated; i < h.size(); ++i) pass2_ang_jobs += h[i].step == Step::Angularity;
  EXPECT_EQ(pass2_ang_jobs, s.candidates_per_round);
  EXPECT_EQ(h[p1.evaluated].params.friction_deg, p1.best.friction_deg);
  std::printf("coupled model: pass 1 %d jobs, phi_c %.3f; two passes %zu jobs, phi_c %.3f (target %.3f)\n",
              p1.evaluated, coupled(p1.best).phi_c_deg, h.size(), got.phi_c_deg, t.phi_c_deg);

  // The replay is deterministic across the passes: any prefix gives the candidates that followed it.
  for (std::size_t n = 0; n < h.size(); ++n) {
    const Plan mid = dem::calibration::plan(s, t, kCoupledStart, {h.begin(), h.begin() + static_cast<long>(n)});
    ASSERT_FALSE(mid.done) << n;
    EXPECT_EQ(mid.candidates.at(0), h[n].params) << n;
  }

  // max_passes 1: one pass, as revision 1, and the note says phi_c was left off and why.
  Settings off = s;
  off.max_passes = 1;
  const Plan q = drive(off, t, kCoupledStart, kCoupled);
  ASSERT_EQ(q.steps.size(), 4u);
  EXPECT_EQ(q.best, p1.best);
  EXPECT_NE(q.steps[3].note.find(": no second pass, at most 1 pass per model"), std::string::npos) << q.steps[3].note;
}

TEST(CalibrationSecondPass, PassesEndWhenTheParametersStopMovingOrAtTheCap) {
  // phi_c jumps by 3 deg at ang = 1 (a model with a gap around the target): no ang meets it, step
  // (a) ends on a bracket narrower than its resolution, 1 deg or more off. Pass 2 searches again from
  // pass 1's result and ends within that bracket: ang moves by less than its resolution, and so do
  // the others: the parameters stopped moving, no third pass.
  const Model gap = [](const Parameters& q) -> std::optional<MacroParameters> {
    MacroParameters m = coupled(q);
    const double jump = q.angularity > 1.0 ? 3.0 : 0.0;
    m.phi_c_deg += jump;
    m.phi_peak_deg += jump;
    return m;
  };
  Targets t = coupled_targets();
  Settings s;
  s.budget = 80;
  s.switch_to_3r = false;
  t.phi_c_deg = gap(params(2, 1.0, 0.3, 400e6, 22.5))->phi_c_deg + 1.5;
  std::vector<Evaluation> h;
  const Plan p = drive(s, t, kCoupledStart, gap, &h);
  ASSERT_TRUE(p.done);
  EXPECT_FALSE(p.failed) << p.message;
  ASSERT_GE(p.steps.size(), 8u) << p.steps.back().note;
  EXPECT_EQ(p.steps[0].status, StepStatus::Resolution) << p.steps[0].note;
  EXPECT_NE(p.steps[3].note.find(": second pass of the four steps"), std::string::npos) << p.steps[3].note;
  EXPECT_NE(p.steps.back().note.find("the parameters stopped moving (pass " + std::to_string(p.steps.back().pass) +
                                     " changed each by less than its step's resolution)"),
            std::string::npos)
      << p.steps.back().note;
  const Parameters& before = p.steps[p.steps.size() - 5].best;  // the last pass's start
  EXPECT_LT(std::abs(p.best.angularity - before.angularity), 0.01);
  EXPECT_LT(std::abs(p.best.friction_deg - before.friction_deg), 0.1);
  expect_no_repeats(h);
  for (const auto& o : p.steps) std::printf("pass %d %-18s %-12s %s\n", o.pass, step_label(o.step), step_status_name(o.status), o.note.c_str());

  // phi_c beyond 2R's reach (no switch): step (a) ends out of range at the top of ang, and after
  // step (d) phi_c still lies beyond it: a second pass would end there at once, so none runs.
  Targets far = coupled_targets();
  far.phi_c_deg = 34.0;  // 2R gives at most 22 + 9.8 + 0.15 (phi_mu - 25)
  const Plan o = drive(s, far, kCoupledStart, kCoupled);
  ASSERT_EQ(o.steps.size(), 4u);
  EXPECT_EQ(o.steps[0].status, StepStatus::OutOfRange);
  EXPECT_NE(o.steps[3].note.find(": no second pass, phi_c still lies beyond the ang range"), std::string::npos)
      << o.steps[3].note;

  // The cap: a coupling strong enough (d phi_c / d phi_mu = 0.35, loop gain 0.54) that phi_c is still
  // off after pass 2 stops at max_passes = 2 with the note saying so; 4 passes bring it within.
  const Model strong = [](const Parameters& q) -> std::optional<MacroParameters> {
    MacroParameters m = coupled(q);
    m.phi_c_deg += 0.2 * (q.friction_deg - 25.0);
    m.phi_peak_deg += 0.2 * (q.friction_deg - 25.0);
    return m;
  };
  Targets ts = targets_of(*strong(params(2, 0.9, 0.3, 400e6, 28.0)));
  ts.psi_deg.reset();
  Settings two = s;
  two.budget = 200;
  two.max_passes = 2;
  const Plan c2 = drive(two, ts, kCoupledStart, strong);
  ASSERT_TRUE(c2.done);
  ASSERT_EQ(c2.steps.size(), 8u) << c2.steps.back().note;
  EXPECT_GT(std::abs(strong(c2.best)->phi_c_deg - ts.phi_c_deg), two.tolerance_phi_c_deg);
  EXPECT_NE(c2.steps[7].note.find(": no third pass, at most 2 passes per model"), std::string::npos)
      << c2.steps[7].note;
  Settings four = two;
  four.max_passes = 4;
  std::vector<Evaluation> h4;
  const Plan c4 = drive(four, ts, kCoupledStart, strong, &h4);
  ASSERT_TRUE(c4.done);
  EXPECT_GT(c4.steps.size(), 8u);
  EXPECT_LE(c4.steps.size(), 16u);
  EXPECT_LE(std::abs(strong(c4.best)->phi_c_deg - ts.phi_c_deg), four.tolerance_phi_c_deg) << c4.steps.back().note;
  EXPECT_EQ(c4.steps.back().pass, static_cast<int>(c4.steps.size() / 4));
  expect_no_repeats(h4);
  std::printf("strong coupling: %zu passes, %zu jobs\n", c4.steps.size() / 4, h4.size());

  // ang fixed by its range: nothing can bring phi_c back, no second pass.
  Settings fixed = s;
  fixed.angularity = {1.2, 1.2};
  const Plan f = drive(fixed, coupled_targets(), kCoupledStart, kCoupled);
  ASSERT_EQ(f.steps.size(), 4u);
  EXPECT_NE(f.steps[3].note.find(": no second pass, ang is fixed by its range"), std::string::npos) << f.steps[3].note;
}

TEST(CalibrationSecondPass, BudgetSpentDuringTheSecondPassReturnsTheFirstPassCalibration) {
  const Targets t = coupled_targets();
  Settings s;
  s.budget = 60;
  std::vector<Evaluation> h;
  const Plan full = drive(s, t, kCoupledStart, kCoupled, &h);
  ASSERT_EQ(full.steps.size(), 8u);
  // Pass 1's jobs: the first prefix whose plan runs pass 2.
  std::size_t pass1 = 0;
  while (dem::calibration::plan(s, t, kCoupledStart, {h.begin(), h.begin() + static_cast<long>(pass1)}).steps.size() <= 4)
    ++pass1;
  ASSERT_LT(pass1, h.size());
  for (const int extra : {0, 1, 2}) {
    SCOPED_TRACE(extra);
    Settings b = s;
    b.budget = static_cast<int>(pass1) + extra;
    std::vector<Evaluation> hb;
    const Plan p = drive(b, t, kCoupledStart, kCoupled, &hb);
    ASSERT_TRUE(p.done);
    EXPECT_FALSE(p.failed);
    EXPECT_EQ(static_cast<int>(hb.size()), b.budget);
    EXPECT_GT(p.steps.size(), 4u);
    EXPECT_EQ(p.steps.back().status, StepStatus::Budget);
    EXPECT_EQ(p.steps.back().pass, 2);
    // The result is pass 1's calibration, not the running step's best.
    EXPECT_EQ(p.best, full.steps[3].best);
    EXPECT_EQ(hb[p.best_index].params, p.best);
    EXPECT_NE(p.message.find("budget of " + std::to_string(b.budget) + " jobs spent in step "), std::string::npos)
        << p.message;
    EXPECT_NE(p.message.find(" of 2R pass 2; the result is the 2R pass 1 calibration"), std::string::npos) << p.message;
  }
}

// A campaign stored by revision 1 replays as it ran: the candidates below are those revision 1's
// planner proposed (before the second pass existed) for the coupled model with psi 11 deg (2R's 6 deg
// outside the closing check's tolerance: a switch to 3R), printed with %.17g. Revision 2 would start a
// second pass after the 2R step (d) instead (phi_c 29.56 deg against 28.75).
TEST(CalibrationSecondPass, RevisionOneReplaysAsThePlannerBeforeTheSecondPass) {
  struct Row {
    int step, model;
    double ang, alpha, ec, phi;
  };
  const Row expected[] = {
      {0, 2, 0.40000000000000002, 0.10000000000000001, 800000000, 20},
      {0, 2, 0.60000000000000009, 0.10000000000000001, 800000000, 20},
      {0, 2, 1.0714285714285705, 0.10000000000000001, 800000000, 20},
      {0, 2, 1.3999999999999999, 0.10000000000000001, 800000000, 20},
      {1, 2, 1.0714285714285705, 0.20000000000000001, 800000000, 20},
      {1, 2, 1.0714285714285705, 0.30000000000000004, 800000000, 20},
      {2, 2, 1.0714285714285705, 0.30000000000000004, 399999999.99999934, 20},
      {2, 2, 1.0714285714285705, 0.30000000000000004, 199999999.99999928, 20},
      {3, 2, 1.0714285714285705, 0.30000000000000004, 399999999.99999934, 24},
      {3, 2, 1.0714285714285705, 0.30000000000000004, 399999999.99999934, 28},
      {3, 2, 1.0714285714285705, 0.30000000000000004, 399999999.99999934, 25.428571428571445},
      {3, 2, 1.0714285714285705, 0.30000000000000004, 399999999.99999934, 26},
      {0, 3, 1.0714285714285705, 0.30000000000000004, 399999999.99999934, 25.428571428571445},
      {0, 3, 1.2714285714285705, 0.30000000000000004, 399999999.99999934, 25.428571428571445},
      {0, 3, 0.38367346938775437, 0.30000000000000004, 399999999.99999934, 25.428571428571445},
      {0, 3, 0, 0.30000000000000004, 399999999.99999934, 25.428571428571445},
      {3, 3, 0.38367346938775437, 0.30000000000000004, 399999999.99999934, 29.428571428571445},
      {3, 3, 0.38367346938775437, 0.30000000000000004, 399999999.99999934, 33.428571428571445},
      {3, 3, 0.38367346938775437, 0.30000000000000004, 399999999.99999934, 27.744897959183682},
      {3, 3, 0.38367346938775437, 0.30000000000000004, 399999999.99999934, 27.428571428571445},
  };
  Targets t = coupled_targets();
  t.psi_deg = 11.0;
  Settings s;
  s.budget = 120;
  s.revision = 1;
  std::vector<Evaluation> h;
  const Plan p = drive(s, t, kCoupledStart, kCoupled, &h);
  ASSERT_TRUE(p.done);
  ASSERT_EQ(h.size(), std::size(expected));
  const auto close = [](double a, double b) { return std::abs(a - b) <= 1e-12 * std::max(1.0, std::abs(b)); };
  for (std::size_t i = 0; i < h.size(); ++i) {
    const Row& r = expected[i];
    const Parameters& q = h[i].params;
    EXPECT_EQ(static_cast<int>(h[i].step), r.step) << i;
    EXPECT_EQ(q.spheres_per_element, r.model) << i;
    EXPECT_TRUE(close(q.angularity, r.ang) && close(q.stiffness_ratio, r.alpha) && close(q.contact_modulus, r.ec) &&
                close(q.friction_deg, r.phi))
        << i << ": " << q.angularity << " " << q.stiffness_ratio << " " << q.contact_modulus << " " << q.friction_deg;
  }
  ASSERT_EQ(p.steps.size(), 8u);
  for (const auto& o : p.steps) EXPECT_EQ(o.pass, 1);
  EXPECT_EQ(p.steps[3].note,
            "psi = 6.021 deg (2R), the experiment's 11 deg: outside the tolerance of 2 deg: switched to 3R, all four "
            "steps again");
  EXPECT_EQ(p.message, "calibrated in 20 jobs; psi = 11.14 deg (3R), the experiment's 11 deg: within 2 deg");
  EXPECT_EQ(p.best, h[18].params);
  // The stored history replays, prefix by prefix, to the same candidates under revision 1 only.
  for (std::size_t n = 0; n < h.size(); ++n) {
    const Plan mid = dem::calibration::plan(s, t, kCoupledStart, {h.begin(), h.begin() + static_cast<long>(n)});
    ASSERT_FALSE(mid.done) << n;
    EXPECT_EQ(mid.candidates.at(0), h[n].params) << n;
  }
  Settings now = s;
  now.revision = Settings::kRevision;
  EXPECT_THROW(dem::calibration::plan(now, t, kCoupledStart, h), std::invalid_argument);
}

// A later pass's step that ends on its first candidate (revision 4, dem/calibration.hpp): a noisy model
// in which phi_c = 22 + 7 ang + 0.13 (phi_mu - 25) and phi_peak = 30 + 0.5 (phi_mu - 25), each with
// N(0, 0.4 deg) per replicate, R = 4, alpha and E_c fixed by their ranges; truth ang 0.9, phi_mu 28, and
// each trial's experiment one more noisy sample at the truth (m = 1). From ang 0.6, phi_mu 20, pass 1's
// step (d) moves phi_mu by ~8 deg and so phi_c by ~1 deg: a second pass. Its step (a) moves ang back,
// which leaves phi_peak where it was, so its step (d) often ends on its first point (pass 2 step (a)'s
// best): one candidate, no slope of its own. Revision 4 gives it the interval of pass 1's step (d)
// line; revision 3, the same candidates (checked entry for entry), no interval. Over 400 trials the
// borrowed intervals must cover the true phi_mu (28: phi_peak does not depend on ang) at their stated
// 95 % +- 4 points (measured 94.8 % over 343 intervals; three binomial sd are 3.5 points), and their
// half-width / t must be sigma / sqrt(R_eff) / 0.5 within 10 % on average (measured 0.98).
TEST(CalibrationSecondPass, AStepEndingOnItsFirstCandidateTakesTheIntervalOfTheEarlierPassLine) {
  constexpr double sigma = 0.4, phi_true = 28.0, slope = 0.5;
  constexpr int trials = 400;
  const auto mean_of = [](const Parameters& p) {
    MacroParameters m;
    m.phi_c_deg = 22.0 + 7.0 * p.angularity + 0.13 * (p.friction_deg - 25.0);
    m.nu0 = 0.2;
    m.E0 = 10e6;
    m.phi_peak_deg = 30.0 + slope * (p.friction_deg - 25.0);
    return m;
  };
  Settings s;
  s.replicates = 4;
  s.budget = 400;
  s.stiffness_ratio = {0.3, 0.3};
  s.contact_modulus = {400e6, 400e6};
  const Parameters start = params(2, 0.6, 0.3, 400e6, 20.0);
  int one_candidate = 0, borrowed = 0, covered = 0;
  double width_ratio = 0.0;
  for (int trial = 0; trial < trials; ++trial) {
    std::vector<Evaluation> h3, h4;
    Plan p3, p4;
    for (const int revision : {3, 4}) {
      dem::PortableRng rng(9000 + trial);
      MacroParameters truth = mean_of(params(2, 0.9, 0.3, 400e6, phi_true));
      truth.phi_c_deg += sigma * normal(rng);
      truth.phi_peak_deg += sigma * normal(rng);
      const Targets t = targets_of(truth);
      const ReplicateModel model = [&](const Parameters& p, int) -> std::optional<MacroParameters> {
        MacroParameters m = mean_of(p);
        m.phi_c_deg += sigma * normal(rng);
        m.phi_peak_deg += sigma * normal(rng);
        return m;
      };
      Settings sr = s;
      sr.revision = revision;
      (revision == 3 ? p3 : p4) = drive_replicated(sr, t, start, model, revision == 3 ? &h3 : &h4);
    }
    ASSERT_TRUE(p4.done) << trial;
    // The same candidates and the same results: only the intervals differ.
    ASSERT_EQ(h3.size(), h4.size()) << trial;
    for (std::size_t i = 0; i < h3.size(); ++i) ASSERT_EQ(h3[i].params, h4[i].params) << trial << " " << i;
    ASSERT_EQ(p3.steps.size(), p4.steps.size()) << trial;
    for (std::size_t i = 0; i < p4.steps.size(); ++i) {
      const auto& o = p4.steps[i];
      if (o.step != Step::Friction || o.pass < 2) continue;
      // One candidate: the previous step's best, already in the history (no job of this step).
      int own = 0;
      for (const Evaluation& e : h4) own += e.step == Step::Friction && e.params.angularity == o.best.angularity;
      if (own != 0 || o.status != StepStatus::Converged) continue;
      EXPECT_FALSE(p3.steps[i].interval.available) << trial;
      EXPECT_EQ(p3.steps[i].interval.method, "no interval (one evaluated candidate in the step: no slope)") << trial;
      // The line is that of the latest earlier pass's step (d) whose own line was resolved, through
      // this step's one point.
      const dem::calibration::StepOutcome* earlier = nullptr;
      for (std::size_t j = 0; j < i; ++j) {
        const auto& e = p4.steps[j];
        if (e.step == Step::Friction && e.interval.available && e.interval.method.find("from pass") == std::string::npos)
          earlier = &e;
      }
      ASSERT_NE(earlier, nullptr) << trial;
      const auto& iv = o.interval;
      EXPECT_EQ(iv.slope, earlier->interval.slope) << trial;
      const std::string from = "from pass " + std::to_string(earlier->pass);
      EXPECT_NE(iv.method.find(from), std::string::npos) << iv.method;
      EXPECT_GT(iv.dof, earlier->interval.dof) << "the spread pools both steps' replicates";
      ++one_candidate;
      if (!iv.available) {
        // An earlier line too flat for the spread (the Fieller condition), said so.
        EXPECT_NE(iv.method.find("is not resolved by the replicate spread, " + from), std::string::npos) << iv.method;
        continue;
      }
      EXPECT_NEAR(iv.estimate, o.best.friction_deg + (o.target - o.reached) / iv.slope, 1e-9) << trial;
      ++borrowed;
      if (iv.low <= phi_true && phi_true <= iv.high) ++covered;
      width_ratio += iv.half_width / dem::calibration::student_t_975(iv.dof) /
                     (sigma / std::sqrt(iv.effective_replicates) / slope);
    }
  }
  const double coverage = static_cast<double>(covered) / borrowed;
  width_ratio /= borrowed;
  std::printf("later pass, one candidate: %d such steps in %d trials, %d with a borrowed interval, coverage %.3f, "
              "mean (half-width / t) / (sigma / sqrt(R_eff) / b) %.3f\n",
              one_candidate, trials, borrowed, coverage, width_ratio);
  ASSERT_GE(one_candidate, trials / 4);
  EXPECT_GE(borrowed, one_candidate * 9 / 10);
  EXPECT_NEAR(coverage, 0.95, 0.04);
  EXPECT_NEAR(width_ratio, 1.0, 0.10);
}


// The noisy model of the two revision tests below: `analytic`'s trends with each macro parameter's own
// noise per replicate, all four steps searching, R = 2, a noisy experiment (one more sample at the truth).
struct CoupledNoisy {
  static constexpr int trials = 300;
  static constexpr double sigma[4] = {0.4, 0.005, 0.02, 0.4};  // per step's measure: phi_c, nu0, ln E0, phi_peak
  static Parameters truth() { return params(2, 0.9, 0.2, 600e6, 28.0); }
  static double truth(int step) {
    const Parameters p = truth();
    const double v[4] = {p.angularity, p.stiffness_ratio, p.contact_modulus, p.friction_deg};
    return v[step];
  }
  static MacroParameters noisy(dem::PortableRng& rng, const Parameters& p) {
    MacroParameters m = analytic(p);
    m.phi_c_deg += sigma[0] * normal(rng);
    m.nu0 += sigma[1] * normal(rng);
    m.E0 *= std::exp(sigma[2] * normal(rng));
    m.phi_peak_deg += sigma[3] * normal(rng);
    return m;
  }
  /// Trial `trial`'s campaign under `revision`, from a start 30 % away; its history in `history`.
  static Plan run(int revision, int trial, std::vector<Evaluation>& history) {
    dem::PortableRng rng(13000 + trial);
    Targets t = targets_of(noisy(rng, truth()));
    t.psi_deg.reset();  // no closing check: one model throughout
    const ReplicateModel model = [&](const Parameters& p, int) -> std::optional<MacroParameters> {
      return noisy(rng, p);
    };
    Settings s;
    s.replicates = 2;
    s.budget = 400;
    s.revision = revision;
    return drive_replicated(s, t, params(2, 0.6, 0.26, 420e6, 20.0), model, &history);
  }
  /// Each step's last outcome's interval: the calibrated parameters'.
  static std::array<const dem::calibration::StepInterval*, 4> calibrated(const Plan& p) {
    std::array<const dem::calibration::StepInterval*, 4> iv{};
    for (const auto& o : p.steps) iv[static_cast<int>(o.step)] = &o.interval;
    return iv;
  }
};

// Revision 5 (dem/calibration.hpp, "The spread" and "Coupled intervals"): the replicate spread pooled
// over every candidate of the model, and a completed pass's four intervals from the joint delta
// method, so that each calibrated parameter's interval also carries the other parameters'
// uncertainty through the couplings between the steps. A noisy analytic model in which all four
// steps search (`analytic`'s trends: phi_peak rises with ang as phi_c does, E0 with alpha, nu0 with
// ang; each macro parameter with its own noise per replicate: phi_c and phi_peak 0.4 deg, nu0 0.005,
// E0 2 %), R = 2 as the calibration figures run, truth 2R ang 0.9, alpha 0.2, E_c 600 MPa, phi_mu 28
// from a start 30 % away, and each trial's experiment one more noisy sample at the truth (m = 1).
// Over 300 trials, against revision 4 on the same random numbers:
//  - the same candidates, entry for entry (only intervals differ);
//  - the calibrated parameters' intervals (each step's last outcome) are joint ones, with the
//    model-wide dof (R - 1 = 1 per candidate);
//  - ang and phi_mu cover the truth at 95 % +- 4 points (measured 93.3 % and 94.0 %; revision 4's
//    conditional phi_mu interval, which takes phi_c as exact, 81.9 %: required below 87 %);
//  - alpha and E_c, where alpha's step had a line (its first candidate often lands within nu0's
//    tolerance of 0.02, four times the noise: then alpha has no slope and no interval, and E_c's
//    interval cannot carry alpha's uncertainty, measured 87 % over all trials): 95 % +- 7 points over
//    those trials (72; three binomial sd are 7.7 points; measured 94.4 % and 98.6 %);
//  - half-width / t within 10 % of sigma / sqrt(R_eff) / |b| on average (the pooled spread
//    estimates sigma; R_eff = s^2 / (b^2 Var(u^)) by definition).
TEST(CalibrationReplicates, RevisionFiveIntervalsCarryTheCouplingBetweenTheSteps) {
  using M = CoupledNoisy;
  const int trials = M::trials;
  int all_n[4] = {}, all_in[4] = {}, full_n[4] = {}, full_in[4] = {}, rev4_n = 0, rev4_in = 0;
  double width_ratio[4] = {};
  for (int trial = 0; trial < trials; ++trial) {
    std::vector<Evaluation> h4, h5;
    const Plan p4 = M::run(4, trial, h4), p5 = M::run(5, trial, h5);
    ASSERT_TRUE(p5.done) << trial;
    ASSERT_EQ(h4.size(), h5.size()) << trial;
    for (std::size_t i = 0; i < h4.size(); ++i) ASSERT_EQ(h4[i].params, h5[i].params) << trial << " " << i;
    ASSERT_EQ(p4.steps.size(), p5.steps.size()) << trial;
    const int model_dof = static_cast<int>(h5.size());
    const auto iv = M::calibrated(p5), iv4 = M::calibrated(p4);
    const bool full = iv[1]->available;  // alpha had a line: every step is in the joint system
    for (int si = 0; si < 4; ++si) {
      if (!iv[si]->available) continue;
      EXPECT_EQ(iv[si]->dof, model_dof) << trial << " " << si;
      EXPECT_NE(iv[si]->method.find("joint delta method"), std::string::npos) << iv[si]->method;
      const bool in = iv[si]->low <= M::truth(si) && M::truth(si) <= iv[si]->high;
      ++all_n[si], all_in[si] += in;
      if (full) ++full_n[si], full_in[si] += in;
      width_ratio[si] += iv[si]->half_width / dem::calibration::student_t_975(iv[si]->dof) /
                         (M::sigma[si] / std::sqrt(iv[si]->effective_replicates) / std::abs(iv[si]->slope));
    }
    if (iv4[3]->available) ++rev4_n, rev4_in += iv4[3]->low <= M::truth(3) && M::truth(3) <= iv4[3]->high;
  }
  const char* name[4] = {"ang", "alpha", "E_c", "phi_mu"};
  for (int si = 0; si < 4; ++si) {
    const double all = static_cast<double>(all_in[si]) / all_n[si], full = static_cast<double>(full_in[si]) / full_n[si];
    width_ratio[si] /= all_n[si];
    std::printf("revision 5, %s: %d intervals in %d trials, coverage %.3f (%d trials with every step's line: %.3f), "
                "mean (half-width / t) / (sigma / sqrt(R_eff) / b) %.3f\n",
                name[si], all_n[si], trials, all, full_n[si], full, width_ratio[si]);
    EXPECT_NEAR(width_ratio[si], 1.0, 0.10) << name[si];
    if (si == 0 || si == 3) {
      EXPECT_GE(all_n[si], trials * 95 / 100) << name[si];
      EXPECT_NEAR(all, 0.95, 0.04) << name[si];
    } else {
      EXPECT_GE(full_n[si], trials / 5) << name[si];
      EXPECT_NEAR(full, 0.95, 0.07) << name[si];
    }
  }
  const double rev4 = static_cast<double>(rev4_in) / rev4_n;
  std::printf("revision 4, phi_mu: coverage %.3f over %d intervals\n", rev4, rev4_n);
  EXPECT_LT(rev4, 0.87) << "an interval conditional on phi_c should miss through the coupling";
}


// Revision 6 (dem/calibration.hpp, "The slope probe"): on the noisy model of the test above, a step
// whose first candidate already meets its tolerance without a slope known from the model's lines gets
// one more candidate. Over the same 300 trials: every calibrated parameter has an interval in at
// least 95 % of them (alpha had one in 24 % at revision 5; measured 294 of 300), each covers the truth
// at 95 % +- 4 points over all trials (measured ang 93.3 %, alpha 94.9 %, E_c 93.3 %, phi_mu 96.0 %;
// E_c's 87.3 % at revision 5 came from alpha's missing line), and the probes cost at most 2
// candidates (R = 2 jobs each) per pass on average (measured 0.34). Revision 5's campaigns
// replay unchanged (the test above runs revision 5 explicitly).
TEST(CalibrationReplicates, RevisionSixProbesAStepWithoutASlopeSoThatEveryParameterHasAnInterval) {
  using M = CoupledNoisy;
  const int trials = M::trials;
  int n_iv[4] = {}, n_in[4] = {};
  long extra = 0, passes = 0;
  for (int trial = 0; trial < trials; ++trial) {
    std::vector<Evaluation> h5, h6;
    const Plan p5 = M::run(5, trial, h5), p6 = M::run(6, trial, h6);
    ASSERT_TRUE(p6.done) << trial;
    const auto iv = M::calibrated(p6);
    for (int si = 0; si < 4; ++si) {
      if (!iv[si]->available) continue;
      ++n_iv[si];
      n_in[si] += iv[si]->low <= M::truth(si) && M::truth(si) <= iv[si]->high;
    }
    extra += static_cast<long>(h6.size()) - static_cast<long>(h5.size());
    passes += p6.steps.back().pass;
  }
  const char* name[4] = {"ang", "alpha", "E_c", "phi_mu"};
  for (int si = 0; si < 4; ++si) {
    const double coverage = static_cast<double>(n_in[si]) / n_iv[si];
    std::printf("revision 6, %s: %d intervals in %d trials, coverage %.3f\n", name[si], n_iv[si], trials, coverage);
    EXPECT_GE(n_iv[si], trials * 95 / 100) << name[si];
    EXPECT_NEAR(coverage, 0.95, 0.04) << name[si];
  }
  const double per_pass = static_cast<double>(extra) / static_cast<double>(passes);
  std::printf("revision 6: %.2f more candidates per pass than revision 5 (%ld over %ld passes)\n", per_pass, extra, passes);
  EXPECT_LE(per_pass, 2.0);
}
TEST(CalibrationSecondPass, MaxPassesOutOfRangeIsRefusedNamingTheField) {
  for (int n : {0, -1, 11}) {
    Settings s;
    s.max_passes = n;
    const std::string e = plan_error(s, coupled_targets());
    EXPECT_NE(e.find("settings.max_passes = " + std::to_string(n) + ": allowed 1..10"), std::string::npos) << e;
  }
  Settings edge;
  edge.max_passes = 10;
  EXPECT_EQ(plan_error(edge, coupled_targets()), "accepted");
}

// Self-consistency on the DEM itself: a synthetic "experiment" is the model's own triaxial test at
// known parameters (2R, 150 elements, E_c 10 MPa at sigma3 20 kPa, 10% axial strain: small and soft
// so that one job takes seconds); a campaign started far from them must reproduce the experiment and
// come most of the way back to them (the bounds below say how far one sample per candidate can).
// Each candidate is a real run_job with the experiment's seed (common random numbers), step (c)
// reusing step (b)'s porosity bounds as the server does (tests/calibration_support.hpp).
// ang and alpha are fixed at the truth (one-value ranges): at 150 elements their signals are within
// the sample noise (measured: phi_c 27.2 and 31.4 deg at ang 0.437 and 0.443; nu0 +-0.02), so a
// search on them calibrates noise. E_c -> E0 and phi_mu -> phi_peak are searched.
TEST(CalibrationDem, SyntheticExperimentIsCalibratedFromAFarStartTowardItsParameters) {
  dem::JobSpec base = dem::test::small_campaign_base();
  base.sample.threads = 2;
  base.rd = 0.5;
  base.sigma3 = 20e3;
  base.triaxial.final_strain = 0.10;
  const Parameters truth = params(2, 0.8, 0.3, 10e6, 25.0);
  const dem::JobOutcome experiment = dem::run_job(dem::calibration::candidate_spec(base, truth));
  ASSERT_TRUE(experiment.triaxial.has_value());
  const MacroParameters target = experiment.triaxial->macro;
  std::printf("experiment: E0 %.4g nu0 %.3f phi_peak %.2f phi_c %.2f psi %.2f\n", target.E0, target.nu0,
              target.phi_peak_deg, target.phi_c_deg, target.psi_deg);

  Settings s;
  s.candidates_per_round = 2;
  s.budget = 24;
  // Tolerances at the sample's noise: at 150 elements E0 scatters by ~3% and phi_peak by ~2 deg
  // between samples at the truth (seeds 5-9: E0 1.11-1.18 MPa, phi_peak 28.7-34.5 deg), and more at
  // high friction (phi_mu 40, E_c 1.32-1.36e7: E0 1.18-1.57 MPa), so a tighter tolerance only chases
  // that noise until the budget is spent.
  s.tolerance_E0 = 0.08;
  s.tolerance_phi_peak_deg = 1.5;
  s.angularity = {truth.angularity, truth.angularity};
  s.stiffness_ratio = {truth.stiffness_ratio, truth.stiffness_ratio};
  s.switch_to_3r = false;
  // A start far outside that noise (E_c 3x, phi_mu 15 deg too high: phi_peak ~6 deg above the
  // target), so both searches have to travel and a start that happens to lie within tolerance
  // cannot pass for a calibration.
  const Parameters from = params(2, 0.8, 0.3, 30e6, 40.0);
  // Every candidate run to its end, as this test was measured (early stop: tests/test_early_stop.cpp,
  // and on the DEM through the service, test_campaign_service).
  s.early_stop = false;
  const dem::test::InProcessCampaign c =
      dem::test::run_campaign_in_process(s, targets_of(target), dem::calibration::candidate_spec(base, from));
  const Plan& p = c.plan;
  ASSERT_TRUE(p.done);
  ASSERT_FALSE(p.failed) << p.message;
  for (const auto& o : p.steps)
    std::printf("step %-18s %-16s reached %.4g (target %.4g) %s\n", dem::calibration::step_label(o.step),
                dem::calibration::step_status_name(o.status), o.reached, o.target, o.note.c_str());
  std::printf("calibrated in %d jobs: ang %.3f alpha %.3f E_c %.4g phi_mu %.2f (truth 0.8 0.3 1e7 25)\n",
              p.evaluated, p.best.angularity, p.best.stiffness_ratio, p.best.contact_modulus, p.best.friction_deg);
  EXPECT_EQ(p.steps.at(0).status, dem::calibration::StepStatus::Fixed);
  EXPECT_EQ(p.steps.at(1).status, dem::calibration::StepStatus::Fixed);
  EXPECT_EQ(p.best.angularity, truth.angularity);
  EXPECT_EQ(p.best.stiffness_ratio, truth.stiffness_ratio);
  // Each step ends within its tolerance of the experiment: the calibrated candidate reproduces it.
  EXPECT_LE(std::abs(p.steps.at(2).reached / target.E0 - 1.0), s.tolerance_E0);
  EXPECT_LE(std::abs(p.steps.at(3).reached - target.phi_peak_deg), s.tolerance_phi_peak_deg);
  // And the parameters travel most of the way from the start to the truth. One sample per candidate
  // cannot tell them closer at this size: the E0 noise above is 15-20% on E_c (E0 grows as about
  // E_c^0.8), E_c is calibrated at the start's phi_mu (the second pass is for phi_c, and ang is fixed
  // here), and phi_peak rises by only ~0.6 deg per degree of phi_mu (seed 5: 28.7, 30.9, 35.1, 37.4 deg
  // at 20, 25, 31, 40), so its 1.5 deg tolerance and ~1.3 deg noise are 2-3 deg each on phi_mu.
  // Measured (portable build):
  // E_c 1.30e7, phi_mu 23.5 in 11 jobs; with other last bits (Eigen scalar) 1.32e7, 32.0 in 16 jobs.
  // Closer needs replicates (several samples per candidate).
  const auto ln_ec_error = [&](const Parameters& q) { return std::abs(std::log(q.contact_modulus / truth.contact_modulus)); };
  const auto phi_error = [&](const Parameters& q) { return std::abs(q.friction_deg - truth.friction_deg); };
  EXPECT_LT(ln_ec_error(p.best), 0.5 * ln_ec_error(from));
  EXPECT_LT(phi_error(p.best), 0.6 * phi_error(from));
  for (const auto& o : p.steps) EXPECT_NE(o.status, dem::calibration::StepStatus::Budget) << o.note;
}

}  // namespace
