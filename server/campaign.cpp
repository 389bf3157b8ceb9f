#include "campaign.hpp"

#include <algorithm>
#include <cmath>
#include <optional>
#include <stdexcept>

#include "convert.hpp"
#include "dem/early_stop.hpp"
#include "dem/experiment_csv.hpp"
#include "dem/input_error.hpp"
#include "dem/triaxial_analysis.hpp"
#include "dem/triaxial_shear.hpp"
#include "submission.hpp"

namespace dem::server {
namespace {

RequestError invalid(const std::string& what) { return invalid_argument(what); }

constexpr int kMinPoints = 5;
constexpr int kMaxPoints = 100000;

/// A candidate the planner can use: its jobs ended, or it was stopped early (its bound is all the
/// planner takes, so the cancelled jobs need not have acknowledged the cancel).
bool candidate_ended(const v1::CampaignCandidate& c) { return c.has_early_stop() || is_terminal(c.job_state()); }

/// The history the planner has seen: every candidate of the rounds that have ended (only the last
/// round can be unfinished: the next one is submitted once it has ended).
std::vector<calibration::Evaluation> history_of(const CampaignRecord& r) {
  int open_round = 0;
  for (const v1::CampaignCandidate& c : r.candidates)
    if (!candidate_ended(c)) open_round = std::max(open_round, c.round());
  std::vector<calibration::Evaluation> h;
  for (const v1::CampaignCandidate& c : r.candidates) {
    if (open_round > 0 && c.round() >= open_round) break;
    calibration::Evaluation e;
    e.step = wire::from_proto(c.step());
    e.params = wire::from_proto(c.params());
    if (c.has_early_stop()) {
      // Only the bound: which replicates ended before the stop depends on timing.
      e.ok = true;
      e.early_stop_bound = c.early_stop().bound();
      h.push_back(e);
      continue;
    }
    e.ok = c.job_state() == v1::JOB_STATE_SUCCEEDED;
    // Each replicate that succeeded, in replicate order: the planner takes their mean and spread.
    for (const v1::CampaignReplicate& rep : c.replicates())
      if (rep.job_state() == v1::JOB_STATE_SUCCEEDED) e.replicates.push_back(wire::from_proto(rep.macro()));
    if (e.ok && e.replicates.empty()) e.macro = wire::from_proto(c.macro());
    h.push_back(e);
  }
  return h;
}

calibration::Targets targets_of(const v1::Experiment& e) {
  return calibration::targets_from(wire::from_proto(e.macro()));
}

/// The planner's settings of a stored (or completed) campaign: as stored, with the crossing limit's
/// R_max/R_min from its base sample.
calibration::Settings settings_of(const v1::CampaignSpec& spec) {
  calibration::Settings s = wire::from_proto(spec.settings());
  s.rmax_over_rmin = spec.base().sample().rmax_over_rmin();
  return s;
}

calibration::Parameters start_of(const v1::CampaignSpec& spec) {
  return calibration::parameters_of(wire::from_proto(spec.base()));
}

v1::JobSpec candidate_job(const v1::JobSpec& base, const calibration::Parameters& p, int replicate = 0) {
  return wire::to_proto(calibration::candidate_spec(wire::from_proto(base), p, replicate));
}

/// The early-stop rule (dem/early_stop.hpp) on what each candidate of the last round has stored so
/// far, ended or not: its verdict is that of the earliest prefix that decides it, so the same whenever
/// the driver looks, and a candidate whose jobs ended before it looked is judged like one still
/// running. A candidate it stops is recorded and its unfinished jobs cancelled. True when one was.
bool stop_candidates_early(Store& store, const CampaignRecord& r) {
  const calibration::Settings settings = settings_of(r.spec);
  if (!settings.early_stop) return false;
  std::optional<calibration::Targets> targets;  // read once a candidate needs them
  bool stopped = false;
  for (const v1::CampaignCandidate& c : r.candidates) {
    const calibration::Step step = wire::from_proto(c.step());
    if (c.round() != r.rounds || c.has_early_stop() || !calibration::can_stop_early(step)) continue;
    if (!targets) targets = targets_of(store.experiment(r.spec.experiment()));
    std::vector<calibration::ReplicateProgress> progress;
    for (const v1::CampaignReplicate& rep : c.replicates()) {
      calibration::ReplicateProgress& p = progress.emplace_back();
      p.ended_without_result = is_terminal(rep.job_state()) && rep.job_state() != v1::JOB_STATE_SUCCEEDED;
      if (p.ended_without_result) continue;
      std::vector<TriaxialSample> samples;
      for (const v1::Sample& s : store.samples_after(rep.job_id(), 0)) samples.push_back(wire::from_proto(s));
      p.verdict = calibration::early_stop(step, *targets, settings, curve_of(samples));
      if (!p.verdict) break;  // this replicate holds the candidate: the others need not be read
    }
    const std::optional<calibration::EarlyStop> stop = calibration::candidate_early_stop(progress);
    if (stop && store.stop_campaign_candidate(r.id, c.index(), stop->bound, calibration::describe(*stop)))
      stopped = true;
  }
  return stopped;
}


}  // namespace

v1::Experiment prepare_experiment(const v1::Experiment& in) {
  if (!valid_resource_name(in.name(), 100))
    throw invalid("experiment.name = " + shown_text(in.name(), 100) +
                  ": allowed 1..100 characters of letters, digits, '.', '_', '-'");
  validate_outside_text("experiment.source", in.source(), kMaxSourceBytes);
  try {
    validate_experiment_conditions(in.sigma3_pa(), in.rd());
  } catch (const InputError& e) {
    throw invalid_input(e);
  }
  if (in.points_size() < kMinPoints || in.points_size() > kMaxPoints)
    throw invalid("experiment.points: " + std::to_string(in.points_size()) + " points: allowed " +
                  std::to_string(kMinPoints) + ".." + std::to_string(kMaxPoints));
  ExperimentCurve curve;
  for (int i = 0; i < in.points_size(); ++i) {
    const v1::ExperimentPoint& p = in.points(i);
    const auto strain_ok = [](double v) { return std::isfinite(v) && v > -1.0 && v < 1.0; };
    if (!strain_ok(p.eps1()) || !strain_ok(p.eps_v()))
      throw invalid("experiment.points[" + std::to_string(i) + "]: eps1 = " + shown_number(p.eps1()) + ", eps_v = " +
                    shown_number(p.eps_v()) + ": allowed -1 < strain < 1 (fractions)");
    if (!(std::isfinite(p.q_pa()) && std::abs(p.q_pa()) <= 1e10))
      throw invalid("experiment.points[" + std::to_string(i) + "].q_pa = " + shown_number(p.q_pa()) + ": allowed |q| <= 1e10 Pa");
    curve.eps1.push_back(p.eps1());
    curve.q.push_back(p.q_pa());
    curve.eps_v.push_back(p.eps_v());
  }
  v1::Experiment out = in;
  try {
    const MacroParameters m = analyse_triaxial(curve.to_triaxial(in.sigma3_pa()));
    *out.mutable_macro() = wire::to_proto(m, 0.0, 0.0);  // a laboratory curve has no rotations
  } catch (const std::invalid_argument& e) {
    throw invalid(std::string("experiment.points: ") + e.what());
  }
  return out;
}

v1::CampaignSpec complete_campaign_spec(const v1::CampaignSpec& in, const v1::Experiment& experiment,
                                        const SubmissionLimits& limits) {
  v1::CampaignSpec out = in;
  v1::JobSpec& b = *out.mutable_base();
  if (b.kind() != v1::JOB_KIND_UNSPECIFIED && b.kind() != v1::JOB_KIND_TRIAXIAL)
    throw invalid("campaign.base.kind = " + std::to_string(b.kind()) + ": allowed triaxial (3) or unset");
  b.set_kind(v1::JOB_KIND_TRIAXIAL);
  if (!b.packing().empty())
    throw invalid("campaign.base.packing: not allowed, a campaign prepares its samples at the experiment's RD");
  if (b.has_bounds() || b.bounds_given())
    throw invalid("campaign.base.bounds: not allowed, a campaign finds porosity bounds for each model");
  b.set_rd(experiment.rd());
  b.set_sigma3_pa(experiment.sigma3_pa());
  if (b.triaxial().final_strain() == 0.0) {
    double last = 0.0;
    for (const v1::ExperimentPoint& p : experiment.points()) last = std::max(last, p.eps1());
    b.mutable_triaxial()->set_final_strain(last);
  }
  // A new campaign runs today's planner, whatever revision a client sent, and stops candidates early
  // unless the client said not to.
  v1::CampaignSpec stamped = out;
  stamped.mutable_settings()->set_planner_revision(calibration::Settings::kRevision);
  if (!stamped.settings().has_early_stop()) stamped.mutable_settings()->set_early_stop(true);
  calibration::Settings settings = settings_of(stamped);
  const calibration::Parameters start = start_of(out);
  try {
    calibration::plan(settings, targets_of(experiment), start, {});  // settings, targets and start
  } catch (const InputError& e) {
    throw invalid_input(e, "campaign: ");
  } catch (const std::invalid_argument& e) {
    throw invalid(std::string("campaign: ") + e.what());
  }
  *out.mutable_settings() = wire::to_proto(settings);
  // Every job the campaign may submit is valid: the start and each parameter at its range ends.
  std::vector<calibration::Parameters> corners{start};
  const auto vary = [&](auto set) {
    for (int end = 0; end < 2; ++end) {
      calibration::Parameters p = start;
      set(p, end == 1);
      corners.push_back(p);
    }
  };
  vary([&](calibration::Parameters& p, bool hi) { p.angularity = hi ? settings.angularity.max : settings.angularity.min; });
  vary([&](calibration::Parameters& p, bool hi) {
    p.stiffness_ratio = hi ? settings.stiffness_ratio.max : settings.stiffness_ratio.min;
  });
  vary([&](calibration::Parameters& p, bool hi) {
    p.contact_modulus = hi ? settings.contact_modulus.max : settings.contact_modulus.min;
  });
  vary([&](calibration::Parameters& p, bool hi) { p.friction_deg = hi ? settings.friction_deg.max : settings.friction_deg.min; });
  // The models it may switch to (step (a): 3R; the closing check: up to 4R), at the start's ang
  // clamped into each model's range below its crossing limit, and at that range's top.
  if (settings.switch_to_3r) {
    for (int model = start.spheres_per_element + 1; model <= calibration::Settings::kLastModel; ++model) {
      const std::optional<calibration::Range> r = calibration::angularity_range(settings, model);
      if (!r) continue;  // wholly above its limit: the planner never switches to it
      calibration::Parameters p = start;
      p.spheres_per_element = model;
      p.angularity = std::clamp(start.angularity, r->min, r->max);
      corners.push_back(p);
      p.angularity = r->max;
      corners.push_back(p);
    }
  }
  for (const calibration::Parameters& p : corners) {
    try {
      validate_submission(candidate_job(out.base(), p), {}, limits);
    } catch (const RequestError& e) {
      throw invalid(std::string("campaign candidate (model ") + std::to_string(p.spheres_per_element) + "R, ang " +
                    shown_number(p.angularity) + ", alpha " + shown_number(p.stiffness_ratio) + ", E_c " + shown_number(p.contact_modulus) +
                    " Pa, phi_mu " + shown_number(p.friction_deg) + " deg): " + e.what());
    }
  }
  return out;
}

CampaignState campaign_state(const CampaignRecord& r, const v1::Experiment& experiment) {
  CampaignState st;
  st.plan = calibration::plan(settings_of(r.spec), targets_of(experiment), start_of(r.spec),
                              history_of(r));
  const calibration::Plan& p = st.plan;
  v1::Campaign& v = st.view;
  v.set_id(r.id);
  v.set_name("campaigns/" + std::to_string(r.id));
  *v.mutable_spec() = r.spec;
  v.set_state(r.state);
  v.set_step(wire::to_proto(p.step));
  for (const v1::CampaignCandidate& c : r.candidates) *v.add_candidates() = c;
  const auto job_of = [&](int index) -> std::int64_t {
    return index >= 0 && index < static_cast<int>(r.candidates.size()) ? r.candidates[index].job_id() : 0;
  };
  *v.mutable_best() = wire::to_proto(p.best);
  v.set_best_job_id(job_of(p.best_index));
  for (const calibration::StepOutcome& o : p.steps) {
    v1::CampaignStepOutcome& w = *v.add_steps();
    w.set_step(wire::to_proto(o.step));
    w.set_pass_number(o.pass);
    w.set_status(calibration::step_status_name(o.status));
    *w.mutable_best() = wire::to_proto(o.best);
    w.set_best_job_id(job_of(o.best_index));
    w.set_target(o.target);
    w.set_reached(o.reached);
    w.set_note(o.note);
    w.set_reached_sd(o.reached_sd);
    w.set_reached_replicates(o.reached_replicates);
    *w.mutable_interval() = wire::to_proto(o.interval);
  }
  int jobs = 0, early_stops = 0, failed = 0;
  for (const v1::CampaignCandidate& c : r.candidates) {
    jobs += std::max(1, c.replicates_size());
    early_stops += c.has_early_stop();
    failed += !c.has_early_stop() && c.job_state() == v1::JOB_STATE_FAILED;
  }
  v.set_jobs(jobs);
  v.set_early_stops(early_stops);
  v.set_failed_candidates(failed);
  if (!r.message.empty()) {
    v.set_message(r.message);
  } else if (r.state == v1::CAMPAIGN_STATE_RUNNING) {
    v.set_message(std::string("step ") + calibration::step_label(p.step) + ", round " + std::to_string(r.rounds) +
                  ": " + std::to_string(p.candidates.size()) + " candidates running");
  }
  v.set_create_time_ms(r.create_time_ms);
  v.set_end_time_ms(r.end_time_ms);
  v.set_owner(r.owner);
  v.set_sweep(campaign_sweep(r.id));
  v.set_rounds(r.rounds);
  *v.mutable_target() = experiment.macro();
  return st;
}

// --- CampaignDriver ---------------------------------------------------------------------------------

CampaignDriver::CampaignDriver(Store& store, Log log, std::chrono::milliseconds poll)
    : store_(store), log_(std::move(log)), poll_(poll), thread_([this] { run(); }) {}

CampaignDriver::~CampaignDriver() {
  {
    std::lock_guard lock(mu_);
    stop_ = true;
  }
  cv_.notify_all();
  thread_.join();
}

void CampaignDriver::wake() {
  {
    std::lock_guard lock(mu_);
    woken_ = true;
  }
  cv_.notify_all();
}

void CampaignDriver::run() {
  std::unique_lock lock(mu_);
  while (!stop_) {
    woken_ = false;
    lock.unlock();
    advance_all();
    lock.lock();
    cv_.wait_for(lock, poll_, [this] { return woken_ || stop_; });
  }
}

void CampaignDriver::advance_all() {
  try {
    for (std::int64_t id : store_.running_campaigns()) advance(id);
  } catch (const std::exception& e) {
    // The database failed: say so and try again on the next pass.
    if (log_) log_(std::string("campaigns: ") + e.what());
  }
}

void CampaignDriver::advance(std::int64_t id) {
  CampaignRecord r = store_.campaign(id);
  if (r.state != v1::CAMPAIGN_STATE_RUNNING) return;
  if (stop_candidates_early(store_, r)) r = store_.campaign(id);
  for (const v1::CampaignCandidate& c : r.candidates)
    if (!candidate_ended(c)) return;  // the round is still running
  const v1::Experiment experiment = store_.experiment(r.spec.experiment());
  CampaignState st;
  try {
    st = campaign_state(r, experiment);
  } catch (const std::invalid_argument& e) {
    store_.finish_campaign(id, v1::CAMPAIGN_STATE_FAILED, std::string("cannot plan: ") + e.what());
    return;
  }
  const calibration::Plan& p = st.plan;
  if (p.done) {
    store_.finish_campaign(id, p.failed ? v1::CAMPAIGN_STATE_FAILED : v1::CAMPAIGN_STATE_SUCCEEDED, p.message);
    return;
  }
  std::vector<CampaignRoundEntry> round;
  for (const calibration::Parameters& c : p.candidates) {
    CampaignRoundEntry e;
    e.step = wire::to_proto(p.step);
    e.params = wire::to_proto(c);
    const int replicates = std::max(1, r.spec.settings().replicates());
    for (int k = 0; k < replicates; ++k) {
      v1::JobSpec spec = candidate_job(r.spec.base(), c, k);
      if (p.bounds_from >= 0) {
        // Step (c): E_c does not change the porosity bounds (Table 1): reuse those of step (b)'s best,
        // replicate k's (its seed's sample) when it has one.
        const v1::CampaignCandidate& from = r.candidates.at(p.bounds_from);
        const std::int64_t job = k < from.replicates_size() ? from.replicates(k).job_id() : from.job_id();
        *spec.mutable_bounds() = store_.get_job(job).bounds();
        spec.set_bounds_given(false);
      }
      if (k == 0) {
        e.spec = std::move(spec);
      } else {
        e.replicates.push_back(std::move(spec));
      }
    }
    round.push_back(std::move(e));
  }
  const std::string which = "round " + std::to_string(r.rounds + 1);
  try {
    store_.add_campaign_round(id, static_cast<int>(r.candidates.size()), round);
  } catch (const RequestError& e) {
    // A quota that frees as the owner's other jobs end: wait for them (this pass runs again on every
    // job change). With none of them left the round can never fit: that is final.
    if (e.passes_later() && store_.unfinished_jobs(r.owner) > 0) {
      store_.note_campaign(id, which + " waits for room: " + e.what() + "; it is submitted once other jobs end");
      return;
    }
    store_.finish_campaign(id, v1::CAMPAIGN_STATE_FAILED, which + " could not be submitted: " + e.what());
  }
}

}  // namespace dem::server
