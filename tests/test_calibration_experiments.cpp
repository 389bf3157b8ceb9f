// Several experiments at once (issue 21 part 6; dem/calibration.hpp, "Several experiments"): the
// planner against analytic models run at two sigma3, one consistent (every target met at one set of
// parameters), one inconsistent (no ang meets both phi_c: the compromise and its note), the job count,
// failures and early stops at some experiments, and the single-experiment replay pinned bit for bit.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "calibration_digest.hpp"
#include "dem/calibration.hpp"

namespace {

using dem::MacroParameters;
using dem::calibration::Evaluation;
using dem::calibration::ExperimentResult;
using dem::calibration::Parameters;
using dem::calibration::Plan;
using dem::calibration::Settings;
using dem::calibration::Step;
using dem::calibration::StepStatus;
using dem::calibration::Targets;

/// A macro model at one experiment's confining stress [Pa]; nullopt: the job failed.
using Model = std::function<std::optional<MacroParameters>(const Parameters&, double sigma3)>;

/// Table 1's trends at confining stress sigma3: phi_c and nu0 independent of it, E0 ~ sigma3^0.5
/// (each experiment its own E0 target), phi_peak falling with it (less dilation under more confinement).
MacroParameters two_stress_model(const Parameters& p, double sigma3) {
  MacroParameters m;
  const double s = sigma3 / 100e3;
  m.phi_c_deg = 22.0 + 7.0 * p.angularity + 0.02 * (p.friction_deg - 25.0);
  m.nu0 = 0.32 - 0.25 * p.stiffness_ratio + 0.01 * p.angularity;
  m.E0 = 0.02 * p.contact_modulus * (1.0 + 0.5 * p.stiffness_ratio) * std::sqrt(s);
  m.phi_peak_deg = m.phi_c_deg + 0.35 * (p.friction_deg - 15.0) + 0.5 * p.angularity - 2.0 * std::log(s);
  m.psi_deg = 10.0 - 3.0 * std::log(s) + 0.05 * (p.friction_deg - 25.0);
  return m;
}

Parameters params(int model, double ang, double alpha, double ec, double phi) {
  Parameters p;
  p.spheres_per_element = model;
  p.angularity = ang;
  p.stiffness_ratio = alpha;
  p.contact_modulus = ec;
  p.friction_deg = phi;
  return p;
}

ExperimentResult result_of(const std::optional<MacroParameters>& m) {
  ExperimentResult r;
  r.ok = m.has_value();
  if (m) r.macro = *m;
  return r;
}

/// The server's driver in-process: each candidate run at every experiment (sigma3 in order).
Plan drive(const Settings& s, const std::vector<Targets>& t, const std::vector<double>& sigma3, const Parameters& start,
           const Model& model, std::vector<Evaluation>* history_out = nullptr) {
  std::vector<Evaluation> h;
  for (int round = 0; round < 400; ++round) {
    const Plan p = dem::calibration::plan(s, t, start, h);
    if (p.done) {
      if (history_out) *history_out = h;
      return p;
    }
    for (const Parameters& c : p.candidates) {
      Evaluation e;
      e.step = p.step;
      e.params = c;
      static_cast<ExperimentResult&>(e) = result_of(model(c, sigma3[0]));
      for (std::size_t k = 1; k < sigma3.size(); ++k) e.other_experiments.push_back(result_of(model(c, sigma3[k])));
      h.push_back(e);
    }
  }
  ADD_FAILURE() << "no end after 400 rounds";
  return {};
}

std::vector<Targets> targets_at(const Parameters& truth, const std::vector<double>& sigma3) {
  std::vector<Targets> t;
  for (double s3 : sigma3) {
    t.push_back(dem::calibration::targets_from(two_stress_model(truth, s3)));
    t.back().name = "sigma3-" + std::to_string(static_cast<int>(s3 / 1e3)) + "kPa";
  }
  return t;
}

TEST(CalibrationExperiments, TwoConfiningStressesAreMetAtOnceWithEachItsOwnE0Target) {
  const Parameters truth = params(2, 0.9, 0.3, 400e6, 28.0);
  const std::vector<double> sigma3{100e3, 300e3};
  const std::vector<Targets> t = targets_at(truth, sigma3);
  ASSERT_GT(t[1].E0, 1.7 * t[0].E0);  // E0 rises with sigma3: one E0 target could not serve both
  Settings s;
  s.budget = 200;
  s.candidates_per_round = 3;
  std::vector<Evaluation> h;
  const Model model = [](const Parameters& p, double s3) { return two_stress_model(p, s3); };
  const Plan p = drive(s, t, sigma3, params(2, 0.4, 0.1, 800e6, 20.0), model, &h);
  ASSERT_TRUE(p.done);
  EXPECT_FALSE(p.failed);
  ASSERT_EQ(p.steps.size(), 4u) << p.message;
  for (const auto& o : p.steps) {
    EXPECT_EQ(o.status, StepStatus::Converged) << dem::calibration::step_label(o.step) << ": " << o.note;
    ASSERT_EQ(o.experiments.size(), 2u);
    EXPECT_EQ(o.note.find("compromise"), std::string::npos) << o.note;
  }
  // Each experiment's value at the result within the step's tolerance of its own target.
  for (std::size_t k = 0; k < sigma3.size(); ++k) {
    const MacroParameters got = two_stress_model(p.best, sigma3[k]);
    EXPECT_NEAR(got.nu0, t[k].nu0, s.tolerance_nu0) << k;
    EXPECT_NEAR(got.E0 / t[k].E0, 1.0, s.tolerance_E0) << k;
    EXPECT_NEAR(got.phi_peak_deg, t[k].phi_peak_deg, s.tolerance_phi_peak_deg) << k;
  }
  // Step (c): per-experiment targets (E0 [Pa]), the combined one their geometric mean.
  const auto& c = p.steps[2];
  EXPECT_NEAR(c.experiments[0].target / t[0].E0, 1.0, 1e-12);  // exp(ln E0)
  EXPECT_NEAR(c.experiments[1].target / t[1].E0, 1.0, 1e-12);
  EXPECT_NEAR(c.target, std::sqrt(t[0].E0 * t[1].E0), 1e-6 * t[0].E0);
  EXPECT_NEAR(p.best.contact_modulus / truth.contact_modulus, 1.0, 0.08);
  EXPECT_NEAR(p.best.angularity, truth.angularity, 0.1);
  // Every candidate is a job at each experiment: the runs count both.
  EXPECT_EQ(p.runs, 2 * p.evaluated);
  EXPECT_NE(p.message.find("calibrated in " + std::to_string(2 * h.size()) + " jobs"), std::string::npos) << p.message;
  // The closing check at both: psi met at each experiment.
  EXPECT_NE(p.steps[3].note.find("at sigma3-100kPa / sigma3-300kPa, the experiments'"), std::string::npos)
      << p.steps[3].note;
  EXPECT_NE(p.steps[3].note.find("within the tolerance"), std::string::npos) << p.steps[3].note;
  // Replay: any prefix proposes what followed it.
  for (std::size_t n : {std::size_t{3}, h.size() / 2, h.size() - 1}) {
    const Plan mid = dem::calibration::plan(s, t, params(2, 0.4, 0.1, 800e6, 20.0), {h.begin(), h.begin() + n});
    ASSERT_FALSE(mid.done) << n;
    EXPECT_EQ(mid.candidates.at(0), h[n].params) << n;
  }
}

TEST(CalibrationExperiments, InconsistentExperimentsEndAtTheCompromiseWithEachResidualNamed) {
  // Experiment B's phi_c is 3 deg above what any ang gives with A's: no ang is within 0.5 deg of both.
  const Parameters truth = params(2, 0.7, 0.3, 400e6, 28.0);
  const std::vector<double> sigma3{100e3, 300e3};
  std::vector<Targets> t = targets_at(truth, sigma3);
  t[0].name = "A";
  t[1].name = "B";
  t[1].phi_c_deg += 3.0;
  Settings s;
  s.budget = 200;
  s.candidates_per_round = 2;
  const Model model = [](const Parameters& p, double s3) { return two_stress_model(p, s3); };
  std::vector<Evaluation> h;
  const Plan p = drive(s, t, sigma3, params(2, 0.4, 0.1, 800e6, 20.0), model, &h);
  ASSERT_TRUE(p.done);
  EXPECT_FALSE(p.failed);
  ASSERT_GE(p.steps.size(), 1u);
  const auto& a = p.steps[0];
  EXPECT_EQ(a.status, StepStatus::Resolution) << a.note;
  // The compromise: the mean error's zero, phi_c 1.5 deg above A's target and below B's (at the
  // start's phi_mu, 20 deg), within the step's resolution (0.01 in ang: 0.07 deg).
  const double ang_mean = (0.5 * (t[0].phi_c_deg + t[1].phi_c_deg) - 22.0 - 0.02 * (20.0 - 25.0)) / 7.0;
  EXPECT_NEAR(p.steps[0].best.angularity, ang_mean, 0.012);
  ASSERT_EQ(a.experiments.size(), 2u);
  EXPECT_NEAR(a.experiments[0].reached - a.experiments[0].target, 1.5, 0.1);
  EXPECT_NEAR(a.experiments[1].reached - a.experiments[1].target, -1.5, 0.1);
  EXPECT_NEAR(a.reached, a.target, 0.1);  // the combined measure meets the combined target
  EXPECT_NE(a.note.find("no candidate met the tolerance at every experiment"), std::string::npos) << a.note;
  EXPECT_NE(a.note.find(" at A (target "), std::string::npos) << a.note;
  EXPECT_NE(a.note.find(" at B (target "), std::string::npos) << a.note;
  EXPECT_NE(a.note.find("residual 1.5"), std::string::npos) << a.note;
  EXPECT_NE(a.note.find("residual -1.5"), std::string::npos) << a.note;
  // The later steps are consistent: they converge from the compromise.
  for (std::size_t i = 1; i < 4 && i < p.steps.size(); ++i)
    EXPECT_EQ(p.steps[i].status, StepStatus::Converged) << i << ": " << p.steps[i].note;
  // After a compromise the second pass is judged on the mean phi_c error (within: phi_mu moved it
  // 0.02 per deg), not at every experiment (each 1.5 deg off): no second pass is chased.
  EXPECT_EQ(p.steps.size(), 4u) << p.steps.back().note;
  for (const auto& o : p.steps) EXPECT_EQ(o.pass, 1) << o.note;
}

/// For the second pass: phi_c coupled to phi_mu by `coupling[k]` per degree at experiment k, phi_peak
/// independent of ang (so that a pass's step (d) ends where the one before did, and the second pass's
/// effect is step (a)'s alone); the other measures as two_stress_model.
MacroParameters coupled_model(const Parameters& p, double sigma3, double coupling) {
  MacroParameters m = two_stress_model(p, sigma3);
  m.phi_c_deg = 22.0 + 7.0 * p.angularity + coupling * (p.friction_deg - 28.0);
  m.phi_peak_deg = 30.0 + 0.35 * (p.friction_deg - 28.0) - 2.0 * std::log(sigma3 / 100e3);
  return m;
}

/// The steps of `p` that belong to pass `pass` (of the first model).
std::vector<const dem::calibration::StepOutcome*> steps_of_pass(const Plan& p, int pass) {
  std::vector<const dem::calibration::StepOutcome*> out;
  for (const auto& o : p.steps)
    if (o.pass == pass) out.push_back(&o);
  return out;
}

TEST(CalibrationExperiments, ASecondPassRunsWhenPhiCLeavesItsToleranceAtOneExperiment) {
  // Experiment B's phi_c moves with phi_mu (0.2 per deg), A's does not, and B's target lies 1.6 deg
  // below the model's value at the truth. From phi_mu 20 deg both phi_c are met at ang 0.9 (B's
  // coupling cancels its offset there); step (d) takes phi_mu to about 28 deg, which puts B's phi_c
  // 1.6 deg above its target while A's stays on it: the mean error (0.8 deg) is within the 1 deg
  // tolerance, B's is not. Step (a) met both, so the test is at every experiment: a second pass,
  // whose step (a) meets both at phi_mu 28 (A's phi_c 0.8 below, B's 0.8 above).
  const Parameters truth = params(2, 0.9, 0.3, 400e6, 28.0);
  const std::vector<double> sigma3{100e3, 300e3};
  const std::vector<double> coupling{0.0, 0.2};
  std::vector<Targets> t;
  for (std::size_t k = 0; k < 2; ++k) t.push_back(dem::calibration::targets_from(coupled_model(truth, sigma3[k], coupling[k])));
  t[0].name = "A";
  t[1].name = "B";
  t[1].phi_c_deg -= 1.6;
  Settings s;
  s.budget = 400;
  s.candidates_per_round = 2;
  s.tolerance_phi_c_deg = 1.0;
  const Model model = [&](const Parameters& p, double s3) { return coupled_model(p, s3, s3 > 200e3 ? coupling[1] : coupling[0]); };
  std::vector<Evaluation> h;
  const Parameters start = params(2, 0.9, 0.1, 800e6, 20.0);
  const Plan p = drive(s, t, sigma3, start, model, &h);
  ASSERT_TRUE(p.done) << p.message;
  EXPECT_FALSE(p.failed) << p.message;
  const auto first = steps_of_pass(p, 1);
  const auto second = steps_of_pass(p, 2);
  ASSERT_EQ(first.size(), 4u) << p.message;
  ASSERT_EQ(second.size(), 4u) << p.message;
  EXPECT_TRUE(steps_of_pass(p, 3).empty()) << p.steps.back().note;
  EXPECT_EQ(first[0]->status, StepStatus::Converged) << first[0]->note;
  // Pass 1's calibrated candidate: B off, A on, their mean within (a rule on the mean alone would
  // not have run the second pass).
  const Parameters one = first[3]->best;
  const double e_a = model(one, sigma3[0])->phi_c_deg - t[0].phi_c_deg;
  const double e_b = model(one, sigma3[1])->phi_c_deg - t[1].phi_c_deg;
  ASSERT_LE(std::abs(e_a), 1.0);
  ASSERT_GT(std::abs(e_b), 1.0);
  ASSERT_LE(std::abs(0.5 * (e_a + e_b)), 1.0);
  const std::string& why = first[3]->note;
  EXPECT_NE(why.find(" deg at A / B after phi_mu -> phi_peak"), std::string::npos) << why;
  EXPECT_NE(why.find("targets "), std::string::npos) << why;
  EXPECT_NE(why.find("second pass of the four steps"), std::string::npos) << why;
  EXPECT_EQ(why.find("on their mean"), std::string::npos) << why;
  // Pass 2 meets phi_c at both, and says so.
  EXPECT_EQ(second[0]->status, StepStatus::Converged) << second[0]->note;
  for (std::size_t k = 0; k < 2; ++k)
    EXPECT_LE(std::abs(model(p.best, sigma3[k])->phi_c_deg - t[k].phi_c_deg), 1.0) << k;
  EXPECT_NE(second[3]->note.find("of pass 2 (targets "), std::string::npos) << second[3]->note;
  EXPECT_NE(second[3]->note.find("within the tolerance"), std::string::npos) << second[3]->note;
  // Replay: any prefix proposes what followed it, pass 2 included.
  for (std::size_t n : {h.size() / 2, h.size() - 1}) {
    const Plan mid = dem::calibration::plan(s, t, start, {h.begin(), h.begin() + static_cast<long>(n)});
    ASSERT_FALSE(mid.done) << n;
    EXPECT_EQ(mid.candidates.at(0), h[n].params) << n;
  }
}

TEST(CalibrationExperiments, AfterACompromiseTheSecondPassIsJudgedOnTheMeanError) {
  // B's phi_c target 3 deg above A's: no ang meets both within 1 deg, step (a) ends at the compromise
  // (the mean error's zero) at phi_mu 20 deg. Both phi_c move with phi_mu (0.2 per deg): step (d)'s
  // move to about 28 deg puts the mean error near 1.6 deg, outside: a second pass, whose step (a)
  // finds the compromise again at the new phi_mu; after it the mean is within and the passes end,
  // though neither experiment is within 1 deg (met-on-all is out of reach, not chased).
  const Parameters truth = params(2, 0.9, 0.3, 400e6, 28.0);
  const std::vector<double> sigma3{100e3, 300e3};
  std::vector<Targets> t;
  for (double s3 : sigma3) t.push_back(dem::calibration::targets_from(coupled_model(truth, s3, 0.2)));
  t[0].name = "A";
  t[1].name = "B";
  t[1].phi_c_deg += 3.0;
  Settings s;
  s.budget = 400;
  s.candidates_per_round = 2;
  s.tolerance_phi_c_deg = 1.0;
  const Model model = [](const Parameters& p, double s3) { return coupled_model(p, s3, 0.2); };
  const Plan p = drive(s, t, sigma3, params(2, 0.9, 0.1, 800e6, 20.0), model);
  ASSERT_TRUE(p.done) << p.message;
  const auto first = steps_of_pass(p, 1);
  const auto second = steps_of_pass(p, 2);
  ASSERT_EQ(first.size(), 4u) << p.message;
  ASSERT_EQ(second.size(), 4u) << p.message;
  EXPECT_TRUE(steps_of_pass(p, 3).empty()) << p.steps.back().note;
  EXPECT_NE(first[0]->status, StepStatus::Converged) << first[0]->note;
  EXPECT_NE(first[0]->note.find("no candidate met the tolerance at every experiment"), std::string::npos);
  const std::string& why = first[3]->note;
  EXPECT_NE(why.find("on their mean (step (a) met no candidate at every experiment)"), std::string::npos) << why;
  EXPECT_NE(why.find("second pass of the four steps"), std::string::npos) << why;
  EXPECT_NE(second[3]->note.find("within the tolerance"), std::string::npos) << second[3]->note;
  // The result: the compromise at the final phi_mu, each experiment 1.5 deg off, the mean on target.
  const double e_a = model(p.best, sigma3[0])->phi_c_deg - t[0].phi_c_deg;
  const double e_b = model(p.best, sigma3[1])->phi_c_deg - t[1].phi_c_deg;
  EXPECT_GT(std::abs(e_a), 1.0);
  EXPECT_GT(std::abs(e_b), 1.0);
  EXPECT_LE(std::abs(0.5 * (e_a + e_b)), 1.0);
}

TEST(CalibrationExperiments, TheBudgetCountsEveryExperimentsJobs) {
  const Parameters truth = params(2, 0.9, 0.3, 400e6, 28.0);
  const std::vector<double> sigma3{100e3, 200e3, 400e3};
  const std::vector<Targets> t = targets_at(truth, sigma3);
  Settings s;
  s.budget = 20;
  s.replicates = 2;
  s.candidates_per_round = 2;
  const Model model = [](const Parameters& p, double s3) { return two_stress_model(p, s3); };
  // Replicates: the driver above records one macro; the planner counts R x K jobs per candidate.
  std::vector<Evaluation> h;
  const Plan p = drive(s, t, sigma3, params(2, 0.4, 0.1, 800e6, 20.0), model, &h);
  ASSERT_TRUE(p.done);
  EXPECT_EQ(static_cast<int>(h.size()), 20 / (2 * 3));  // 3 candidates of 6 jobs each
  EXPECT_EQ(p.runs, 18);
  EXPECT_NE(p.message.find("budget of 20 jobs spent"), std::string::npos) << p.message;
}

TEST(CalibrationExperiments, ACandidateFailedAtOneExperimentIsAFailedCandidate) {
  const Parameters truth = params(2, 0.9, 0.3, 400e6, 28.0);
  const std::vector<double> sigma3{100e3, 300e3};
  const std::vector<Targets> t = targets_at(truth, sigma3);
  Settings s;
  s.budget = 200;
  // The 300 kPa job fails whenever ang > 1.1: those candidates have no combined error.
  const Model model = [](const Parameters& p, double s3) -> std::optional<MacroParameters> {
    if (s3 > 200e3 && p.angularity > 1.1) return std::nullopt;
    return two_stress_model(p, s3);
  };
  std::vector<Evaluation> h;
  const Plan p = drive(s, t, sigma3, params(2, 1.3, 0.1, 800e6, 20.0), model, &h);
  ASSERT_TRUE(p.done);
  EXPECT_FALSE(p.failed) << p.message;
  EXPECT_EQ(p.steps[0].status, StepStatus::Converged) << p.steps[0].note;
  EXPECT_LE(p.steps[0].best.angularity, 1.1);
  for (std::size_t i = 0; i < h.size(); ++i) {
    if (h[i].params.angularity > 1.1) {
      EXPECT_NE(p.best_index, static_cast<int>(i));
    }
  }
}

TEST(CalibrationExperiments, AHistoryWithTheWrongNumberOfExperimentsOrAPartialStopIsRefused) {
  const Parameters truth = params(2, 0.9, 0.3, 400e6, 28.0);
  const std::vector<double> sigma3{100e3, 300e3};
  const std::vector<Targets> t = targets_at(truth, sigma3);
  Settings s;
  const Parameters start = params(2, 0.4, 0.1, 800e6, 20.0);
  const Plan first = dem::calibration::plan(s, t, start, {});
  ASSERT_FALSE(first.done);
  Evaluation e;
  e.step = first.step;
  e.params = first.candidates.at(0);
  static_cast<ExperimentResult&>(e) = result_of(two_stress_model(e.params, sigma3[0]));
  // One experiment's result where the campaign has two.
  try {
    dem::calibration::plan(s, t, start, {e});
    ADD_FAILURE() << "a history entry without the second experiment was accepted";
  } catch (const std::invalid_argument& ex) {
    EXPECT_NE(std::string(ex.what()).find("has results for 1 experiments; the campaign has 2"), std::string::npos)
        << ex.what();
  }
  // No experiments, or more than the limit: named.
  try {
    dem::calibration::plan(s, std::vector<Targets>{}, start, {});
    ADD_FAILURE() << "no experiments accepted";
  } catch (const std::invalid_argument& ex) {
    EXPECT_NE(std::string(ex.what()).find("experiments"), std::string::npos) << ex.what();
    EXPECT_NE(std::string(ex.what()).find("1.." + std::to_string(dem::calibration::kMaxExperiments)),
              std::string::npos)
        << ex.what();
  }
  // A bad target at the second experiment names it.
  std::vector<Targets> bad = t;
  bad[1].nu0 = 0.7;
  try {
    dem::calibration::plan(s, bad, start, {});
    ADD_FAILURE() << "nu0 0.7 accepted";
  } catch (const std::invalid_argument& ex) {
    EXPECT_NE(std::string(ex.what()).find("experiments[1] target nu0"), std::string::npos) << ex.what();
  }
  // Early stop at one experiment and not the other: not what the driver records.
  const Settings es = s;
  std::vector<Evaluation> h;
  const Model model = [](const Parameters& p, double s3) { return two_stress_model(p, s3); };
  for (int round = 0; round < 100; ++round) {
    const Plan p = dem::calibration::plan(es, t, start, h);
    ASSERT_FALSE(p.done);
    if (p.step == Step::Friction) {
      Evaluation d;
      d.step = p.step;
      d.params = p.candidates.at(0);
      static_cast<ExperimentResult&>(d) = result_of(model(d.params, sigma3[0]));
      d.early_stop_bound = 60.0;
      d.other_experiments.push_back(result_of(model(d.params, sigma3[1])));
      h.push_back(d);
      try {
        dem::calibration::plan(es, t, start, h);
        ADD_FAILURE() << "a candidate stopped at one experiment only was accepted";
      } catch (const std::invalid_argument& ex) {
        EXPECT_NE(std::string(ex.what()).find("stopped early at some experiments and not at others"),
                  std::string::npos)
            << ex.what();
      }
      // Stopped at both: a bound, never the best while a value exists.
      h.back().other_experiments[0].early_stop_bound = 60.0;
      const Plan q = dem::calibration::plan(es, t, start, h);
      EXPECT_NE(q.best_index, static_cast<int>(h.size()) - 1);
      return;
    }
    for (const Parameters& c : p.candidates) {
      Evaluation n;
      n.step = p.step;
      n.params = c;
      static_cast<ExperimentResult&>(n) = result_of(model(c, sigma3[0]));
      n.other_experiments.push_back(result_of(model(c, sigma3[1])));
      h.push_back(n);
    }
  }
  ADD_FAILURE() << "step (d) never reached";
}

/// A campaign digest without each outcome's interval (from " iv " to " | " on its line).
std::string without_intervals(std::string digest) {
  for (std::size_t at = digest.find(" iv "); at != std::string::npos; at = digest.find(" iv ", at + 1)) {
    const std::size_t end = digest.find(" | ", at);
    if (end == std::string::npos || digest.find('\n', at) < end) continue;
    digest.erase(at, end - at);
  }
  return digest;
}

TEST(CalibrationExperiments, OneExperimentPlansAsBefore) {
  // The digest of a campaign with replicates, intervals, early stops and a 2R -> 3R switch, as the
  // planner without several experiments (main's, with the second pass) computes it: its text hashed,
  // printed here when it differs. Revision 1 (one pass per model) is the planner before the second
  // pass too (its text without the pass column hashed to 10772621897435986716 both before and after
  // it); revision 2 runs a second pass of 2R before the switch. Revision 3 plans the same candidates
  // (the same digest with its intervals' text taken out) and only widens the intervals.
  const std::string one_pass = dem::test::single_experiment_campaign_digest(1);
  EXPECT_EQ(dem::test::fnv1a(one_pass), 5932626158129316468ull) << one_pass;
  EXPECT_EQ(one_pass.find(" pass 2 "), std::string::npos);
  const std::string digest = dem::test::single_experiment_campaign_digest(2);
  EXPECT_EQ(dem::test::fnv1a(digest), 457041245458996963ull) << digest;
  const std::string noisy = dem::test::single_experiment_campaign_digest(3);
  EXPECT_EQ(without_intervals(noisy), without_intervals(digest));
  EXPECT_NE(noisy, digest) << "revision 3's intervals are wider";
  // Revision 4 only adds intervals to later passes' steps that ended on one candidate.
  EXPECT_EQ(without_intervals(dem::test::single_experiment_campaign_digest(4)), without_intervals(digest));
  EXPECT_NE(digest.find(" stopped\n"), std::string::npos);
  EXPECT_NE(digest.find("switched to 3R"), std::string::npos);
  EXPECT_NE(digest.find(" pass 2 "), std::string::npos);
}

}  // namespace
