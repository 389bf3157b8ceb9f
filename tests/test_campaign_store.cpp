// Experiments and campaigns in the store and the campaign driver, in-process (no DEM: a fake worker
// completes each candidate job with macro parameters from an analytic model): rounds are atomic
// and durable, a stale round is refused, cancel reaches the jobs, and the driver run to the end
// gives the planner's own result, also when the store is closed and reopened mid-campaign.
#include <gtest/gtest.h>
#include <sqlite3.h>

#include <cmath>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <numbers>
#include <set>
#include <string>
#include <thread>

#include "bounds_key.hpp"
#include "campaign.hpp"
#include "convert.hpp"
#include "dem/element_template.hpp"
#include "request_error_support.hpp"
#include "store.hpp"
#include "temp_dir.hpp"

namespace dem::server {
namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;

using test_support::TempDir;
using test::request_error_code;
using test::request_error_message;

/// phi_c rises with ang, nu0 falls with alpha, E0 ~ E_c, phi_peak rises with phi_mu (Table 1 signs).
MacroParameters analytic(const calibration::Parameters& p) {
  MacroParameters m;
  m.phi_c_deg = 22.0 + (p.spheres_per_element == 3 ? 4.0 : 0.0) + 7.0 * p.angularity;
  m.nu0 = 0.32 - 0.25 * p.stiffness_ratio;
  m.E0 = 0.02 * p.contact_modulus;
  m.phi_peak_deg = m.phi_c_deg + 0.35 * (p.friction_deg - 15.0);
  return m;
}

calibration::Parameters truth() {
  calibration::Parameters p;
  p.spheres_per_element = 2;
  p.angularity = 0.9;
  p.stiffness_ratio = 0.3;
  p.contact_modulus = 400e6;
  p.friction_deg = 28.0;
  return p;
}

/// An imported experiment whose macro parameters are the analytic model's at truth().
v1::Experiment experiment() {
  v1::Experiment e;
  e.set_name("analytic");
  e.set_sigma3_pa(100e3);
  e.set_rd(0.7);
  for (int i = 0; i < 50; ++i) {
    v1::ExperimentPoint* p = e.add_points();
    p->set_eps1(0.2 * i / 49);
    p->set_q_pa(1e5 * std::min(1.0, p->eps1() * 50));
    p->set_eps_v(0.0);
  }
  *e.mutable_macro() = wire::to_proto(analytic(truth()), 0.0, 0.0);
  return e;
}

v1::CampaignSpec campaign_spec(int budget = 60, int per_round = 3) {
  JobSpec base;
  base.kind = JobKind::Triaxial;
  base.sample.spheres_per_element = 2;
  base.sample.angularity = 0.4;
  base.material.stiffness_ratio = 0.1;
  base.material.contact_modulus = 800e6;
  base.material.friction_deg = 20.0;
  base.rd = 0.7;
  base.sigma3 = 100e3;
  base.triaxial.final_strain = 0.2;
  v1::CampaignSpec s;
  s.set_experiment("analytic");
  *s.mutable_base() = wire::to_proto(base);
  s.mutable_settings()->set_budget(budget);
  s.mutable_settings()->set_candidates_per_round(per_round);
  return s;
}

/// campaign_spec() starting at phi_mu 40: phi_peak 37.5 against the analytic target 32.85, so step
/// (d) runs candidates above target + tolerance (early stop).
v1::CampaignSpec high_friction_spec() {
  v1::CampaignSpec s = campaign_spec();
  s.mutable_base()->mutable_material()->set_friction_deg(40.0);
  return s;
}

/// A step (a) round by hand: `n` candidates at truth() but ang 0.3, 0.5, 0.7, ... on `spec`'s base.
std::vector<CampaignRoundEntry> angularity_round(const v1::CampaignSpec& spec, int n) {
  std::vector<CampaignRoundEntry> round(n);
  for (int i = 0; i < n; ++i) {
    round[i].step = v1::CALIBRATION_STEP_ANGULARITY;
    calibration::Parameters p = truth();
    p.angularity = 0.3 + 0.2 * i;
    round[i].params = wire::to_proto(p);
    round[i].spec = wire::to_proto(calibration::candidate_spec(wire::from_proto(spec.base()), p));
  }
  return round;
}

class CampaignStoreTest : public ::testing::Test {
 protected:
  Store& open(std::int64_t max_unfinished = SubmissionLimits{}.max_unfinished_per_owner) {
    driver.reset();
    store.reset();
    StoreOptions o;
    o.limits.max_unfinished_per_owner = max_unfinished;
    o.log = [](const std::string&) {};
    store = std::make_unique<Store>(dir.file("jobs.db"), o);
    return *store;
  }
  /// A fake worker: leases every queued job and completes it (bounds jobs with bounds, preparation
  /// jobs with a stand-in prepared sample, triaxial jobs with the analytic macro parameters of their spec). Returns how many it ran.
  int run_queued_jobs() {
    int n = 0;
    while (auto g = store->lease("fake")) {
      complete_job(*g);
      ++n;
    }
    return n;
  }
  /// Completes one leased job as run_queued_jobs does.
  void complete_job(const LeaseGrant& g) {
    v1::CompleteRequest c;
    c.set_lease_id(g.lease_id);
    c.set_job_id(g.job.id());
    c.set_result_json("{}");
    v1::PorosityBounds b;
    b.set_n_min(0.40);
    b.set_n_max(0.50);
    *c.mutable_bounds() = b;
    if (g.job.spec().kind() == v1::JOB_KIND_PREPARATION)  // the server refuses Complete without it
      store->put_prepared_sample(g.job.id(), g.lease_id, "prepared sample");
    if (g.job.spec().kind() == v1::JOB_KIND_TRIAXIAL) {
      const JobSpec spec = wire::from_proto(g.job.spec());
      const MacroParameters m = macro_of ? macro_of(spec) : analytic(calibration::parameters_of(spec));
      *c.mutable_macro() = wire::to_proto(m, 0.0, 0.0);
      if (stream_curves) report_samples(g, curve_samples(m.phi_peak_deg), 0);
    }
    store->complete(c);
  }

  /// The triaxial jobs' macro parameters when set (e.g. seed-dependent noise); else analytic().
  std::function<MacroParameters(const JobSpec&)> macro_of;
  /// When set, the fake worker streams each triaxial job's curve (curve_samples) before it completes.
  bool stream_curves = false;

  /// A drained triaxial curve to eps1 = 20 % in 100 samples whose mobilised angle rises linearly to
  /// `phi_peak_deg` at 2 % and stays: what the early-stop rule reads (phi_peak exactly that).
  static std::vector<v1::Sample> curve_samples(double phi_peak_deg) {
    std::vector<v1::Sample> out;
    for (int k = 0; k < 100; ++k) {
      v1::Sample& w = out.emplace_back();
      w.set_seq(k + 1);
      w.set_step(10 * (k + 1));
      w.set_eps1(0.2 * (k + 1) / 100.0);
      const double phi = phi_peak_deg * std::min(1.0, w.eps1() / 0.02);
      const double sn = std::sin(phi * std::numbers::pi / 180.0);
      w.set_sigma3_pa(100e3);
      w.set_sigma1_pa(100e3 * (1.0 + sn) / (1.0 - sn));
      w.set_q_pa(w.sigma1_pa() - w.sigma3_pa());
      w.set_p_pa((w.sigma1_pa() + 2.0 * w.sigma3_pa()) / 3.0);
      w.set_porosity(0.4);
    }
    return out;
  }
  /// Reports samples [from, samples.size()) of a leased job; returns the reply's cancel.
  bool report_samples(const LeaseGrant& g, const std::vector<v1::Sample>& samples, std::size_t from,
                      std::size_t to = SIZE_MAX) {
    v1::ReportRequest r;
    r.set_lease_id(g.lease_id);
    r.set_job_id(g.job.id());
    for (std::size_t k = from; k < std::min(to, samples.size()); ++k) *r.add_samples() = samples[k];
    return store->report(r).cancel;
  }
  TempDir dir;
  std::unique_ptr<Store> store;
  std::unique_ptr<CampaignDriver> driver;

  /// Hand-cranked driver passes (plan, then run the queued jobs) while campaign `id` runs, at most `passes`.
  void crank(std::int64_t id, int passes) {
    for (int i = 0; i < passes && store->campaign(id).state == v1::CAMPAIGN_STATE_RUNNING; ++i) {
      driver->advance_all();
      run_queued_jobs();
    }
  }
  /// A server restart: the store reopened and a new driver without background passes.
  void restart_driver() {
    open();
    driver = std::make_unique<CampaignDriver>(*store, nullptr, 1h);
  }
  /// The driver cranked by hand, 3 passes, then the server restarted halfway and `passes` more.
  void run_across_a_restart(std::int64_t id, int passes) {
    driver = std::make_unique<CampaignDriver>(*store, nullptr, 1h);  // no background passes
    crank(id, 3);
    ASSERT_EQ(store->campaign(id).state, v1::CAMPAIGN_STATE_RUNNING);
    restart_driver();
    crank(id, passes);
  }
};

TEST_F(CampaignStoreTest, RoundsAreAtomicAStaleRoundIsRefusedAndEverythingSurvivesAReopen) {
  Store& s = open();
  s.import_experiment(experiment(), "alice");
  EXPECT_EQ(s.experiment("analytic").owner(), "alice");
  const v1::CampaignSpec spec = complete_campaign_spec(campaign_spec(), s.experiment("analytic"), s.limits());
  const CampaignRecord r = s.create_campaign(spec, "alice");
  EXPECT_EQ(r.state, v1::CAMPAIGN_STATE_RUNNING);
  const std::vector<CampaignRoundEntry> round = angularity_round(spec, 2);
  ASSERT_TRUE(s.add_campaign_round(r.id, 0, round));
  EXPECT_FALSE(s.add_campaign_round(r.id, 0, round)) << "a second driver with the same view does nothing";
  CampaignRecord now = s.campaign(r.id);
  ASSERT_EQ(now.candidates.size(), 2u);
  EXPECT_EQ(now.rounds, 1);
  for (const auto& c : now.candidates) {
    EXPECT_EQ(s.get_job(c.job_id()).sweep(), "campaign-" + std::to_string(r.id));
    EXPECT_EQ(s.get_job(c.job_id()).owner(), "alice");
    EXPECT_EQ(c.job_state(), v1::JOB_STATE_WAITING) << "waits for its porosity bounds";
  }
  // A round with one bad spec stores nothing of it.
  std::vector<CampaignRoundEntry> bad = round;
  bad[1].spec.mutable_sample()->set_elements(-1);
  EXPECT_THROW(s.add_campaign_round(r.id, 2, bad), RequestError);
  EXPECT_EQ(s.campaign(r.id).candidates.size(), 2u);
  const std::int64_t jobs_before = s.job_count();

  open();  // reopen: the same campaign, candidates, jobs
  now = store->campaign(r.id);
  EXPECT_EQ(now.candidates.size(), 2u);
  EXPECT_EQ(store->job_count(), jobs_before);
  EXPECT_EQ(wire::from_proto(now.candidates[1].params()).angularity, 0.5);
  EXPECT_EQ(store->running_campaigns(), std::vector<std::int64_t>{r.id});

  // Owners: bob (submit) may neither cancel alice's campaign nor add jobs to its sweep; nothing changes.
  const Caller bob = Caller::owner_only("bob");
  EXPECT_EQ(request_error_message([&] { store->cancel_campaign(r.id, bob); }),
            "campaign " + std::to_string(r.id) +
                " belongs to token 'alice': token 'bob' may act only on what it owns (an admin token acts on everything)");
  EXPECT_EQ(request_error_code([&] { store->submit(round[0].spec, "campaign-" + std::to_string(r.id), bob); }),
            RequestError::Code::PermissionDenied);
  EXPECT_EQ(store->job_count(), jobs_before);
  EXPECT_EQ(store->campaign(r.id).state, v1::CAMPAIGN_STATE_RUNNING);
  // The sweep name rule has one home: campaign_sweep and its inverse.
  EXPECT_EQ(campaign_of_sweep(campaign_sweep(r.id)), std::optional<std::int64_t>(r.id));
  for (const char* other : {"campaign-", "campaign-07", "campaign-7x", "campaigns-7", "x-campaign-7",
                            "campaign-99999999999999999999"})
    EXPECT_FALSE(campaign_of_sweep(other).has_value()) << other;

  // Cancel (alice herself): the campaign ends and its unfinished jobs are cancelled; a second cancel
  // is refused.
  const CampaignRecord cancelled = store->cancel_campaign(r.id, Caller::owner_only("alice"));
  EXPECT_EQ(cancelled.state, v1::CAMPAIGN_STATE_CANCELLED);
  for (const auto& c : cancelled.candidates) EXPECT_EQ(c.job_state(), v1::JOB_STATE_CANCELLED);
  EXPECT_THROW(store->cancel_campaign(r.id), RequestError);
  EXPECT_FALSE(store->finish_campaign(r.id, v1::CAMPAIGN_STATE_SUCCEEDED, "late"));
  EXPECT_TRUE(store->running_campaigns().empty());
  EXPECT_THROW(store->import_experiment(experiment(), "bob"), RequestError) << "name taken";
}

// Issue 21: cancelling a campaign also cancels the bounds and preparation jobs the server made for
// its candidates alone; one a user submitted, or one another unfinished job waits for, stays.
TEST_F(CampaignStoreTest, CancellingACampaignCancelsTheDependenciesOnlyItNeeds) {
  Store& s = open();
  s.import_experiment(experiment(), "alice");
  const v1::CampaignSpec spec = complete_campaign_spec(campaign_spec(), s.experiment("analytic"), s.limits());
  const CampaignRecord r = s.create_campaign(spec, "alice");
  const std::vector<CampaignRoundEntry> round = angularity_round(spec, 3);
  // Alice's own porosity-bounds job for candidate 0's material: the campaign's candidate waits for it.
  const std::int64_t user_bounds = s.submit(bounds_job_spec(round[0].spec), "", Caller::owner_only("alice")).id();
  ASSERT_TRUE(s.add_campaign_round(r.id, 0, round));
  const CampaignRecord now = s.campaign(r.id);
  ASSERT_EQ(now.candidates.size(), 3u);
  const auto dep = [&](std::int64_t job) { return s.get_job(job).depends_on(); };
  const std::int64_t prep0 = dep(now.candidates[0].job_id()), prep1 = dep(now.candidates[1].job_id()),
                     prep2 = dep(now.candidates[2].job_id());
  ASSERT_GT(prep0, 0);
  EXPECT_EQ(dep(prep0), user_bounds);
  const std::int64_t bounds1 = dep(prep1), bounds2 = dep(prep2);
  ASSERT_GT(bounds1, 0);
  // Another job of alice's (another sigma3) shares candidate 1's prepared sample.
  v1::JobSpec other = round[1].spec;
  other.set_sigma3_pa(2 * other.sigma3_pa());
  const v1::Job sharer = s.submit(other, "", Caller::owner_only("alice"));
  EXPECT_EQ(sharer.depends_on(), prep1);

  s.cancel_campaign(r.id, Caller::owner_only("alice"));
  const auto state = [&](std::int64_t job) { return s.get_job(job).state(); };
  for (const auto& c : now.candidates) EXPECT_EQ(state(c.job_id()), v1::JOB_STATE_CANCELLED);
  EXPECT_EQ(state(prep0), v1::JOB_STATE_CANCELLED) << "made for candidate 0 alone";
  EXPECT_EQ(state(user_bounds), v1::JOB_STATE_QUEUED) << "alice submitted it herself";
  EXPECT_EQ(state(prep1), v1::JOB_STATE_WAITING) << "alice's other job waits for it";
  EXPECT_EQ(state(bounds1), v1::JOB_STATE_QUEUED);
  EXPECT_EQ(state(prep2), v1::JOB_STATE_CANCELLED);
  EXPECT_EQ(state(bounds2), v1::JOB_STATE_CANCELLED);
  EXPECT_EQ(state(sharer.id()), v1::JOB_STATE_WAITING);
  EXPECT_NE(s.get_job(prep2).error().find("no longer needed: campaign " + std::to_string(r.id) + " cancelled"),
            std::string::npos) << s.get_job(prep2).error();
}

TEST_F(CampaignStoreTest, TheDriverRunsTheCampaignToThePlannersResultAcrossAReopen) {
  Store& s = open();
  s.import_experiment(experiment(), "");
  const v1::Experiment e = s.experiment("analytic");
  const v1::CampaignSpec spec = complete_campaign_spec(campaign_spec(), e, s.limits());
  const std::int64_t id = s.create_campaign(spec, "").id;

  // The planner alone, on the analytic model: the reference.
  std::vector<calibration::Evaluation> h;
  calibration::Plan ref;
  for (;;) {
    ref = calibration::plan(wire::from_proto(spec.settings()), calibration::targets_from(wire::from_proto(e.macro())),
                            calibration::parameters_of(wire::from_proto(spec.base())), h);
    if (ref.done) break;
    for (const auto& c : ref.candidates) {
      calibration::Evaluation ev;
      ev.step = ref.step;
      ev.params = c;
      ev.ok = true;
      ev.macro = analytic(c);
      h.push_back(ev);
    }
  }

  // The driver, by hand-cranked passes; the store reopened (a server restart) halfway.
  ASSERT_NO_FATAL_FAILURE(run_across_a_restart(id, 200));
  const CampaignRecord r = store->campaign(id);
  ASSERT_EQ(r.state, v1::CAMPAIGN_STATE_SUCCEEDED) << r.message;
  EXPECT_EQ(r.message, ref.message);
  ASSERT_EQ(r.candidates.size(), h.size());
  for (std::size_t i = 0; i < h.size(); ++i) EXPECT_EQ(wire::from_proto(r.candidates[i].params()), h[i].params) << i;
  const v1::Campaign view = campaign_state(r, e).view;
  EXPECT_EQ(wire::from_proto(view.best()), ref.best);
  ASSERT_EQ(view.steps_size(), 4);
  for (const auto& o : view.steps()) EXPECT_EQ(o.status(), "converged") << o.note();
  // Step (c) candidates reused step (b)'s porosity bounds: they were queued without a bounds job.
  for (const auto& c : r.candidates) {
    if (c.step() != v1::CALIBRATION_STEP_CONTACT_MODULUS) continue;
    const v1::Job job = store->get_job(c.job_id());
    EXPECT_EQ(job.depends_on(), 0);
    EXPECT_TRUE(job.spec().has_bounds());
  }
}

// Issue 21, robust rounds: a round the owner's unfinished-jobs quota refuses waits (the campaign runs
// on, saying why) and is submitted once the owner's other jobs have ended; a round that cannot fit
// even with no other job of the owner left fails the campaign, saying so.
TEST_F(CampaignStoreTest, ARoundTheQuotaRefusesWaitsForRoomAndOneThatNeverFitsFails) {
  // Each candidate is a triaxial job plus its preparation and bounds jobs (3 unfinished); the quota
  // is checked before each candidate: 4 lets a 2-candidate round in from 0 or 3 unfinished jobs.
  Store& s = open(4);
  s.import_experiment(experiment(), "");
  const v1::CampaignSpec spec = complete_campaign_spec(campaign_spec(4, 2), s.experiment("analytic"), s.limits());
  v1::JobSpec other = bounds_job_spec(spec.base());
  for (int i = 0; i < 3; ++i) {
    other.mutable_sample()->set_seed(100 + i);  // three distinct jobs of the same owner
    s.submit(other, "", {});
  }
  const std::int64_t id = s.create_campaign(spec, "").id;
  driver = std::make_unique<CampaignDriver>(*store, nullptr, 1h);  // hand-cranked
  driver->advance_all();
  driver->advance_all();  // again: still waiting, the message written once
  CampaignRecord r = store->campaign(id);
  ASSERT_EQ(r.state, v1::CAMPAIGN_STATE_RUNNING) << r.message;
  EXPECT_TRUE(r.candidates.empty());
  EXPECT_NE(r.message.find("round 1 waits for room: unfinished jobs of this server = 6"), std::string::npos) << r.message;
  EXPECT_NE(campaign_state(r, s.experiment("analytic")).view.message().find("waits for room"), std::string::npos);

  run_queued_jobs();  // the other three end
  for (int i = 0; i < 20 && store->campaign(id).state == v1::CAMPAIGN_STATE_RUNNING; ++i) {
    driver->advance_all();
    run_queued_jobs();
  }
  r = store->campaign(id);
  EXPECT_EQ(r.state, v1::CAMPAIGN_STATE_SUCCEEDED) << r.message;
  EXPECT_EQ(r.candidates.size(), 4u);
  EXPECT_NE(r.message.find("budget of 4 jobs"), std::string::npos) << r.message;

  // A quota of 2 takes one candidate (3 jobs) and never a second: final, whoever waits. (Another
  // seed: the first campaign's bounds and samples, cached, would spare it jobs.)
  Store& t = open(2);
  v1::CampaignSpec fresh = spec;
  fresh.mutable_base()->mutable_sample()->set_seed(77);
  const std::int64_t tight = t.create_campaign(fresh, "").id;
  driver = std::make_unique<CampaignDriver>(*store, nullptr, 1h);
  driver->advance_all();
  r = store->campaign(tight);
  EXPECT_EQ(r.state, v1::CAMPAIGN_STATE_FAILED);
  EXPECT_NE(r.message.find("round 1 could not be submitted: unfinished jobs of this server = 3"), std::string::npos)
      << r.message;
  EXPECT_TRUE(r.candidates.empty());
}

TEST_F(CampaignStoreTest, TheDriverThreadWakesOnJobChanges) {
  Store& s = open();
  s.import_experiment(experiment(), "");
  const v1::CampaignSpec spec = complete_campaign_spec(campaign_spec(4, 2), s.experiment("analytic"), s.limits());
  const std::int64_t id = s.create_campaign(spec, "").id;
  driver = std::make_unique<CampaignDriver>(*store, nullptr, 50ms);
  const auto deadline = std::chrono::steady_clock::now() + 30s;
  while (store->campaign(id).state == v1::CAMPAIGN_STATE_RUNNING && std::chrono::steady_clock::now() < deadline) {
    run_queued_jobs();
    std::this_thread::sleep_for(10ms);
  }
  const CampaignRecord r = store->campaign(id);
  EXPECT_EQ(r.state, v1::CAMPAIGN_STATE_SUCCEEDED) << r.message;
  EXPECT_EQ(r.candidates.size(), 4u);
  EXPECT_NE(r.message.find("budget of 4 jobs"), std::string::npos) << r.message;
}

TEST(CampaignSpecCheck, BadExperimentsAndCampaignsNameTheField) {
  const auto message = [](const auto& f) {
    try {
      f();
    } catch (const RequestError& e) {
      EXPECT_EQ(e.code(), RequestError::Code::InvalidArgument);
      return std::string(e.what());
    }
    return std::string("no error");
  };
  v1::Experiment e = experiment();
  e.set_sigma3_pa(-5);
  EXPECT_NE(message([&] { prepare_experiment(e); }).find("experiment.sigma3_pa = -5"), std::string::npos);
  e = experiment();
  e.set_rd(1.5);
  EXPECT_NE(message([&] { prepare_experiment(e); }).find("experiment.rd = 1.5"), std::string::npos);
  e = experiment();
  e.mutable_points(3)->set_eps1(std::nan(""));
  EXPECT_NE(message([&] { prepare_experiment(e); }).find("experiment.points[3]"), std::string::npos);
  // Issue 23: strain running backwards, or no deviator at all, is no compression test to calibrate on.
  e = experiment();
  for (int i = 0; i < e.points_size(); ++i) e.mutable_points(i)->set_eps1(0.2 - 0.2 * i / 49);
  EXPECT_NE(message([&] { prepare_experiment(e); })
                .find("experiment.points: points[0].eps1 = 0.2, the first: allowed 0 <= eps1 < 0.01"),
            std::string::npos)
      << message([&] { prepare_experiment(e); });
  e = experiment();
  for (int i = 0; i < e.points_size(); ++i) e.mutable_points(i)->set_eps1(0.001 * (49 - i) / 49);
  EXPECT_NE(message([&] { prepare_experiment(e); })
                .find("experiment.points: points[49].eps1 = 0, the last: allowed > 0.001 of points[0]"),
            std::string::npos)
      << message([&] { prepare_experiment(e); });
  e = experiment();
  for (int i = 0; i < e.points_size(); ++i) e.mutable_points(i)->set_q_pa(0.0);
  EXPECT_EQ(message([&] { prepare_experiment(e); }),
            "experiment.points: q: <= 0 at every point: allowed a positive peak (a compression test)");
  // Text from outside (issue 23, found by fuzz_experiment): a name is echoed escaped and bounded, a
  // source with control characters or of 2 kB is refused with its size, never its bytes.
  e = experiment();
  e.set_name("tici\x1b]0;x\x07" + std::string(300, 'n'));
  const std::string name_refusal = message([&] { prepare_experiment(e); });
  EXPECT_EQ(name_refusal.find('\x1b'), std::string::npos) << name_refusal;
  EXPECT_NE(name_refusal.find("experiment.name = \"tici?]0;x?nnn"), std::string::npos) << name_refusal;
  EXPECT_NE(name_refusal.find("... (310 bytes): allowed 1..100 characters"), std::string::npos) << name_refusal;
  e = experiment();
  e.set_source("lab.csv\n\x1b[2J");
  EXPECT_EQ(message([&] { prepare_experiment(e); }),
            "experiment.source = 12 bytes with control characters: allowed at most 1000 bytes without control "
            "characters");
  e.set_source(std::string(2000, 's'));
  EXPECT_NE(message([&] { prepare_experiment(e); }).find("experiment.source = 2000 bytes: allowed at most 1000"),
            std::string::npos);
  e.set_source("ticino-73-100.csv");
  EXPECT_NO_THROW(prepare_experiment(e));
  const v1::Experiment ok = experiment();
  EXPECT_NO_THROW(prepare_experiment(ok));
  v1::CampaignSpec c = campaign_spec();
  c.mutable_settings()->set_candidates_per_round(99);
  EXPECT_NE(message([&] { complete_campaign_spec(c, ok, {}); }).find("candidates_per_round = 99"), std::string::npos);
  c = campaign_spec();
  c.mutable_base()->mutable_sample()->set_spheres_per_element(4);
  EXPECT_NE(message([&] { complete_campaign_spec(c, ok, {}); }).find("2 (2R) or 3 (3R)"), std::string::npos);
  c = campaign_spec();
  c.mutable_base()->set_packing("0 0 0 1 0\n");
  EXPECT_NE(message([&] { complete_campaign_spec(c, ok, {}); }).find("campaign.base.packing"), std::string::npos);
  c = campaign_spec();
  c.mutable_settings()->mutable_contact_modulus_pa()->set_min(1e6);
  c.mutable_settings()->mutable_contact_modulus_pa()->set_max(1e20);
  EXPECT_NE(message([&] { complete_campaign_spec(c, ok, {}); }).find("settings.contact_modulus_pa.max"), std::string::npos);
}

// --- Replicates (issue 21, part 1) --------------------------------------------------------------------

/// The analytic model with a replicate's noise: seed - 11 = -1, 0, +1 for the seeds 10, 11, 12 of
/// three replicates (base seed 10), on every macro parameter.
MacroParameters noisy_by_seed(const JobSpec& spec) {
  MacroParameters m = analytic(calibration::parameters_of(spec));
  const double r = static_cast<double>(spec.sample.seed) - 11.0;
  m.phi_c_deg += 0.3 * r;
  m.nu0 += 0.01 * r;
  m.E0 *= 1.0 + 0.02 * r;
  m.phi_peak_deg += 0.4 * r;
  return m;
}

v1::CampaignSpec replicated_spec(int replicates, int budget, int per_round = 2) {
  v1::CampaignSpec spec = campaign_spec(budget, per_round);
  spec.mutable_base()->mutable_sample()->set_seed(10);
  spec.mutable_settings()->set_replicates(replicates);
  return spec;
}

// A round's replicates are jobs of the campaign's sweep, stored with the round in one transaction
// (a bad replicate spec stores nothing), seeds base + r, found again after a reopen, counted as
// jobs, and cancelled with the campaign.
TEST_F(CampaignStoreTest, ReplicatesAreStoredWithTheirRoundAndCancelledWithTheCampaign) {
  Store& s = open();
  s.import_experiment(experiment(), "alice");
  const v1::CampaignSpec spec = complete_campaign_spec(replicated_spec(3, 60), s.experiment("analytic"), s.limits());
  EXPECT_EQ(spec.settings().replicates(), 3);
  const std::int64_t id = s.create_campaign(spec, "alice").id;
  driver = std::make_unique<CampaignDriver>(*store, nullptr, 1h);  // hand-cranked
  const std::int64_t jobs_before = s.job_count();
  driver->advance_all();
  CampaignRecord r = store->campaign(id);
  ASSERT_EQ(r.candidates.size(), 2u) << r.message;
  std::set<std::int64_t> jobs;
  for (const auto& c : r.candidates) {
    ASSERT_EQ(c.replicates_size(), 3);
    EXPECT_EQ(c.job_id(), c.replicates(0).job_id());
    for (int k = 0; k < 3; ++k) {
      const v1::CampaignReplicate& rep = c.replicates(k);
      EXPECT_EQ(rep.replicate(), k);
      EXPECT_EQ(rep.seed(), 10u + k);
      const v1::Job job = store->get_job(rep.job_id());
      EXPECT_EQ(job.spec().sample().seed(), 10u + k);
      EXPECT_EQ(job.sweep(), campaign_sweep(id));
      EXPECT_EQ(calibration::parameters_of(wire::from_proto(job.spec())), wire::from_proto(c.params()));
      jobs.insert(rep.job_id());
    }
    EXPECT_FALSE(is_terminal(c.job_state()));
  }
  EXPECT_EQ(jobs.size(), 6u);
  EXPECT_EQ(campaign_state(r, s.experiment("analytic")).view.jobs(), 6);
  // Each replicate has its own sample (seed): its own preparation and bounds jobs.
  EXPECT_EQ(store->job_count() - jobs_before, 6 * 3);

  // A round whose replicate spec is bad stores nothing of it.
  std::vector<CampaignRoundEntry> bad = angularity_round(spec, 1);
  bad[0].replicates.push_back(bad[0].spec);
  bad[0].replicates.back().mutable_sample()->set_elements(-1);
  const std::int64_t jobs_now = store->job_count();
  EXPECT_THROW(store->add_campaign_round(id, 2, bad), RequestError);
  EXPECT_EQ(store->job_count(), jobs_now);
  EXPECT_EQ(store->campaign(id).candidates.size(), 2u);

  open();  // a restart: the same replicates
  r = store->campaign(id);
  ASSERT_EQ(r.candidates.size(), 2u);
  for (const auto& c : r.candidates) ASSERT_EQ(c.replicates_size(), 3);
  EXPECT_EQ(r.candidates[1].replicates(2).job_id(), *jobs.rbegin());

  const CampaignRecord cancelled = store->cancel_campaign(id, Caller::owner_only("alice"));
  for (std::int64_t job : jobs) EXPECT_EQ(store->get_job(job).state(), v1::JOB_STATE_CANCELLED) << job;
  for (const auto& c : cancelled.candidates) EXPECT_EQ(c.job_state(), v1::JOB_STATE_CANCELLED);
}

// The driver with three replicates per candidate, restarted halfway: the same candidates and result
// as the planner alone on the same seeded model, each candidate's macro the mean of its replicates
// with their spread, every step with an interval, and the budget counted in jobs.
TEST_F(CampaignStoreTest, TheDriverRunsReplicatesAndReplaysThemAcrossAReopen) {
  macro_of = noisy_by_seed;
  Store& s = open();
  s.import_experiment(experiment(), "");
  const v1::Experiment e = s.experiment("analytic");
  const v1::CampaignSpec spec = complete_campaign_spec(replicated_spec(3, 150, 3), e, s.limits());
  const std::int64_t id = s.create_campaign(spec, "").id;

  // The planner alone: each candidate's three replicates from the same model at seeds 10, 11, 12.
  const calibration::Settings settings = wire::from_proto(spec.settings());
  ASSERT_EQ(settings.replicates, 3);
  const JobSpec base = wire::from_proto(spec.base());
  std::vector<calibration::Evaluation> h;
  calibration::Plan ref;
  for (;;) {
    ref = calibration::plan(settings, calibration::targets_from(wire::from_proto(e.macro())),
                            calibration::parameters_of(base), h);
    if (ref.done) break;
    for (const auto& c : ref.candidates) {
      calibration::Evaluation ev;
      ev.step = ref.step;
      ev.params = c;
      ev.ok = true;
      for (int k = 0; k < 3; ++k) ev.replicates.push_back(noisy_by_seed(calibration::candidate_spec(base, c, k)));
      h.push_back(ev);
    }
  }
  ASSERT_FALSE(ref.failed) << ref.message;

  ASSERT_NO_FATAL_FAILURE(run_across_a_restart(id, 200));
  const CampaignRecord r = store->campaign(id);
  ASSERT_EQ(r.state, v1::CAMPAIGN_STATE_SUCCEEDED) << r.message;
  EXPECT_EQ(r.message, ref.message);
  EXPECT_NE(r.message.find("calibrated in " + std::to_string(3 * h.size()) + " jobs"), std::string::npos) << r.message;
  ASSERT_EQ(r.candidates.size(), h.size());
  for (std::size_t i = 0; i < h.size(); ++i) {
    const v1::CampaignCandidate& c = r.candidates[i];
    EXPECT_EQ(wire::from_proto(c.params()), h[i].params) << i;
    ASSERT_EQ(c.replicates_size(), 3);
    EXPECT_EQ(c.replicates_succeeded(), 3);
    EXPECT_EQ(c.job_state(), v1::JOB_STATE_SUCCEEDED);
    const calibration::ReplicateSummary want = calibration::summarize(h[i].replicates);
    EXPECT_DOUBLE_EQ(c.macro().phi_c_deg(), want.mean.phi_c_deg) << i;
    EXPECT_DOUBLE_EQ(c.macro().e0_pa(), want.mean.E0) << i;
    EXPECT_NEAR(c.macro_sd().phi_c_deg(), 0.3, 1e-9) << i;
  }
  const v1::Campaign view = campaign_state(r, e).view;
  EXPECT_EQ(wire::from_proto(view.best()), ref.best);
  EXPECT_EQ(view.jobs(), static_cast<int>(3 * h.size()));
  ASSERT_EQ(view.steps_size(), 4);
  for (int i = 0; i < 4; ++i) {
    const v1::CampaignStepOutcome& o = view.steps(i);
    EXPECT_EQ(o.status(), "converged") << o.note();
    EXPECT_EQ(o.reached_replicates(), 3);
    EXPECT_GT(o.reached_sd(), 0.0);
    EXPECT_TRUE(o.interval().available()) << o.interval().method();
    EXPECT_DOUBLE_EQ(o.interval().estimate(), ref.steps[i].interval.estimate);
    EXPECT_DOUBLE_EQ(o.interval().low(), ref.steps[i].interval.low);
    EXPECT_DOUBLE_EQ(o.interval().high(), ref.steps[i].interval.high);
    EXPECT_EQ(o.interval().confidence(), 0.95);
  }
  // Step (c) replicate k reused the porosity bounds of step (b)'s best candidate's replicate k.
  for (const auto& c : r.candidates) {
    if (c.step() != v1::CALIBRATION_STEP_CONTACT_MODULUS) continue;
    for (const auto& rep : c.replicates()) {
      const v1::Job job = store->get_job(rep.job_id());
      EXPECT_EQ(job.depends_on(), 0);
      EXPECT_TRUE(job.spec().has_bounds());
    }
  }
}

// Migration 7 -> 8: a version-7 file (no campaign_replicates) keeps its campaign; its candidates
// are one replicate each, and the campaign goes on.
TEST_F(CampaignStoreTest, SchemaSevenMigratesToEightWithOneReplicatePerCandidate) {
  std::int64_t id = 0;
  {
    Store& s = open();
    s.import_experiment(experiment(), "");
    const v1::CampaignSpec spec = complete_campaign_spec(campaign_spec(), s.experiment("analytic"), s.limits());
    id = s.create_campaign(spec, "").id;
    CampaignDriver d(s, nullptr, 1h);
    d.advance_all();  // round 1, as the planner proposes it
    ASSERT_EQ(s.campaign(id).candidates.size(), 3u);
  }
  store.reset();
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(dir.file("jobs.db").c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db, "DROP TABLE campaign_early_stops; DROP TABLE campaign_replicates; ALTER TABLE jobs DROP COLUMN cancel_reason; PRAGMA user_version = 7", nullptr, nullptr, nullptr), SQLITE_OK);
  sqlite3_close(db);
  Store& s = open();
  EXPECT_EQ(s.schema_version(), Store::kSchemaVersion);
  CampaignRecord r = s.campaign(id);
  ASSERT_EQ(r.candidates.size(), 3u);
  for (const auto& c : r.candidates) {
    ASSERT_EQ(c.replicates_size(), 1);
    EXPECT_EQ(c.replicates(0).job_id(), c.job_id());
  }
  driver = std::make_unique<CampaignDriver>(*store, nullptr, 1h);
  for (int i = 0; i < 200 && store->campaign(id).state == v1::CAMPAIGN_STATE_RUNNING; ++i) {
    run_queued_jobs();
    driver->advance_all();
  }
  r = store->campaign(id);
  EXPECT_EQ(r.state, v1::CAMPAIGN_STATE_SUCCEEDED) << r.message;
  const v1::Campaign view = campaign_state(r, s.experiment("analytic")).view;
  for (const auto& o : view.steps()) {
    EXPECT_FALSE(o.interval().available());
    EXPECT_EQ(o.interval().method(), "no interval (1 replicate)");
  }
}

// Issue 21 part 2, the closing check through the service: psi 6 deg with 2R, 11 with 3R, against an
// experiment made by 3R at ang 0.78 (psi 11). 2R reaches phi_c at ang ~1.35, above 3R's crossing
// limit at R_max/R_min = 2 (1.3012): the 3R pass must start at the clamped top, or its first round
// would be refused at submission (a crossable template) and the campaign fail. The store is
// reopened mid-campaign. The same campaign stored before the check (planner_revision 0, as every
// campaign stored before it reads) ends after the 2R steps without a switch, as it would have then.
TEST_F(CampaignStoreTest, TheDriverSwitchesModelOnPsiWithinTheCrossingLimitAndOldCampaignsReplayWithout) {
  const auto psi_model = [](const calibration::Parameters& p) {
    MacroParameters m = analytic(p);
    m.psi_deg = p.spheres_per_element == 3 ? 11.0 : 6.0;
    return m;
  };
  macro_of = [&](const JobSpec& spec) { return psi_model(calibration::parameters_of(spec)); };
  Store& s = open();
  v1::Experiment ex = experiment();
  calibration::Parameters target = truth();
  target.spheres_per_element = 3;
  target.angularity = 0.78;
  *ex.mutable_macro() = wire::to_proto(psi_model(target), 0.0, 0.0);
  s.import_experiment(ex, "");
  const v1::Experiment e = s.experiment("analytic");
  ASSERT_DOUBLE_EQ(e.macro().psi_deg(), 11.0);
  v1::CampaignSpec in = campaign_spec(120, 2);
  in.mutable_base()->mutable_sample()->set_angularity(1.0);
  in.mutable_settings()->set_planner_revision(0);  // what a client sends is not what the server stores
  const v1::CampaignSpec spec = complete_campaign_spec(in, e, s.limits());
  EXPECT_EQ(spec.settings().planner_revision(), calibration::Settings::kRevision);
  EXPECT_EQ(spec.settings().tolerance_psi_deg(), 2.0);
  const std::int64_t id = s.create_campaign(spec, "").id;
  v1::CampaignSpec old = spec;
  old.mutable_settings()->clear_planner_revision();
  old.mutable_settings()->clear_tolerance_psi_deg();
  const std::int64_t old_id = s.create_campaign(old, "").id;

  driver = std::make_unique<CampaignDriver>(*store, nullptr, 1h);
  const auto crank = [&](int passes) {
    for (int i = 0; i < passes && (store->campaign(id).state == v1::CAMPAIGN_STATE_RUNNING ||
                                   store->campaign(old_id).state == v1::CAMPAIGN_STATE_RUNNING);
         ++i) {
      driver->advance_all();
      run_queued_jobs();
    }
  };
  // Reopened once the 3R pass has begun (its first round submitted).
  const auto has_3r = [&] {
    for (const v1::CampaignCandidate& c : store->campaign(id).candidates)
      if (c.params().spheres_per_element() == 3) return true;
    return false;
  };
  for (int i = 0; i < 100 && !has_3r() && store->campaign(id).state == v1::CAMPAIGN_STATE_RUNNING; ++i) {
    driver->advance_all();
    if (!has_3r()) run_queued_jobs();
  }
  ASSERT_TRUE(has_3r()) << store->campaign(id).message;
  ASSERT_EQ(store->campaign(id).state, v1::CAMPAIGN_STATE_RUNNING);
  open();
  driver = std::make_unique<CampaignDriver>(*store, nullptr, 1h);
  crank(300);

  const CampaignRecord r = store->campaign(id);
  ASSERT_EQ(r.state, v1::CAMPAIGN_STATE_SUCCEEDED) << r.message;
  const v1::Campaign view = campaign_state(r, e).view;
  ASSERT_EQ(view.steps_size(), 8) << r.message;
  EXPECT_NE(view.steps(3).note().find("switched to 3R, all four steps again"), std::string::npos) << view.steps(3).note();
  EXPECT_GT(view.steps(3).best().angularity(), 1.3012);
  EXPECT_EQ(view.best().spheres_per_element(), 3);
  EXPECT_NE(r.message.find("within 2 deg"), std::string::npos) << r.message;
  const double limit = max_uncrossable_angularity(3, 2.0);
  bool at_top = false;
  for (const v1::CampaignCandidate& c : r.candidates) {
    if (c.params().spheres_per_element() != 3) continue;
    EXPECT_LT(c.params().angularity(), limit);
    at_top = at_top || c.params().angularity() > 0.999 * limit;
    EXPECT_EQ(c.job_state(), v1::JOB_STATE_SUCCEEDED) << c.error();
  }
  EXPECT_TRUE(at_top);  // the 3R pass began at the clamped top

  const CampaignRecord o = store->campaign(old_id);
  ASSERT_EQ(o.state, v1::CAMPAIGN_STATE_SUCCEEDED) << o.message;
  const v1::Campaign old_view = campaign_state(o, e).view;
  EXPECT_EQ(old_view.steps_size(), 4);
  EXPECT_EQ(old_view.best().spheres_per_element(), 2);
  EXPECT_EQ(o.message, "calibrated in " + std::to_string(o.candidates.size()) + " jobs");
  EXPECT_EQ(old_view.steps(3).note().find("psi"), std::string::npos) << old_view.steps(3).note();
  // Its candidates are the first pass of the new campaign's: the same planner until the check.
  ASSERT_LT(o.candidates.size(), r.candidates.size());
  for (std::size_t i = 0; i < o.candidates.size(); ++i)
    EXPECT_EQ(wire::from_proto(o.candidates[i].params()), wire::from_proto(r.candidates[i].params())) << i;
}

// Issue 21 part 5, early stop: the campaign starts at phi_mu 40 (phi_peak 37.5 against the target
// 32.85 + 0.5), so step (d) tries candidates above the target. The fake worker streams each
// candidate's curve and completes it before the driver looks: the driver still judges it (the verdict
// is the same whenever it looks) and records it as stopped early; the planner uses its bound; the
// counts show it; the records survive a reopen and the view replays the same.
TEST_F(CampaignStoreTest, StepDCandidatesAboveTheTargetAreStoppedEarlyCountedAndReplayedAcrossAReopen) {
  stream_curves = true;
  Store& s = open();
  s.import_experiment(experiment(), "");
  const v1::Experiment e = s.experiment("analytic");
  const v1::CampaignSpec in = high_friction_spec();
  const v1::CampaignSpec spec = complete_campaign_spec(in, e, s.limits());
  ASSERT_TRUE(spec.settings().has_early_stop());
  EXPECT_TRUE(spec.settings().early_stop()) << "on for a new campaign";
  const std::int64_t id = s.create_campaign(spec, "").id;
  driver = std::make_unique<CampaignDriver>(*store, nullptr, 1h);
  crank(id, 200);
  CampaignRecord r = store->campaign(id);
  ASSERT_EQ(r.state, v1::CAMPAIGN_STATE_SUCCEEDED) << r.message;
  const double limit = e.macro().phi_peak_deg() + spec.settings().tolerance_phi_peak_deg();
  int stopped = 0;
  for (const auto& c : r.candidates) {
    if (!c.has_early_stop()) {
      if (c.step() == v1::CALIBRATION_STEP_FRICTION) {
        EXPECT_LE(c.macro().phi_peak_deg(), limit) << c.index();
      }
      continue;
    }
    ++stopped;
    EXPECT_EQ(c.step(), v1::CALIBRATION_STEP_FRICTION);
    EXPECT_GT(c.early_stop().bound(), limit);
    EXPECT_LE(c.early_stop().bound(), c.macro().phi_peak_deg() + 1e-9);
    EXPECT_NE(c.early_stop().reason().find("phi_peak >= "), std::string::npos) << c.early_stop().reason();
    EXPECT_EQ(c.job_state(), v1::JOB_STATE_SUCCEEDED) << "it ended before the driver looked";
  }
  EXPECT_GE(stopped, 2);
  const v1::Campaign view = campaign_state(r, e).view;
  EXPECT_EQ(view.early_stops(), stopped);
  EXPECT_EQ(view.failed_candidates(), 0);
  ASSERT_GE(view.steps_size(), 4);
  EXPECT_EQ(view.steps(3).status(), "converged") << view.steps(3).note();
  for (const auto& c : r.candidates)
    if (c.job_id() == view.best_job_id()) {
      EXPECT_FALSE(c.has_early_stop()) << "the best has a value";
    }

  open();  // reopen: the records, and so the planner's view, are the same
  const CampaignRecord again = store->campaign(id);
  ASSERT_EQ(again.candidates.size(), r.candidates.size());
  for (std::size_t i = 0; i < r.candidates.size(); ++i) {
    ASSERT_EQ(again.candidates[i].has_early_stop(), r.candidates[i].has_early_stop()) << i;
    EXPECT_EQ(again.candidates[i].early_stop().bound(), r.candidates[i].early_stop().bound()) << i;
    EXPECT_EQ(again.candidates[i].early_stop().reason(), r.candidates[i].early_stop().reason()) << i;
  }
  const v1::Campaign replay = campaign_state(again, e).view;
  EXPECT_EQ(replay.best().SerializeAsString(), view.best().SerializeAsString());
  EXPECT_EQ(replay.early_stops(), stopped);

  // The same campaign with early stop off (as every campaign stored before it reads): nothing is
  // stopped, every step (d) candidate runs to its end, and the result is a calibration too.
  v1::CampaignSpec off_in = in;  // a copy
  off_in.mutable_settings()->set_early_stop(false);
  const v1::CampaignSpec off = complete_campaign_spec(off_in, e, store->limits());
  EXPECT_FALSE(off.settings().early_stop());
  const std::int64_t off_id = store->create_campaign(off, "").id;
  driver = std::make_unique<CampaignDriver>(*store, nullptr, 1h);
  crank(off_id, 200);
  const CampaignRecord o = store->campaign(off_id);
  ASSERT_EQ(o.state, v1::CAMPAIGN_STATE_SUCCEEDED) << o.message;
  for (const auto& c : o.candidates) EXPECT_FALSE(c.has_early_stop()) << c.index();
  EXPECT_EQ(campaign_state(o, e).view.early_stops(), 0);
}

// The driver stops candidates whose jobs still run: the record is written and their jobs' next report
// is told to cancel. A candidate below the limit keeps running, and the round waits for it (not for
// the stopped ones' cancel acknowledgements: candidate_ended).
TEST_F(CampaignStoreTest, TheDriverCancelsARunningCandidateOnceItsSamplesDecide) {
  stream_curves = true;
  Store& s = open();
  s.import_experiment(experiment(), "");
  const v1::Experiment e = s.experiment("analytic");
  const v1::CampaignSpec in = high_friction_spec();
  const std::int64_t id = s.create_campaign(complete_campaign_spec(in, e, s.limits()), "").id;
  driver = std::make_unique<CampaignDriver>(*store, nullptr, 1h);
  // Run steps (a)-(c); stop once step (d)'s first round is submitted.
  for (int i = 0; i < 100; ++i) {
    driver->advance_all();
    const CampaignRecord r = store->campaign(id);
    if (!r.candidates.empty() && r.candidates.back().step() == v1::CALIBRATION_STEP_FRICTION) break;
    run_queued_jobs();
  }
  const CampaignRecord before = store->campaign(id);
  ASSERT_EQ(before.candidates.back().step(), v1::CALIBRATION_STEP_FRICTION);
  const int round = before.rounds;
  // Lease everything: dependencies complete, the round's triaxial jobs report the first 30 samples
  // of their curves (the peak at sample 10) and keep running.
  std::map<std::int64_t, LeaseGrant> held;  // by job
  while (auto g = store->lease("fake")) {
    if (g->job.spec().kind() != v1::JOB_KIND_TRIAXIAL) {
      complete_job(*g);
      continue;
    }
    const double phi = analytic(calibration::parameters_of(wire::from_proto(g->job.spec()))).phi_peak_deg;
    EXPECT_FALSE(report_samples(*g, curve_samples(phi), 0, 30));
    held.emplace(g->job.id(), *g);
  }
  ASSERT_EQ(held.size(), 3u);
  driver->advance_all();
  const CampaignRecord after = store->campaign(id);
  const double limit = e.macro().phi_peak_deg() + after.spec.settings().tolerance_phi_peak_deg();
  int stopped = 0;
  for (const auto& c : after.candidates) {
    if (c.round() != round) continue;
    const double phi = analytic(wire::from_proto(c.params())).phi_peak_deg;
    ASSERT_EQ(c.has_early_stop(), phi > limit) << c.index();
    ASSERT_TRUE(held.count(c.job_id()));
    // Its job still runs; its next report is told to cancel.
    EXPECT_EQ(store->get_job(c.job_id()).state(), v1::JOB_STATE_RUNNING);
    EXPECT_EQ(report_samples(held.at(c.job_id()), curve_samples(phi), 30, 31), c.has_early_stop()) << c.index();
    stopped += c.has_early_stop();
  }
  // The walk down from 40 runs 36, 32 and 28 deg: the first two above the limit, 28 (32.85) within.
  ASSERT_EQ(stopped, 2);
  EXPECT_EQ(after.rounds, round) << "the round waits for the candidate still running";
  for (const auto& c : after.candidates)
    if (c.round() == round && !c.has_early_stop()) complete_job(held.at(c.job_id()));  // the rest, then its result
  // 28 deg lands on the target: the campaign ends there, without waiting for the stopped jobs to
  // acknowledge their cancel.
  driver->advance_all();
  const CampaignRecord end = store->campaign(id);
  EXPECT_EQ(end.state, v1::CAMPAIGN_STATE_SUCCEEDED) << end.message;
  EXPECT_EQ(end.rounds, round);
  EXPECT_EQ(campaign_state(end, e).view.early_stops(), 2);
  for (const auto& c : after.candidates) {
    if (c.round() != round || !c.has_early_stop()) continue;
    const LeaseGrant& g = held.at(c.job_id());
    v1::FailRequest f;
    f.set_lease_id(g.lease_id);
    f.set_job_id(g.job.id());
    f.set_cancelled(true);
    store->fail(f);
    const v1::Job job = store->get_job(g.job.id());
    EXPECT_EQ(job.state(), v1::JOB_STATE_CANCELLED);
    // The campaign's reason, not a user's cancel (what demctl show and the dashboard print).
    EXPECT_EQ(job.error().rfind("stopped early: phi_peak >= ", 0), 0u) << job.error();
  }
}

// Issue 21 part 6: a campaign on two experiments (sigma3 100 and 300 kPa, E0 ~ sigma3^0.5): every
// candidate a job at each (its own sigma3, RD and final strain), replicate slots k * R + r, the
// planner's result across a reopen; the step (c) bounds per experiment; duplicates refused; and a
// schema 9 database (without experiment_bounds) opens and migrates.
TEST_F(CampaignStoreTest, ACampaignOnTwoExperimentsRunsEachCandidateAtBothAcrossAReopen) {
  Store& s = open();
  // The fake worker's model at the job's own sigma3.
  const auto at_stress = [](const JobSpec& spec) {
    MacroParameters m = analytic(calibration::parameters_of(spec));
    m.E0 *= std::sqrt(spec.sigma3 / 100e3);
    return m;
  };
  macro_of = at_stress;
  s.import_experiment(experiment(), "");
  v1::Experiment high = experiment();
  high.set_name("analytic-300");
  high.set_sigma3_pa(300e3);
  high.set_rd(0.6);
  for (int i = 0; i < 10; ++i) high.mutable_points()->RemoveLast();  // ends at a smaller eps1
  {
    MacroParameters m = analytic(truth());
    m.E0 *= std::sqrt(3.0);
    *high.mutable_macro() = wire::to_proto(m, 0.0, 0.0);
  }
  s.import_experiment(high, "");
  v1::CampaignSpec in = campaign_spec(120, 2);
  in.mutable_base()->mutable_triaxial()->set_final_strain(0.0);  // each experiment's own
  in.mutable_settings()->set_replicates(2);
  in.add_more_experiments("analytic-300");
  const std::vector<v1::Experiment> experiments = campaign_experiments(s, in);
  ASSERT_EQ(experiments.size(), 2u);
  const v1::CampaignSpec spec = complete_campaign_spec(in, experiments, s.limits());
  ASSERT_EQ(spec.more_final_strains_size(), 1);
  EXPECT_DOUBLE_EQ(spec.base().triaxial().final_strain(), 0.2);
  EXPECT_LT(spec.more_final_strains(0), 0.2);
  const std::int64_t id = s.create_campaign(spec, "").id;

  // Refusals: the same experiment twice, an unknown one, too many.
  v1::CampaignSpec twice = in;
  twice.add_more_experiments("analytic");
  EXPECT_NE(request_error_message([&] { complete_campaign_spec(twice, campaign_experiments(s, twice), s.limits()); })
                .find("campaign.more_experiments[1] = \"analytic\": allowed an experiment not named before"),
            std::string::npos);
  v1::CampaignSpec unknown = in;
  unknown.add_more_experiments("nowhere");
  EXPECT_EQ(request_error_message([&] { campaign_experiments(s, unknown); }), "experiment \"nowhere\" not found");

  // The planner alone with both targets: the reference.
  std::vector<calibration::Targets> targets;
  for (const v1::Experiment& x : experiments) {
    targets.push_back(calibration::targets_from(wire::from_proto(x.macro())));
    targets.back().name = x.name();
  }
  calibration::Settings settings = wire::from_proto(spec.settings());
  std::vector<calibration::Evaluation> h;
  calibration::Plan ref;
  for (;;) {
    ref = calibration::plan(settings, targets, calibration::parameters_of(wire::from_proto(spec.base())), h);
    if (ref.done) break;
    for (const auto& c : ref.candidates) {
      calibration::Evaluation ev;
      ev.step = ref.step;
      ev.params = c;
      ev.ok = true;
      for (int k = 0; k < 2; ++k) {
        JobSpec js = calibration::candidate_spec(wire::from_proto(spec.base()), c, k);
        ev.replicates.push_back(at_stress(js));
      }
      calibration::ExperimentResult& x = ev.other_experiments.emplace_back();
      x.ok = true;
      for (int k = 0; k < 2; ++k) {
        JobSpec js = calibration::candidate_spec(wire::from_proto(spec.base()), c, k);
        js.sigma3 = 300e3;
        x.replicates.push_back(at_stress(js));
      }
      h.push_back(ev);
    }
  }
  ASSERT_FALSE(ref.failed) << ref.message;

  ASSERT_NO_FATAL_FAILURE(run_across_a_restart(id, 300));
  CampaignRecord r = store->campaign(id);
  ASSERT_EQ(r.state, v1::CAMPAIGN_STATE_SUCCEEDED) << r.message;
  EXPECT_EQ(r.message, ref.message);
  EXPECT_NE(r.message.find("calibrated in " + std::to_string(4 * h.size()) + " jobs"), std::string::npos) << r.message;
  ASSERT_EQ(r.candidates.size(), h.size());
  for (std::size_t i = 0; i < h.size(); ++i) {
    const v1::CampaignCandidate& c = r.candidates[i];
    EXPECT_EQ(wire::from_proto(c.params()), h[i].params) << i;
    ASSERT_EQ(c.replicates_size(), 4) << i;
    ASSERT_EQ(c.experiments_size(), 2) << i;
    EXPECT_EQ(c.experiments(1).experiment(), "analytic-300");
    EXPECT_EQ(c.experiments(1).replicates_succeeded(), 2);
    for (int j = 0; j < 4; ++j) {
      const v1::CampaignReplicate& rep = c.replicates(j);
      EXPECT_EQ(rep.experiment(), j / 2);
      EXPECT_EQ(rep.replicate(), j % 2);
      const v1::Job job = store->get_job(rep.job_id());
      EXPECT_EQ(job.spec().sigma3_pa(), j < 2 ? 100e3 : 300e3);
      EXPECT_EQ(job.spec().rd(), j < 2 ? 0.7 : 0.6);
      EXPECT_EQ(job.spec().triaxial().final_strain(), j < 2 ? 0.2 : spec.more_final_strains(0));
      EXPECT_EQ(job.spec().sample().seed(), spec.base().sample().seed() + static_cast<std::uint64_t>(j % 2));
    }
    // E0 at 300 kPa is sqrt(3) times that at 100 kPa in the per-experiment summaries.
    EXPECT_NEAR(c.experiments(1).macro().e0_pa() / c.experiments(0).macro().e0_pa(), std::sqrt(3.0), 1e-9);
  }
  // Step (c) candidates took step (b)'s best job's bounds at the same experiment and replicate.
  const v1::Campaign view = campaign_state(r, experiments).view;
  EXPECT_EQ(wire::from_proto(view.best()), ref.best);
  ASSERT_EQ(view.experiments_size(), 2);
  EXPECT_EQ(view.experiments(1).sigma3_pa(), 300e3);
  EXPECT_EQ(view.experiments(1).rd(), 0.6);
  for (const auto& o : view.steps()) {
    EXPECT_EQ(o.status(), "converged") << o.note();
    ASSERT_EQ(o.experiments_size(), 2);
    EXPECT_EQ(o.experiments(0).experiment(), "analytic");
  }
  for (const auto& c : r.candidates) {
    if (c.step() != v1::CALIBRATION_STEP_CONTACT_MODULUS) continue;
    for (const auto& rep : c.replicates()) {
      const v1::Job job = store->get_job(rep.job_id());
      EXPECT_EQ(job.depends_on(), 0);
      EXPECT_TRUE(job.spec().has_bounds());
    }
  }

  // A schema 9 file (no experiment_bounds column) opens and migrates; the campaign reads the same.
  driver.reset();
  store.reset();
  {
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open(dir.file("jobs.db").c_str(), &db), SQLITE_OK);
    ASSERT_EQ(sqlite3_exec(db, "ALTER TABLE campaign_early_stops DROP COLUMN experiment_bounds; ALTER TABLE jobs DROP COLUMN cancel_reason; PRAGMA user_version = 9",
                           nullptr, nullptr, nullptr),
              SQLITE_OK);
    sqlite3_close(db);
  }
  open();
  const CampaignRecord again = store->campaign(id);
  EXPECT_EQ(again.message, r.message);
  EXPECT_EQ(campaign_state(again, experiments).view.SerializeAsString(), view.SerializeAsString());
}

}  // namespace
}  // namespace dem::server
