// Experiments (measured curves, imported once under a unique name) and calibration campaigns: a
// campaign's rounds are jobs of its sweep, "campaign-<id>", recorded as its candidates.
#include "store_impl.hpp"

#include "convert.hpp"
#include "dem/calibration.hpp"
#include "store_rows.hpp"
#include "submission.hpp"

namespace dem::server {

std::string campaign_sweep(std::int64_t id) { return "campaign-" + std::to_string(id); }

std::vector<std::string> campaign_experiment_names(const v1::CampaignSpec& spec) {
  std::vector<std::string> names{spec.experiment()};
  names.insert(names.end(), spec.more_experiments().begin(), spec.more_experiments().end());
  return names;
}

namespace {

/// The summary of the replicates of one experiment (all of them: -1), as CampaignCandidate's fields.
struct ReplicatesSummary {
  const v1::CampaignReplicate* first = nullptr;
  const v1::CampaignReplicate* running = nullptr;
  const v1::CampaignReplicate* failed = nullptr;
  std::vector<MacroParameters> macros;
  double rotation = 0.0, path = 0.0;
  v1::JobState state() const {
    return running ? running->job_state() : !macros.empty() ? v1::JOB_STATE_SUCCEEDED : first->job_state();
  }
  /// The mean over the replicates that succeeded (the planner's summary, calibration::summarize).
  template <class Out>
  void write_macros(Out& out) const {
    out.clear_macro();
    out.clear_macro_sd();
    out.set_replicates_succeeded(static_cast<std::int32_t>(macros.size()));
    if (macros.empty()) return;
    const calibration::ReplicateSummary s = calibration::summarize(macros);
    const double n = static_cast<double>(macros.size());
    *out.mutable_macro() = wire::to_proto(s.mean, rotation / n, path / n);
    if (s.n >= 2) *out.mutable_macro_sd() = wire::to_proto(s.sd, 0.0, 0.0);
  }
};

ReplicatesSummary summarize_replicates(const v1::CampaignCandidate& c, int experiment) {
  ReplicatesSummary out;
  for (const v1::CampaignReplicate& r : c.replicates()) {
    if (experiment >= 0 && r.experiment() != experiment) continue;
    if (!out.first) out.first = &r;
    if (!is_terminal(r.job_state())) {
      if (!out.running) out.running = &r;
    } else if (r.job_state() == v1::JOB_STATE_SUCCEEDED) {
      out.macros.push_back(wire::from_proto(r.macro()));
      out.rotation += r.macro().mean_rotation_rad();
      out.path += r.macro().mean_rotation_path_rad();
    } else if (!out.failed) {
      out.failed = &r;
    }
  }
  return out;
}

}  // namespace

void campaign_candidate_summary(v1::CampaignCandidate& c, const std::vector<std::string>& experiments) {
  if (c.replicates_size() == 0) return;
  const ReplicatesSummary all = summarize_replicates(c, -1);
  c.set_job_id(c.replicates(0).job_id());
  c.set_job_state(all.state());
  if (experiments.size() <= 1) {
    all.write_macros(c);
  } else {
    // Per experiment; the candidate's macro is the first experiment's, and once nothing runs it
    // succeeded only when every experiment has a success (else: the first experiment without one).
    c.clear_experiments();
    std::optional<v1::JobState> without;
    for (std::size_t k = 0; k < experiments.size(); ++k) {
      const ReplicatesSummary s = summarize_replicates(c, static_cast<int>(k));
      v1::CandidateExperiment& x = *c.add_experiments();
      x.set_experiment(experiments[k]);
      if (!s.first) continue;  // no job there (never in practice)
      x.set_job_state(s.state());
      s.write_macros(x);
      if (k == 0) s.write_macros(c);
      if (s.macros.empty() && !without) without = s.state();
    }
    if (!all.running && without) c.set_job_state(*without);
  }
  const v1::CampaignReplicate* failed = all.failed;
  if (!failed) {
    c.clear_error();
  } else if (c.replicates_size() == 1) {
    c.set_error(failed->error());
  } else {
    c.set_error("replicate " + std::to_string(failed->replicate()) +
                (experiments.size() > 1 ? " at " + experiments.at(failed->experiment()) : std::string()) + " (job " +
                std::to_string(failed->job_id()) + "): " + failed->error());
  }
}

std::optional<std::int64_t> campaign_of_sweep(const std::string& sweep) {
  const std::string prefix = "campaign-";
  if (sweep.size() <= prefix.size() || sweep.size() > prefix.size() + 18 || sweep.rfind(prefix, 0) != 0)
    return std::nullopt;
  std::int64_t id = 0;
  for (std::size_t i = prefix.size(); i < sweep.size(); ++i) {
    if (sweep[i] < '0' || sweep[i] > '9') return std::nullopt;
    id = id * 10 + (sweep[i] - '0');
  }
  // Only the name campaign_sweep gives (no leading zeros): one spelling per campaign.
  if (campaign_sweep(id) != sweep) return std::nullopt;
  return id;
}

// --- Experiments ------------------------------------------------------------------------------------

v1::Experiment Store::import_experiment(const v1::Experiment& in, const std::string& owner, std::int64_t now) {
  v1::Experiment e = in;
  e.set_owner(owner);
  e.set_create_time_ms(now);
  impl_->write([&](Impl::Effects& fx) {
    {
      Query q(impl_->db, "SELECT 1 FROM experiments WHERE name = ?1");
      q.text(1, e.name());
      if (q.step())
        throw RequestError(Code::AlreadyExists, "experiment " + shown_text(e.name()) + " exists already: choose another --name");
    }
    Query q(impl_->db, "INSERT INTO experiments (name, data, owner, create_time_ms) VALUES (?1, ?2, ?3, ?4)");
    q.text(1, e.name()).blob(2, serialize(e)).text(3, owner).i64(4, now).run();
    fx.log.push_back("experiment \"" + e.name() + "\" imported (" + std::to_string(e.points_size()) + " points)");
  });
  return e;
}

v1::Experiment Store::experiment(const std::string& name) {
  std::lock_guard lock(impl_->mu);
  Query q(impl_->db, "SELECT data FROM experiments WHERE name = ?1");
  q.text(1, name);
  if (!q.step()) throw RequestError(Code::NotFound, "experiment " + shown_text(name) + " not found");
  return parse<v1::Experiment>(q.col_blob(0), "experiment", 0);
}

std::vector<v1::Experiment> Store::list_experiments() {
  std::vector<v1::Experiment> out;
  std::lock_guard lock(impl_->mu);
  Query q(impl_->db, "SELECT data FROM experiments ORDER BY name");
  while (q.step()) {
    out.push_back(parse<v1::Experiment>(q.col_blob(0), "experiment", 0));
    out.back().clear_points();
  }
  return out;
}

// --- Campaigns --------------------------------------------------------------------------------------

struct Store::CampaignRows {
  /// The campaign row (no candidates), or nullopt.
  static std::optional<CampaignRecord> find(Impl& impl, std::int64_t id) {
    Query q(impl.db, "SELECT " DEM_CAMPAIGN_COLUMNS " FROM campaigns WHERE id = ?1");
    q.i64(1, id);
    if (!q.step()) return std::nullopt;
    return campaign_from_row(q);
  }
  /// The campaign row; NotFound when there is none.
  static CampaignRecord load(Impl& impl, std::int64_t id) {
    auto r = find(impl, id);
    if (!r) throw RequestError(Code::NotFound, "campaign " + std::to_string(id) + " not found");
    return *std::move(r);
  }
  /// The jobs of campaign `id`'s candidates (every replicate), or of candidate `index` alone.
  static std::vector<std::int64_t> jobs(Impl& impl, std::int64_t id, std::optional<int> index = std::nullopt) {
    std::vector<std::int64_t> out;
    Query q(impl.db,
            "SELECT job_id FROM campaign_candidates WHERE campaign_id = ?1 AND (?2 IS NULL OR idx = ?2) "
            "UNION ALL SELECT job_id FROM campaign_replicates WHERE campaign_id = ?1 AND (?2 IS NULL OR idx = ?2)");
    q.i64(1, id);
    if (index) {
      q.i64(2, *index);
    } else {
      q.null(2);
    }
    while (q.step()) out.push_back(q.col_i64(0));
    return out;
  }
  /// Cancels the unfinished ones of `jobs` for `why`, then the bounds and preparation jobs made for
  /// them alone ("no longer needed: <whose>").
  static void cancel_jobs(Impl& impl, const std::vector<std::int64_t>& jobs, const std::string& why,
                          const std::string& whose, std::int64_t now, Impl::Effects& fx) {
    for (std::int64_t job : jobs) {
      const Impl::LeaseRow row = impl.lease_row(job);
      if (!is_terminal(row.state)) impl.cancel_unfinished(job, row, why, now, fx);
    }
    for (std::int64_t job : jobs) impl.cancel_unneeded_dependency(job, "no longer needed: " + whose, now, fx);
  }
  static void load_candidates(Impl& impl, CampaignRecord& r) {
    r.candidates.clear();
    Query q(impl.db, "SELECT idx, round, step, params, job_id FROM campaign_candidates WHERE campaign_id = ?1 ORDER BY idx");
    q.i64(1, r.id);
    while (q.step()) {
      v1::CampaignCandidate& c = r.candidates.emplace_back();
      c.set_index(static_cast<std::int32_t>(q.col_i64(0)));
      c.set_round(static_cast<std::int32_t>(q.col_i64(1)));
      c.set_step(static_cast<v1::CalibrationStep>(q.col_i64(2)));
      *c.mutable_params() = parse<v1::ModelParameters>(q.col_blob(3), "campaign candidate", r.id);
      c.set_job_id(q.col_i64(4));
    }
    // Replicates 1, 2, ... (replicate 0 is the candidate's job).
    std::map<std::int32_t, std::vector<std::int64_t>> more;
    {
      Query m(impl.db, "SELECT idx, job_id FROM campaign_replicates WHERE campaign_id = ?1 ORDER BY idx, replicate");
      m.i64(1, r.id);
      while (m.step()) more[static_cast<std::int32_t>(m.col_i64(0))].push_back(m.col_i64(1));
    }
    std::map<std::int32_t, v1::CandidateEarlyStop> stops;
    {
      Query m(impl.db, "SELECT idx, bound, reason, experiment_bounds FROM campaign_early_stops WHERE campaign_id = ?1");
      m.i64(1, r.id);
      while (m.step()) {
        v1::CandidateEarlyStop& e = stops[static_cast<std::int32_t>(m.col_i64(0))];
        if (!m.col_null(3)) e = parse<v1::CandidateEarlyStop>(m.col_blob(3), "campaign early stop", r.id);
        e.set_bound(m.col_f64(1));
        e.set_reason(m.col_text(2));
      }
    }
    // Job k * R + r of a candidate is its replicate r at experiment k (schema 10's comment).
    const std::vector<std::string> experiments = campaign_experiment_names(r.spec);
    const int per_experiment = std::max(1, r.spec.settings().replicates());
    for (v1::CampaignCandidate& c : r.candidates) {
      if (const auto it = stops.find(c.index()); it != stops.end()) *c.mutable_early_stop() = it->second;
      std::vector<std::int64_t> jobs{c.job_id()};
      if (const auto it = more.find(c.index()); it != more.end()) jobs.insert(jobs.end(), it->second.begin(), it->second.end());
      for (std::size_t i = 0; i < jobs.size(); ++i) {
        const v1::Job job = impl.load(jobs[i]);
        v1::CampaignReplicate& w = *c.add_replicates();
        w.set_replicate(static_cast<std::int32_t>(i) % per_experiment);
        w.set_experiment(static_cast<std::int32_t>(i) / per_experiment);
        w.set_seed(job.spec().sample().seed());
        w.set_job_id(jobs[i]);
        w.set_job_state(job.state());
        if (job.state() == v1::JOB_STATE_SUCCEEDED) *w.mutable_macro() = job.macro();
        w.set_error(job.error());
      }
      campaign_candidate_summary(c, experiments);
    }
  }
};

CampaignRecord Store::create_campaign(const v1::CampaignSpec& spec, const std::string& owner, std::int64_t now) {
  return impl_->write([&](Impl::Effects& fx) {
    for (const std::string& name : campaign_experiment_names(spec)) {
      Query q(impl_->db, "SELECT 1 FROM experiments WHERE name = ?1");
      q.text(1, name);
      if (!q.step()) throw RequestError(Code::NotFound, "experiment " + shown_text(name) + " not found");
    }
    Query q(impl_->db,
            "INSERT INTO campaigns (experiment, spec, state, owner, create_time_ms) VALUES (?1, ?2, ?3, ?4, ?5)");
    q.text(1, spec.experiment()).blob(2, serialize(spec)).i64(3, v1::CAMPAIGN_STATE_RUNNING).text(4, owner).i64(5, now);
    q.run();
    const std::int64_t id = impl_->db.last_insert_rowid();
    CampaignRecord r = *CampaignRows::find(*impl_, id);
    fx.log.push_back("campaign " + std::to_string(id) + " started on experiment \"" + spec.experiment() + "\"");
    return r;
  });
}

CampaignRecord Store::campaign(std::int64_t id) {
  std::lock_guard lock(impl_->mu);
  CampaignRecord r = CampaignRows::load(*impl_, id);
  CampaignRows::load_candidates(*impl_, r);
  return r;
}

std::vector<CampaignRecord> Store::list_campaigns() {
  std::vector<CampaignRecord> out;
  std::lock_guard lock(impl_->mu);
  Query q(impl_->db, "SELECT " DEM_CAMPAIGN_COLUMNS " FROM campaigns ORDER BY id");
  while (q.step()) out.push_back(campaign_from_row(q));
  for (CampaignRecord& r : out) CampaignRows::load_candidates(*impl_, r);
  return out;
}

std::vector<std::int64_t> Store::running_campaigns() {
  std::vector<std::int64_t> out;
  std::lock_guard lock(impl_->mu);
  Query q(impl_->db, "SELECT id FROM campaigns WHERE state = ?1 ORDER BY id");
  q.i64(1, v1::CAMPAIGN_STATE_RUNNING);
  while (q.step()) out.push_back(q.col_i64(0));
  return out;
}

bool Store::add_campaign_round(std::int64_t id, int known_candidates, const std::vector<CampaignRoundEntry>& round,
                               std::int64_t now) {
  for (const CampaignRoundEntry& e : round) {
    validate_submission(e.spec, campaign_sweep(id), impl_->options.limits);
    for (const v1::JobSpec& s : e.replicates) validate_submission(s, campaign_sweep(id), impl_->options.limits);
  }
  return impl_->write([&](Impl::Effects& fx) {
    const CampaignRecord r = CampaignRows::load(*impl_, id);
    std::int64_t have = 0;
    {
      Query q(impl_->db, "SELECT count(*) FROM campaign_candidates WHERE campaign_id = ?1");
      q.i64(1, id);
      have = q.step() ? q.col_i64(0) : 0;
    }
    if (r.state != v1::CAMPAIGN_STATE_RUNNING || have != known_candidates) return false;  // nothing written
    const int number = r.rounds + 1;
    int idx = known_candidates;
    // Whether a quota refusal may pass later is decided here, in the transaction that refused: only
    // while the owner has other unfinished jobs, which may end. (Asked afterwards, the answer could
    // come after they had ended, and a round that would then fit was failed for good.)
    const std::int64_t others = impl_->unfinished_jobs(r.owner);
    try {
      for (const CampaignRoundEntry& e : round) {
        const std::int64_t job = impl_->submit_in(e.spec, campaign_sweep(id), r.owner, now, fx);
        Query q(impl_->db,
                "INSERT INTO campaign_candidates (campaign_id, idx, round, step, params, job_id) "
                "VALUES (?1, ?2, ?3, ?4, ?5, ?6)");
        q.i64(1, id).i64(2, idx).i64(3, number).i64(4, e.step).blob(5, serialize(e.params)).i64(6, job).run();
        for (std::size_t k = 0; k < e.replicates.size(); ++k) {
          const std::int64_t rj = impl_->submit_in(e.replicates[k], campaign_sweep(id), r.owner, now, fx);
          Query qr(impl_->db, "INSERT INTO campaign_replicates (campaign_id, idx, replicate, job_id) VALUES (?1, ?2, ?3, ?4)");
          qr.i64(1, id).i64(2, idx).i64(3, static_cast<std::int64_t>(k + 1)).i64(4, rj).run();
        }
        ++idx;
      }
    } catch (const RequestError& e) {
      if (!e.passes_later() || others > 0) throw;
      throw RequestError(e.code(), e.what(), e.violation());  // no other job to end: final
    }
    Query u(impl_->db, "UPDATE campaigns SET rounds = ?2, message = '' WHERE id = ?1");
    u.i64(1, id).i64(2, number).run();
    const std::size_t per = round.empty() ? 1 : 1 + round.front().replicates.size();
    fx.log.push_back("campaign " + std::to_string(id) + ": round " + std::to_string(number) + " submitted (" +
                     std::to_string(round.size()) + " candidates" +
                     (per > 1 ? ", " + std::to_string(per) + " replicates each" : std::string()) + ")");
    return true;
  });
}

bool Store::stop_campaign_candidate(std::int64_t id, int index, const v1::CandidateEarlyStop& stop,
                                    std::int64_t now) {
  const std::string& reason = stop.reason();
  return impl_->write([&](Impl::Effects& fx) {
    const CampaignRecord r = CampaignRows::load(*impl_, id);
    if (r.state != v1::CAMPAIGN_STATE_RUNNING) return false;
    const std::vector<std::int64_t> jobs = CampaignRows::jobs(*impl_, id, index);
    if (jobs.empty())
      throw RequestError(Code::NotFound, "campaign " + std::to_string(id) + " has no candidate " + std::to_string(index));
    Query ins(impl_->db,
              "INSERT OR IGNORE INTO campaign_early_stops (campaign_id, idx, bound, reason, stop_time_ms, experiment_bounds) "
              "VALUES (?1, ?2, ?3, ?4, ?5, ?6)");
    ins.i64(1, id).i64(2, index).f64(3, stop.bound()).text(4, reason).i64(5, now);
    if (stop.experiment_bounds_size() > 0) {
      v1::CandidateEarlyStop bounds;
      *bounds.mutable_experiment_bounds() = stop.experiment_bounds();
      ins.blob(6, serialize(bounds));
    } else {
      ins.null(6);
    }
    ins.run();
    if (ins.changes() == 0) return false;  // recorded before
    const std::string why = "stopped early: " + reason;
    CampaignRows::cancel_jobs(*impl_, jobs, why,
                              "campaign " + std::to_string(id) + " candidate " + std::to_string(index) + " stopped early",
                              now, fx);
    fx.log.push_back("campaign " + std::to_string(id) + ": candidate " + std::to_string(index) + " " + why);
    return true;
  });
}

bool Store::note_campaign(std::int64_t id, const std::string& message) {
  return impl_->write([&](Impl::Effects& fx) {
    Query u(impl_->db, "UPDATE campaigns SET message = ?2 WHERE id = ?1 AND state = ?3 AND message != ?2");
    u.i64(1, id).text(2, message).i64(3, v1::CAMPAIGN_STATE_RUNNING).run();
    if (u.changes() == 0) return false;
    fx.log.push_back("campaign " + std::to_string(id) + ": " + message);
    return true;
  });
}

bool Store::finish_campaign(std::int64_t id, v1::CampaignState state, const std::string& message, std::int64_t now) {
  return impl_->write([&](Impl::Effects& fx) {
    Query u(impl_->db, "UPDATE campaigns SET state = ?2, message = ?3, end_time_ms = ?4 WHERE id = ?1 AND state = ?5");
    u.i64(1, id).i64(2, state).text(3, message).i64(4, now).i64(5, v1::CAMPAIGN_STATE_RUNNING).run();
    if (u.changes() == 0) return false;  // not RUNNING: nothing written
    fx.log.push_back("campaign " + std::to_string(id) + " " + (state == v1::CAMPAIGN_STATE_SUCCEEDED ? "succeeded" : "failed") +
                     ": " + message);
    return true;
  });
}

CampaignRecord Store::cancel_campaign(std::int64_t id, const Caller& by, std::int64_t now) {
  return impl_->write([&](Impl::Effects& fx) {
    const CampaignRecord found = CampaignRows::load(*impl_, id);
    require_owner(by, found.owner, "campaign " + std::to_string(id));
    if (found.state != v1::CAMPAIGN_STATE_RUNNING)
      throw RequestError(Code::FailedPrecondition, "campaign " + std::to_string(id) + " has already ended");
    Query u(impl_->db, "UPDATE campaigns SET state = ?2, message = ?3, end_time_ms = ?4 WHERE id = ?1");
    u.i64(1, id).i64(2, v1::CAMPAIGN_STATE_CANCELLED).text(3, "cancelled by user").i64(4, now).run();
    CampaignRows::cancel_jobs(*impl_, CampaignRows::jobs(*impl_, id), "campaign cancelled",
                              "campaign " + std::to_string(id) + " cancelled", now, fx);
    CampaignRecord r = *CampaignRows::find(*impl_, id);
    CampaignRows::load_candidates(*impl_, r);
    fx.log.push_back("campaign " + std::to_string(id) + " cancelled");
    return r;
  });
}

}  // namespace dem::server
