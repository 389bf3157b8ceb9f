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

/// Candidate `c`'s result at experiment k of `count` (the store's summary of its replicates there).
calibration::ExperimentResult result_at(const v1::CampaignCandidate& c, int k, int count) {
  calibration::ExperimentResult x;
  if (c.has_early_stop()) {
    // Only the bound: which replicates ended before the stop depends on timing.
    x.ok = true;
    x.early_stop_bound = count == 1 ? c.early_stop().bound() : c.early_stop().experiment_bounds(k);
    return x;
  }
  x.ok = (count == 1 ? c.job_state() : c.experiments(k).job_state()) == v1::JOB_STATE_SUCCEEDED;
  // Each replicate that succeeded, in replicate order: the planner takes their mean and spread.
  for (const v1::CampaignReplicate& rep : c.replicates())
    if (rep.experiment() == k && rep.job_state() == v1::JOB_STATE_SUCCEEDED)
      x.replicates.push_back(wire::from_proto(rep.macro()));
  if (x.ok && x.replicates.empty()) x.macro = wire::from_proto(c.macro());
  return x;
}

/// The history the planner has seen: every candidate of the rounds that have ended (only the last
/// round can be unfinished: the next one is submitted once it has ended).
std::vector<calibration::Evaluation> history_of(const CampaignRecord& r) {
  int open_round = 0;
  for (const v1::CampaignCandidate& c : r.candidates)
    if (!candidate_ended(c)) open_round = std::max(open_round, c.round());
  const int count = 1 + r.spec.more_experiments_size();
  std::vector<calibration::Evaluation> h;
  for (const v1::CampaignCandidate& c : r.candidates) {
    if (open_round > 0 && c.round() >= open_round) break;
    calibration::Evaluation e;
    e.step = wire::from_proto(c.step());
    e.params = wire::from_proto(c.params());
    static_cast<calibration::ExperimentResult&>(e) = result_at(c, 0, count);
    for (int k = 1; k < count; ++k) e.other_experiments.push_back(result_at(c, k, count));
    h.push_back(e);
  }
  return h;
}

calibration::Targets targets_of(const v1::Experiment& e) {
  calibration::Targets t = calibration::targets_from(wire::from_proto(e.macro()));
  t.name = e.name();
  return t;
}

std::vector<calibration::Targets> targets_of(const std::vector<v1::Experiment>& experiments) {
  std::vector<calibration::Targets> t;
  for (const v1::Experiment& e : experiments) t.push_back(targets_of(e));
  return t;
}

/// An experiment's largest eps1: a campaign's final strain there unless the client gave one.
double last_strain(const v1::Experiment& e) {
  double last = 0.0;
  for (const v1::ExperimentPoint& p : e.points()) last = std::max(last, p.eps1());
  return last;
}

/// The candidates' base at experiment k: the stored base (the first experiment's) with experiment
/// k's rd, sigma3 and final strain.
v1::JobSpec base_at(const v1::CampaignSpec& spec, const std::vector<v1::Experiment>& experiments, int k) {
  v1::JobSpec b = spec.base();
  if (k == 0) return b;
  b.set_rd(experiments.at(k).rd());
  b.set_sigma3_pa(experiments.at(k).sigma3_pa());
  b.mutable_triaxial()->set_final_strain(spec.more_final_strains(k - 1));
  return b;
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
/// With several experiments a candidate is stopped only when it is at every experiment (each against
/// its own targets; dem/calibration.hpp): the record holds each experiment's bound.
bool stop_candidates_early(Store& store, const CampaignRecord& r) {
  const calibration::Settings settings = settings_of(r.spec);
  if (!settings.early_stop) return false;
  std::vector<calibration::Targets> targets;  // read once a candidate needs them
  bool stopped = false;
  for (const v1::CampaignCandidate& c : r.candidates) {
    const calibration::Step step = wire::from_proto(c.step());
    if (c.round() != r.rounds || c.has_early_stop() || !calibration::can_stop_early(step)) continue;
    if (targets.empty()) targets = targets_of(campaign_experiments(store, r.spec));
    v1::CandidateEarlyStop record;
    std::size_t fired = 0;
    for (std::size_t k = 0; k < targets.size(); ++k) {
      std::vector<calibration::ReplicateProgress> progress;
      for (const v1::CampaignReplicate& rep : c.replicates()) {
        if (rep.experiment() != static_cast<int>(k)) continue;
        calibration::ReplicateProgress& p = progress.emplace_back();
        p.ended_without_result = is_terminal(rep.job_state()) && rep.job_state() != v1::JOB_STATE_SUCCEEDED;
        if (p.ended_without_result) continue;
        std::vector<TriaxialSample> samples;
        for (const v1::Sample& s : store.samples_after(rep.job_id(), 0)) samples.push_back(wire::from_proto(s));
        p.verdict = calibration::early_stop(step, targets[k], settings, curve_of(samples));
        if (!p.verdict) break;  // this replicate holds the candidate: the others need not be read
      }
      const std::optional<calibration::EarlyStop> stop = calibration::candidate_early_stop(progress);
      if (!stop) break;  // this experiment holds the candidate
      ++fired;
      if (k == 0) record.set_bound(stop->bound);
      if (targets.size() > 1) record.add_experiment_bounds(stop->bound);
      const std::string why = calibration::describe(*stop);
      record.set_reason(targets.size() == 1 ? why
                                            : record.reason() + (k == 0 ? "" : "; ") + "at " + targets[k].name + ": " + why);
    }
    if (fired == targets.size() && store.stop_campaign_candidate(r.id, c.index(), record)) stopped = true;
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

std::vector<v1::Experiment> campaign_experiments(Store& store, const v1::CampaignSpec& spec) {
  std::vector<v1::Experiment> out;
  for (const std::string& name : campaign_experiment_names(spec)) out.push_back(store.experiment(name));
  return out;
}

v1::CampaignSpec complete_campaign_spec(const v1::CampaignSpec& in, const std::vector<v1::Experiment>& experiments,
                                        const SubmissionLimits& limits) {
  const v1::Experiment& experiment = experiments.at(0);
  // With the field as data too, so that clients can name their own argument (the Python client's).
  if (in.more_experiments_size() + 1 > calibration::kMaxExperiments)
    throw invalid_field("campaign.more_experiments", std::to_string(in.more_experiments_size()) + " names",
                        "0.." + std::to_string(calibration::kMaxExperiments - 1) + " (at most " +
                            std::to_string(calibration::kMaxExperiments) + " experiments in all)");
  const std::vector<std::string> names = campaign_experiment_names(in);
  for (std::size_t k = 1; k < names.size(); ++k)
    for (std::size_t j = 0; j < k; ++j)
      if (names[k] == names[j])
        throw invalid_field("campaign.more_experiments[" + std::to_string(k - 1) + "]", shown_text(names[k], 100),
                            "an experiment not named before (each experiment once)");
  if (in.more_final_strains_size() != 0)
    throw invalid("campaign.more_final_strains: set by the server, allowed empty");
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
  // Each further experiment's final strain: the client's when given, else that experiment's end.
  for (std::size_t k = 1; k < experiments.size(); ++k)
    out.add_more_final_strains(b.triaxial().final_strain() != 0.0 ? b.triaxial().final_strain()
                                                                  : last_strain(experiments[k]));
  if (b.triaxial().final_strain() == 0.0) b.mutable_triaxial()->set_final_strain(last_strain(experiment));
  // A new campaign runs today's planner, whatever revision a client sent, and stops candidates early
  // unless the client said not to.
  v1::CampaignSpec stamped = out;
  stamped.mutable_settings()->set_planner_revision(calibration::Settings::kRevision);
  if (!stamped.settings().has_early_stop()) stamped.mutable_settings()->set_early_stop(true);
  calibration::Settings settings = settings_of(stamped);
  const calibration::Parameters start = start_of(out);
  try {
    calibration::plan(settings, targets_of(experiments), start, {});  // settings, targets and start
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
      for (std::size_t k = 0; k < experiments.size(); ++k)
        validate_submission(candidate_job(base_at(out, experiments, static_cast<int>(k)), p), {}, limits);
    } catch (const RequestError& e) {
      throw invalid(std::string("campaign candidate (model ") + std::to_string(p.spheres_per_element) + "R, ang " +
                    shown_number(p.angularity) + ", alpha " + shown_number(p.stiffness_ratio) + ", E_c " + shown_number(p.contact_modulus) +
                    " Pa, phi_mu " + shown_number(p.friction_deg) + " deg): " + e.what());
    }
  }
  return out;
}

CampaignState campaign_state(const CampaignRecord& r, const std::vector<v1::Experiment>& experiments) {
  CampaignState st;
  st.plan = calibration::plan(settings_of(r.spec), targets_of(experiments), start_of(r.spec),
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
    for (std::size_t k = 0; k < o.experiments.size(); ++k) {
      v1::StepExperimentOutcome& x = *w.add_experiments();
      x.set_experiment(experiments.at(k).name());
      x.set_target(o.experiments[k].target);
      x.set_reached(o.experiments[k].reached);
      x.set_reached_sd(o.experiments[k].reached_sd);
      x.set_reached_replicates(o.experiments[k].reached_replicates);
    }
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
  *v.mutable_target() = experiments.at(0).macro();
  for (std::size_t k = 0; k < experiments.size(); ++k) {
    v1::CampaignExperiment& x = *v.add_experiments();
    const v1::JobSpec base = base_at(r.spec, experiments, static_cast<int>(k));
    x.set_name(experiments[k].name());
    x.set_sigma3_pa(base.sigma3_pa());
    x.set_rd(base.rd());
    x.set_final_strain(base.triaxial().final_strain());
    *x.mutable_target() = experiments[k].macro();
  }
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
  const std::vector<v1::Experiment> experiments = campaign_experiments(store_, r.spec);
  CampaignState st;
  try {
    st = campaign_state(r, experiments);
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
    // Job j = x * R + k: replicate k at experiment x (the store's order, schema 10).
    const int replicates = std::max(1, r.spec.settings().replicates());
    for (int j = 0; j < replicates * static_cast<int>(experiments.size()); ++j) {
      const int k = j % replicates;
      v1::JobSpec spec = candidate_job(base_at(r.spec, experiments, j / replicates), c, k);
      if (p.bounds_from >= 0) {
        // Step (c): E_c does not change the porosity bounds (Table 1): reuse those of step (b)'s best,
        // at the same experiment (its RD's sample) and replicate (its seed's) when it has one.
        const v1::CampaignCandidate& from = r.candidates.at(p.bounds_from);
        const std::int64_t job = j < from.replicates_size() ? from.replicates(j).job_id() : from.job_id();
        *spec.mutable_bounds() = store_.get_job(job).bounds();
        spec.set_bounds_given(false);
      }
      if (j == 0) {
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
    // job change). With none of them left the round can never fit: the store then says it is final.
    if (e.passes_later()) {
      store_.note_campaign(id, which + " waits for room: " + e.what() + "; it is submitted once other jobs end");
      return;
    }
    store_.finish_campaign(id, v1::CAMPAIGN_STATE_FAILED, which + " could not be submitted: " + e.what());
  }
}

}  // namespace dem::server
