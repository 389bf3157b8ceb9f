// Experiments and calibration campaigns through the service (issue 7): dem-server and dem-workers as
// real processes on loopback, called over real gRPC. The campaign is checked against the same
// campaign run in-process (tests/calibration_support.hpp): jobs are bit-identical in both, so the
// service must propose the same candidates and reach the same result, also across a server SIGKILL.
#include <grpcpp/grpcpp.h>

#include <algorithm>
#include <cmath>
#include <tuple>
#include <map>

#include "calibration_support.hpp"
#include "convert.hpp"
#include "dem/early_stop.hpp"
#include "dem/triaxial_analysis.hpp"
#include "dem/v1/dem.grpc.pb.h"
#include "service_fixture.hpp"

namespace {

using namespace service_test;
namespace v1 = dem::v1;

/// A drained test: a hyperbolic q(eps1) with a peak and softening to a plateau, contraction then
/// dilation (eps_v dilation positive), sigma3 20 kPa, 4% axial strain.
v1::Experiment analytic_experiment(const std::string& name, int points = 201) {
  v1::Experiment e;
  e.set_name(name);
  e.set_sigma3_pa(20e3);
  e.set_rd(0.5);
  e.set_source("analytic");
  for (int i = 0; i < points; ++i) {
    const double eps = 0.04 * i / (points - 1);
    const double q_peak = 22e3 * eps / (0.004 + eps);
    const double q = q_peak * (1.0 - 0.15 * eps / 0.04);
    v1::ExperimentPoint* p = e.add_points();
    p->set_eps1(eps);
    p->set_q_pa(q);
    p->set_eps_v(-0.4 * eps + 12.0 * eps * eps);
  }
  return e;
}

/// The candidates' base (the campaign takes RD, sigma3 and, with final_strain 0, the final strain from
/// the experiment); starting at ang 0.6.
dem::JobSpec campaign_base() {
  dem::JobSpec b = dem::test::small_campaign_base();
  b.sample.angularity = 0.6;
  b.triaxial.final_strain = 0.0;
  return b;
}

/// Settings of a campaign that searches phi_mu only (step (d)): ang, alpha and E_c fixed at the
/// base's values; a budget of 4 jobs, 2 candidates per round.
void search_phi_mu_only(v1::CalibrationSettings& s, const dem::JobSpec& base) {
  s.set_budget(4);
  s.set_candidates_per_round(2);
  const auto fix = [](v1::SearchRange* r, double v) {
    r->set_min(v);
    r->set_max(v);
  };
  fix(s.mutable_angularity(), base.sample.angularity);
  fix(s.mutable_stiffness_ratio(), base.material.stiffness_ratio);
  fix(s.mutable_contact_modulus_pa(), base.material.contact_modulus);
}

class CampaignServiceTest : public ServiceTest {
 protected:
  std::unique_ptr<v1::JobService::Stub> stub() {
    return v1::JobService::NewStub(grpc::CreateChannel(address_, grpc::InsecureChannelCredentials()));
  }
  static std::unique_ptr<grpc::ClientContext> context(std::chrono::seconds timeout = 30s) {
    auto c = std::make_unique<grpc::ClientContext>();
    c->set_deadline(std::chrono::system_clock::now() + timeout);
    return c;
  }
  v1::Campaign get_campaign(std::int64_t id) {
    v1::GetCampaignRequest req;
    req.set_id(id);
    v1::Campaign c;
    const grpc::Status s = stub()->GetCampaign(context().get(), req, &c);
    if (!s.ok()) throw std::runtime_error("GetCampaign: " + s.error_message());
    return c;
  }
  /// The campaign once it has ended; throws after `timeout` with it still running.
  v1::Campaign wait_for_end(std::int64_t id, std::chrono::seconds timeout = 600s) {
    v1::Campaign c;
    if (!poll_until(
            [&] {
              c = get_campaign(id);
              return c.state() != v1::CAMPAIGN_STATE_RUNNING;
            },
            timeout))
      throw std::runtime_error("campaign still running after " + std::to_string(timeout.count()) + " s: " +
                               c.DebugString());
    return c;
  }
};

TEST_F(CampaignServiceTest, ImportsAnExperimentWithItsMacroParametersAndRefusesBadOnes) {
  start_server();
  const v1::Experiment e = analytic_experiment("ticino-like.rd50");
  v1::ImportExperimentRequest req;
  *req.mutable_experiment() = e;
  v1::Experiment stored;
  ASSERT_TRUE(stub()->ImportExperiment(context().get(), req, &stored).ok());
  // The same definitions as for simulations: analyse_triaxial on sigma1 = q + sigma3.
  dem::TriaxialCurve curve;
  for (const auto& p : e.points()) {
    curve.eps1.push_back(p.eps1());
    curve.eps_v.push_back(p.eps_v());
    curve.sigma1.push_back(p.q_pa() + e.sigma3_pa());
    curve.sigma3.push_back(e.sigma3_pa());
  }
  const dem::MacroParameters m = dem::analyse_triaxial(curve);
  EXPECT_DOUBLE_EQ(stored.macro().e0_pa(), m.E0);
  EXPECT_DOUBLE_EQ(stored.macro().nu0(), m.nu0);
  EXPECT_DOUBLE_EQ(stored.macro().phi_peak_deg(), m.phi_peak_deg);
  EXPECT_DOUBLE_EQ(stored.macro().phi_c_deg(), m.phi_c_deg);
  EXPECT_DOUBLE_EQ(stored.macro().psi_deg(), m.psi_deg);
  // Hand check of E0: q ~ 22e3 eps / 0.004 at the start -> 5.5 MPa (the fit's curvature: within 5%).
  EXPECT_NEAR(stored.macro().e0_pa(), 22e3 / 0.004, 0.05 * 22e3 / 0.004);

  v1::Experiment again;
  grpc::Status s = stub()->ImportExperiment(context().get(), req, &again);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::ALREADY_EXISTS) << s.error_message();

  v1::ImportExperimentRequest bad;
  *bad.mutable_experiment() = analytic_experiment("too-short", 4);
  s = stub()->ImportExperiment(context().get(), bad, &again);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("experiment.points"), std::string::npos) << s.error_message();
  *bad.mutable_experiment() = analytic_experiment("bad/name");
  s = stub()->ImportExperiment(context().get(), bad, &again);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("experiment.name"), std::string::npos) << s.error_message();

  v1::ListExperimentsResponse list;
  ASSERT_TRUE(stub()->ListExperiments(context().get(), {}, &list).ok());
  ASSERT_EQ(list.experiments_size(), 1);
  EXPECT_EQ(list.experiments(0).name(), "ticino-like.rd50");
  EXPECT_EQ(list.experiments(0).points_size(), 0) << "listings leave the points out";

  // A campaign on an unknown experiment, or with bad settings, is refused and nothing is stored.
  v1::StartCampaignRequest start;
  start.mutable_spec()->set_experiment("nope");
  *start.mutable_spec()->mutable_base() = dem::wire::to_proto(campaign_base());
  v1::Campaign c;
  s = stub()->StartCampaign(context().get(), start, &c);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND) << s.error_message();
  start.mutable_spec()->set_experiment("ticino-like.rd50");
  start.mutable_spec()->mutable_settings()->set_budget(5000);
  s = stub()->StartCampaign(context().get(), start, &c);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("budget = 5000"), std::string::npos) << s.error_message();
  v1::ListCampaignsResponse campaigns;
  ASSERT_TRUE(stub()->ListCampaigns(context().get(), {}, &campaigns).ok());
  EXPECT_EQ(campaigns.campaigns_size(), 0);
}

TEST_F(CampaignServiceTest, ACampaignInterruptedByAServerRestartFinishesWithTheSameResult) {
  const int port = closed_port();
  start_server(port);
  v1::ImportExperimentRequest req;
  *req.mutable_experiment() = analytic_experiment("restart");
  v1::Experiment experiment;
  ASSERT_TRUE(stub()->ImportExperiment(context().get(), req, &experiment).ok());

  v1::StartCampaignRequest start;
  start.mutable_spec()->set_experiment("restart");
  *start.mutable_spec()->mutable_base() = dem::wire::to_proto(campaign_base());
  start.mutable_spec()->mutable_settings()->set_budget(6);
  start.mutable_spec()->mutable_settings()->set_candidates_per_round(2);
  v1::Campaign c;
  const grpc::Status s = stub()->StartCampaign(context().get(), start, &c);
  ASSERT_TRUE(s.ok()) << s.error_message();
  ASSERT_EQ(c.state(), v1::CAMPAIGN_STATE_RUNNING);
  EXPECT_EQ(c.spec().base().rd(), 0.5);
  EXPECT_EQ(c.spec().base().sigma3_pa(), 20e3);
  EXPECT_DOUBLE_EQ(c.spec().base().triaxial().final_strain(), 0.04) << "from the experiment's last point";
  EXPECT_EQ(c.spec().settings().tolerance_nu0(), 0.02) << "defaults made explicit";
  start_workers(2);

  // Kill the server once the second round is in, mid-round.
  ASSERT_TRUE(poll_until([&] { return get_campaign(c.id()).rounds() >= 2; }, 300s)) << "no second round";
  server_.kill_and_reap();
  start_server(port);
  const v1::Campaign done = wait_for_end(c.id());
  ASSERT_EQ(done.state(), v1::CAMPAIGN_STATE_SUCCEEDED) << done.message();
  EXPECT_NE(done.message().find("budget of 6 jobs"), std::string::npos) << done.message();
  EXPECT_EQ(done.candidates_size(), 6);

  // The same campaign in-process (the worker's jobs run on 1 thread, these on 2: same numbers).
  dem::JobSpec base = dem::wire::from_proto(done.spec().base(), 2);
  const dem::test::InProcessCampaign ref = dem::test::run_campaign_in_process(
      dem::wire::from_proto(done.spec().settings()),
      dem::calibration::targets_from(dem::wire::from_proto(experiment.macro())), base);
  ASSERT_EQ(static_cast<int>(ref.history.size()), done.candidates_size());
  for (int i = 0; i < done.candidates_size(); ++i) {
    const v1::CampaignCandidate& got = done.candidates(i);
    const dem::calibration::Evaluation& want = ref.history[i];
    EXPECT_EQ(dem::wire::from_proto(got.params()), want.params) << "candidate " << i;
    EXPECT_EQ(got.job_state(), v1::JOB_STATE_SUCCEEDED) << got.error();
    EXPECT_EQ(got.macro().e0_pa(), want.macro.E0) << "candidate " << i;
    EXPECT_EQ(got.macro().phi_c_deg(), want.macro.phi_c_deg) << "candidate " << i;
    EXPECT_EQ(got.macro().nu0(), want.macro.nu0) << "candidate " << i;
  }
  EXPECT_EQ(dem::wire::from_proto(done.best()), ref.plan.best);
  EXPECT_EQ(done.steps_size(), static_cast<int>(ref.plan.steps.size()));
}

// Issue 21 part 5, early stop on the DEM through the service: steps (a)-(c) fixed at the start, step
// (d) from phi_mu 40 against an experiment whose phi_peak is about 17.5 deg, so every candidate's
// streamed curve passes target + tolerance within the first fraction of a percent of its 20 %: the
// driver cancels each one and records it. The bounds must be exactly those the rule finds on the
// whole curve of the same job run in-process (the verdict does not depend on when the driver
// looked), and demctl campaign show counts them.
TEST_F(CampaignServiceTest, StepDCandidatesAreStoppedEarlyCancelledAndCounted) {
  start_server(0);
  v1::ImportExperimentRequest req;
  *req.mutable_experiment() = analytic_experiment("early");
  v1::Experiment experiment;
  ASSERT_TRUE(stub()->ImportExperiment(context().get(), req, &experiment).ok());

  dem::JobSpec base = campaign_base();
  base.material.friction_deg = 40.0;
  // To 20 % (past the experiment's 4 %): runs long enough after the stop for the driver to cancel
  // them while they run (not asserted: that is timing; the verdicts are the same either way).
  base.triaxial.final_strain = 0.2;
  v1::StartCampaignRequest start;
  start.mutable_spec()->set_experiment("early");
  *start.mutable_spec()->mutable_base() = dem::wire::to_proto(base);
  search_phi_mu_only(*start.mutable_spec()->mutable_settings(), base);
  v1::Campaign c;
  const grpc::Status st = stub()->StartCampaign(context().get(), start, &c);
  ASSERT_TRUE(st.ok()) << st.error_message();
  EXPECT_TRUE(c.spec().settings().has_early_stop() && c.spec().settings().early_stop()) << "on by default";
  start_workers(2);
  ASSERT_EQ(wait_for_end(c.id()).state(), v1::CAMPAIGN_STATE_SUCCEEDED);
  // The campaign ends without waiting for the stopped jobs to acknowledge their cancel; they do so at
  // their next report.
  v1::Campaign done;
  ASSERT_TRUE(poll_until(
      [&] {
        done = get_campaign(c.id());
        for (const v1::CampaignCandidate& k : done.candidates())
          if (k.job_state() == v1::JOB_STATE_RUNNING || k.job_state() == v1::JOB_STATE_QUEUED) return false;
        return true;
      },
      120s))
      << done.DebugString();
  ASSERT_EQ(done.candidates_size(), 4);
  EXPECT_EQ(done.early_stops(), 4);
  EXPECT_EQ(done.failed_candidates(), 0);
  int cancelled = 0;
  for (const v1::CampaignCandidate& k : done.candidates()) {
    ASSERT_TRUE(k.has_early_stop()) << k.DebugString();
    EXPECT_EQ(k.step(), v1::CALIBRATION_STEP_FRICTION);
    EXPECT_GT(k.early_stop().bound(), experiment.macro().phi_peak_deg() + 0.5);
    // Cancelled while it ran, or (a slow driver) ended first: either way judged the same.
    EXPECT_TRUE(k.job_state() == v1::JOB_STATE_CANCELLED || k.job_state() == v1::JOB_STATE_SUCCEEDED) << k.DebugString();
    cancelled += k.job_state() == v1::JOB_STATE_CANCELLED;
  }
  std::printf("early stops: 4 candidates, %d of them cancelled while running\n", cancelled);

  // The same campaign in-process, every job to its end: the same candidates and the same bounds.
  const dem::test::InProcessCampaign ref = dem::test::run_campaign_in_process(
      dem::wire::from_proto(done.spec().settings()),
      dem::calibration::targets_from(dem::wire::from_proto(experiment.macro())), dem::wire::from_proto(done.spec().base(), 2));
  ASSERT_EQ(static_cast<int>(ref.history.size()), done.candidates_size());
  for (int i = 0; i < done.candidates_size(); ++i) {
    EXPECT_EQ(dem::wire::from_proto(done.candidates(i).params()), ref.history[i].params) << i;
    ASSERT_TRUE(ref.history[i].early_stop_bound.has_value()) << i;
    EXPECT_EQ(done.candidates(i).early_stop().bound(), *ref.history[i].early_stop_bound) << i;
  }
  EXPECT_EQ(done.message(), ref.plan.message);

  // demctl shows the counts and marks the candidates.
  const Result table = demctl({"campaign", "show", std::to_string(c.id())});
  ASSERT_EQ(table.code, 0) << table.err;
  EXPECT_NE(table.out.find("4 used, 4 stopped early, 0 failed"), std::string::npos) << table.out;
  EXPECT_NE(table.out.find("early-stopped"), std::string::npos) << table.out;
  EXPECT_NE(table.out.find("phi_peak >= "), std::string::npos) << table.out;
  const Result j = demctl({"campaign", "show", std::to_string(c.id()), "--format", "json"});
  ASSERT_EQ(j.code, 0) << j.err;
  const json view = json::parse(j.out);
  EXPECT_EQ(view["early_stops"], 4);
  EXPECT_EQ(view["failed_candidates"], 0);
  EXPECT_EQ(view["jobs"], 4);
  EXPECT_EQ(view["settings"]["early_stop"], true);
  EXPECT_TRUE(view["candidates"][0]["early_stop"].is_object());
}

// Issue 21 part 6 through the service: a campaign on two experiments (sigma3 20 and 40 kPa, the
// second with its own final strain), 150 elements, a budget of 4 jobs: 2 candidates x 2 experiments.
// It must finish, run each candidate at both experiments' sigma3 and final strain, and show each
// experiment's value per candidate and per step.
TEST_F(CampaignServiceTest, ACampaignOnTwoExperimentsRunsEveryCandidateAtBothAndFinishes) {
  start_server(closed_port());
  for (const auto& [name, sigma3] : {std::pair<std::string, double>{"low", 20e3}, {"high", 40e3}}) {
    v1::ImportExperimentRequest req;
    *req.mutable_experiment() = analytic_experiment(name);
    req.mutable_experiment()->set_sigma3_pa(sigma3);
    if (name == "high")  // ends at 2 %: its own final strain
      for (int i = 0; i < 100; ++i) req.mutable_experiment()->mutable_points()->RemoveLast();
    v1::Experiment e;
    const grpc::Status s = stub()->ImportExperiment(context().get(), req, &e);
    ASSERT_TRUE(s.ok()) << s.error_message();
  }
  v1::StartCampaignRequest start;
  start.mutable_spec()->set_experiment("low");
  start.mutable_spec()->add_more_experiments("high");
  *start.mutable_spec()->mutable_base() = dem::wire::to_proto(campaign_base());
  start.mutable_spec()->mutable_settings()->set_budget(4);
  start.mutable_spec()->mutable_settings()->set_candidates_per_round(2);
  v1::Campaign c;
  const grpc::Status s = stub()->StartCampaign(context().get(), start, &c);
  ASSERT_TRUE(s.ok()) << s.error_message();
  ASSERT_EQ(c.experiments_size(), 2);
  EXPECT_EQ(c.experiments(1).sigma3_pa(), 40e3);
  ASSERT_EQ(c.spec().more_final_strains_size(), 1);
  EXPECT_DOUBLE_EQ(c.spec().more_final_strains(0), 0.04 * 100 / 200);  // "high"'s last eps1
  start_workers(2);
  const v1::Campaign done = wait_for_end(c.id(), 600s);
  ASSERT_EQ(done.state(), v1::CAMPAIGN_STATE_SUCCEEDED) << done.message();
  EXPECT_NE(done.message().find("budget of 4 jobs"), std::string::npos) << done.message();
  ASSERT_EQ(done.candidates_size(), 2);
  EXPECT_EQ(done.jobs(), 4);
  for (const v1::CampaignCandidate& cand : done.candidates()) {
    ASSERT_EQ(cand.replicates_size(), 2);
    ASSERT_EQ(cand.experiments_size(), 2);
    EXPECT_EQ(cand.job_state(), v1::JOB_STATE_SUCCEEDED) << cand.error();
    for (int k = 0; k < 2; ++k) {
      EXPECT_EQ(cand.replicates(k).experiment(), k);
      v1::GetJobRequest jr;
      jr.set_id(cand.replicates(k).job_id());
      v1::Job job;
      ASSERT_TRUE(stub()->GetJob(context().get(), jr, &job).ok());
      EXPECT_EQ(job.spec().sigma3_pa(), k == 0 ? 20e3 : 40e3);
      EXPECT_DOUBLE_EQ(job.spec().triaxial().final_strain(), k == 0 ? 0.04 : 0.02);
      EXPECT_GT(cand.experiments(k).macro().e0_pa(), 0.0);
    }
  }
  ASSERT_GE(done.steps_size(), 1);
  EXPECT_EQ(done.steps(0).experiments_size(), 2);
  EXPECT_EQ(done.steps(0).experiments(1).experiment(), "high");

  // demctl campaign report: each experiment with the best candidate's values and curve there.
  const fs::path out = root_ / "report";
  const Result report = demctl({"campaign", "report", std::to_string(c.id()), "--out", out.string()});
  ASSERT_EQ(report.code, 0) << report.err;
  const json cal = json::parse(read_text(out / "calibrated.json"));
  ASSERT_EQ(cal["experiments"].size(), 2u) << cal.dump(2);
  const v1::CampaignCandidate* best = nullptr;
  for (const v1::CampaignCandidate& cand : done.candidates())
    if (cand.job_id() == done.best_job_id()) best = &cand;
  ASSERT_NE(best, nullptr);
  for (int k = 0; k < 2; ++k) {
    const json& x = cal["experiments"][k];
    EXPECT_EQ(x["name"], k == 0 ? "low" : "high");
    EXPECT_EQ(x["calibrated"]["curve_job_id"], best->replicates(k).job_id());
    EXPECT_DOUBLE_EQ(x["calibrated"]["macro"]["E0_Pa"].get<double>(), best->experiments(k).macro().e0_pa());
  }
  const std::string history = read_text(out / "history.csv");
  EXPECT_EQ(std::count(history.begin(), history.end(), '\n'), 1 + 2 * 2) << history;  // header, 2 x 2 rows
  const std::string curves = read_text(out / "curves.csv");
  EXPECT_NE(curves.find("\nmodel,"), std::string::npos);
  EXPECT_NE(curves.find(",high\n"), std::string::npos);
  EXPECT_NE(curves.find("the best candidate at high"), std::string::npos) << curves.substr(0, 600);
}


// Issue 21 part 6, early stop at several experiments through the service: a step (d) candidate is
// stopped only when at every experiment its replicates decide it. Two campaigns of step (d) alone
// (ang, alpha, E_c fixed), phi_mu from 40 deg, 150 elements, a budget of 4 jobs each (2 candidates x
// 2 experiments), run side by side on two workers:
//  - "both low": the analytic test at sigma3 20 and 40 kPa (phi_peak about 17.5 and 12 deg): every
//    candidate passes target + tolerance at both, so each is stopped, with each experiment's bound;
//  - "one high": the 20 kPa test and a steep one (q ten times higher: phi_peak about 58 deg, which no
//    candidate reaches): the rule decides each candidate at the first but never at the second, so
//    none is stopped and every job runs to its end.
// The verdicts are checked against the rule on each job's stored samples (the same whenever the
// driver looked: no timing in the assertions).
TEST_F(CampaignServiceTest, AStepDCandidateIsStoppedOnlyWhenEveryExperimentDecidesIt) {
  start_server(0);
  std::map<std::string, v1::Experiment> experiments;
  for (const auto& [name, sigma3, scale] :
       {std::tuple<std::string, double, double>{"early-20", 20e3, 1.0}, {"early-40", 40e3, 1.0}, {"steep", 20e3, 10.0}}) {
    v1::ImportExperimentRequest req;
    *req.mutable_experiment() = analytic_experiment(name);
    req.mutable_experiment()->set_sigma3_pa(sigma3);
    for (v1::ExperimentPoint& p : *req.mutable_experiment()->mutable_points()) p.set_q_pa(scale * p.q_pa());
    ASSERT_TRUE(stub()->ImportExperiment(context().get(), req, &experiments[name]).ok()) << name;
  }
  ASSERT_GT(experiments["steep"].macro().phi_peak_deg(), 50.0);
  ASSERT_LT(experiments["early-40"].macro().phi_peak_deg(), 20.0);

  dem::JobSpec base = campaign_base();
  base.material.friction_deg = 40.0;
  const auto start_campaign = [&](const std::string& first, const std::string& second) {
    v1::StartCampaignRequest start;
    start.mutable_spec()->set_experiment(first);
    start.mutable_spec()->add_more_experiments(second);
    *start.mutable_spec()->mutable_base() = dem::wire::to_proto(base);
    search_phi_mu_only(*start.mutable_spec()->mutable_settings(), base);
    v1::Campaign c;
    const grpc::Status st = stub()->StartCampaign(context().get(), start, &c);
    EXPECT_TRUE(st.ok()) << st.error_message();
    return c.id();
  };
  const std::int64_t both_low = start_campaign("early-20", "early-40");
  const std::int64_t one_high = start_campaign("early-20", "steep");
  start_workers(2);
  // Ended, and every job too (a stopped one acknowledges its cancel at its next report).
  const auto settled = [&](std::int64_t id) {
    v1::Campaign done = wait_for_end(id);
    EXPECT_TRUE(poll_until(
        [&] {
          done = get_campaign(id);
          for (const v1::CampaignCandidate& k : done.candidates())
            for (const v1::CampaignReplicate& r : k.replicates())
              if (r.job_state() == v1::JOB_STATE_RUNNING || r.job_state() == v1::JOB_STATE_QUEUED) return false;
          return true;
        },
        120s))
        << done.DebugString();
    return done;
  };
  // The rule (dem/early_stop.hpp) on a replicate's stored samples, against its experiment's targets.
  const auto verdict = [&](const v1::Campaign& c, const v1::CampaignReplicate& r) {
    v1::GetResultsRequest req;
    req.set_id(r.job_id());
    v1::GetResultsResponse res;
    EXPECT_TRUE(stub()->GetResults(context().get(), req, &res).ok());
    std::vector<dem::TriaxialSample> samples;
    for (const v1::Sample& x : res.samples()) samples.push_back(dem::wire::from_proto(x));
    const std::string& name = r.experiment() == 0 ? c.spec().experiment() : c.spec().more_experiments(r.experiment() - 1);
    return dem::calibration::early_stop(dem::calibration::Step::Friction,
                                        dem::calibration::targets_from(dem::wire::from_proto(experiments[name].macro())),
                                        dem::wire::from_proto(c.spec().settings()), dem::curve_of(samples));
  };

  const v1::Campaign low = settled(both_low);
  ASSERT_EQ(low.state(), v1::CAMPAIGN_STATE_SUCCEEDED) << low.message();
  ASSERT_EQ(low.candidates_size(), 2);
  EXPECT_EQ(low.early_stops(), 2);
  EXPECT_EQ(low.jobs(), 4);
  for (const v1::CampaignCandidate& k : low.candidates()) {
    ASSERT_TRUE(k.has_early_stop()) << k.DebugString();
    EXPECT_EQ(k.step(), v1::CALIBRATION_STEP_FRICTION);
    ASSERT_EQ(k.early_stop().experiment_bounds_size(), 2) << k.DebugString();
    EXPECT_EQ(k.early_stop().bound(), k.early_stop().experiment_bounds(0));
    EXPECT_NE(k.early_stop().reason().find("at early-40: "), std::string::npos) << k.early_stop().reason();
    ASSERT_EQ(k.replicates_size(), 2);
    for (const v1::CampaignReplicate& r : k.replicates()) {
      const auto v = verdict(low, r);
      ASSERT_TRUE(v.has_value()) << "replicate at experiment " << r.experiment();
      EXPECT_EQ(v->bound, k.early_stop().experiment_bounds(r.experiment())) << r.experiment();
      const std::string& name = r.experiment() == 0 ? "early-20" : "early-40";
      EXPECT_GT(v->bound, experiments[name].macro().phi_peak_deg() + 0.5);
    }
  }

  const v1::Campaign high = settled(one_high);
  ASSERT_EQ(high.state(), v1::CAMPAIGN_STATE_SUCCEEDED) << high.message();
  ASSERT_EQ(high.candidates_size(), 2);
  EXPECT_EQ(high.early_stops(), 0);
  for (const v1::CampaignCandidate& k : high.candidates()) {
    EXPECT_FALSE(k.has_early_stop()) << k.DebugString();
    EXPECT_EQ(k.job_state(), v1::JOB_STATE_SUCCEEDED) << k.DebugString();
    ASSERT_EQ(k.replicates_size(), 2);
    for (const v1::CampaignReplicate& r : k.replicates()) {
      EXPECT_EQ(r.job_state(), v1::JOB_STATE_SUCCEEDED);  // run to its end, not cancelled
      // At early-20 the rule decides it (alone it would have been stopped); at steep it never does.
      EXPECT_EQ(verdict(high, r).has_value(), r.experiment() == 0) << "replicate at experiment " << r.experiment();
    }
  }
}

}  // namespace
