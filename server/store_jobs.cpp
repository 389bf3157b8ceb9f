// The job state machine: submitting (quotas, sweeps, the dependency on porosity bounds or a shared
// prepared sample), queueing the jobs that wait once their dependency succeeds, failing them when it
// does not, ending and requeueing jobs, cancelling, and the owner rules of submit and cancel.
#include <iostream>

#include "bounds_key.hpp"
#include "convert.hpp"
#include "store_impl.hpp"
#include "store_rows.hpp"
#include "submission.hpp"

namespace dem::server {

namespace {

void give_bounds(v1::JobSpec& spec, const v1::PorosityBounds& bounds) {
  *spec.mutable_bounds() = bounds;
  spec.set_bounds_given(false);
}

}  // namespace

bool is_terminal(v1::JobState state) {
  return state == v1::JOB_STATE_SUCCEEDED || state == v1::JOB_STATE_FAILED || state == v1::JOB_STATE_CANCELLED;
}

bool is_dependency_kind(v1::JobKind kind) {
  return kind == v1::JOB_KIND_POROSITY_BOUNDS || kind == v1::JOB_KIND_PREPARATION;
}

std::int64_t Store::Impl::insert_job(const v1::JobSpec& spec, v1::JobState state, const std::string& sweep,
                                     std::int64_t depends_on, const std::string& key, const std::string& owner,
                                     std::int64_t now) {
  Query q(db,
          "INSERT INTO jobs (kind, state, spec, sweep, depends_on, bounds_key, create_time_ms, owner) "
          "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)");
  q.text(8, owner);
  q.i64(1, spec.kind()).i64(2, state).blob(3, serialize(spec)).text_or_null(4, sweep);
  if (depends_on > 0) {
    q.i64(5, depends_on);
  } else {
    q.null(5);
  }
  q.text_or_null(6, key).i64(7, now).run();
  return db.last_insert_rowid();
}

std::int64_t Store::Impl::unfinished_jobs(const std::string& owner) {
  Query q(db, "SELECT count(*) FROM jobs WHERE owner = ?1 AND state IN (?2, ?3, ?4)");
  q.text(1, owner).i64(2, v1::JOB_STATE_WAITING).i64(3, v1::JOB_STATE_QUEUED).i64(4, v1::JOB_STATE_RUNNING);
  return q.step() ? q.col_i64(0) : 0;
}

std::int64_t Store::Impl::submit_in(const v1::JobSpec& spec_in, const std::string& sweep, const std::string& owner,
                                    std::int64_t now, Effects& fx) {
  const SubmissionLimits& limits = options.limits;
  v1::JobSpec spec = spec_in;
  // Quotas inside the transaction, so that concurrent submissions cannot both pass the count.
  {
    const std::int64_t n = unfinished_jobs(owner);
    if (n >= limits.max_unfinished_per_owner)
      throw RequestError(Code::ResourceExhausted,
                         "unfinished jobs of " + (owner.empty() ? std::string("this server") : "token " + owner) +
                             " = " + std::to_string(n) + ": allowed at most " +
                             std::to_string(limits.max_unfinished_per_owner) +
                             " waiting, queued or running (--max-unfinished-per-token)")
          .may_pass_later();
  }
  if (!sweep.empty()) {
    Query q(db, "SELECT count(*) FROM jobs WHERE sweep = ?1");
    q.text(1, sweep);
    const std::int64_t n = q.step() ? q.col_i64(0) : 0;
    if (n >= limits.max_sweep_jobs)
      throw RequestError(Code::ResourceExhausted, "sweep \"" + sweep + "\" has " + std::to_string(n) +
                                                      " jobs: allowed at most " +
                                                      std::to_string(limits.max_sweep_jobs) + " (--max-sweep-jobs)");
  }
  if (!sweep.empty()) {
    Query q(db, "INSERT INTO sweeps (name, create_time_ms) VALUES (?1, ?2) ON CONFLICT (name) DO NOTHING");
    q.text(1, sweep).i64(2, now).run();
  }
  return insert_resolved(spec, sweep, owner, now, fx);
}

std::int64_t Store::Impl::insert_resolved(v1::JobSpec spec, const std::string& sweep, const std::string& owner,
                                          std::int64_t now, Effects& fx) {
  const Resolved r = resolve(spec, owner, now, fx);
  const std::int64_t id = insert_job(spec, r.state, sweep, r.depends_on, r.key, owner, now);
  fx.touched(id);
  if (r.state == v1::JOB_STATE_QUEUED) fx.change.queued = true;
  fx.log.push_back(job_label(id, spec.kind()) + " submitted: " + wire::state_name(r.state) + r.note);
  return id;
}

Store::Impl::Resolved Store::Impl::resolve(v1::JobSpec& spec, const std::string& owner, std::int64_t now, Effects& fx) {
  Resolved r;
  if (spec.kind() == v1::JOB_KIND_POROSITY_BOUNDS) {
    r.key = bounds_key(spec);
  } else if (shares_prepared_sample(spec)) {
    r.key = prepared_key(spec);
    if (const std::int64_t p = cached_preparation(r.key)) {
      give_prepared_sample(spec, p);
      r.note = " (prepared sample of job " + std::to_string(p) + ")";
    } else {
      wait_for(r, v1::JOB_KIND_PREPARATION, r.key, preparation_job_spec(spec), owner, now, fx);
    }
  } else if (needs_bounds(spec)) {
    const std::string key = bounds_key(spec);
    r.key = spec.kind() == v1::JOB_KIND_PREPARATION ? prepared_key(spec) : key;
    if (auto cached = cached_bounds(key)) {
      give_bounds(spec, *cached);
      r.note = " (cached porosity bounds)";
    } else {
      wait_for(r, v1::JOB_KIND_POROSITY_BOUNDS, key, bounds_job_spec(spec), owner, now, fx);
    }
  }
  return r;
}

void Store::Impl::wait_for(Resolved& r, v1::JobKind kind, const std::string& key, const v1::JobSpec& dependency,
                           const std::string& owner, std::int64_t now, Effects& fx) {
  r.depends_on = active_job(key, kind);
  if (r.depends_on == 0) {
    r.depends_on = insert_resolved(dependency, {}, owner, now, fx);
    Query u(db, "UPDATE jobs SET server_made = 1 WHERE id = ?1");
    u.i64(1, r.depends_on).run();
  }
  r.state = v1::JOB_STATE_WAITING;
  r.note = std::string(" for ") + kind_text(kind) + " job " + std::to_string(r.depends_on);
}

std::optional<v1::PorosityBounds> Store::Impl::cached_bounds(const std::string& key) {
  v1::PorosityBounds b;
  std::int64_t job = 0;
  {
    Query q(db, "SELECT bounds, job_id FROM bounds_cache WHERE key = ?1");
    q.text(1, key);
    if (!q.step()) return std::nullopt;
    job = q.col_i64(1);
    b = parse<v1::PorosityBounds>(q.col_blob(0), "cached bounds", job);
  }
  try {
    validate_bounds(b);
  } catch (const RequestError& e) {
    std::cerr << "dem-server: cached porosity bounds of job " << job << " evicted: " << e.what() << std::endl;
    Query d(db, "DELETE FROM bounds_cache WHERE key = ?1");
    d.text(1, key).run();
    return std::nullopt;
  }
  return b;
}

std::int64_t Store::Impl::cached_preparation(const std::string& key) {
  Query q(db,
          "SELECT p.job_id FROM prepared_samples p JOIN jobs j ON j.id = p.job_id "
          "WHERE p.key = ?1 AND j.state = ?2 ORDER BY p.job_id LIMIT 1");
  q.text(1, key).i64(2, v1::JOB_STATE_SUCCEEDED);
  return q.step() ? q.col_i64(0) : 0;
}

void Store::Impl::give_prepared_sample(v1::JobSpec& spec, std::int64_t p) {
  give_bounds(spec, spec_of(p).bounds());
  spec.set_prepared_sample_job(p);
}

std::int64_t Store::Impl::active_job(const std::string& key, v1::JobKind kind) {
  Query q(db,
          "SELECT id FROM jobs WHERE bounds_key = ?1 AND kind = ?2 AND state IN (?3, ?4, ?5) "
          "ORDER BY id LIMIT 1");
  q.text(1, key).i64(2, kind);
  q.i64(3, v1::JOB_STATE_WAITING).i64(4, v1::JOB_STATE_QUEUED).i64(5, v1::JOB_STATE_RUNNING);
  return q.step() ? q.col_i64(0) : 0;
}

std::vector<std::int64_t> Store::Impl::waiting_dependents(std::int64_t dependency) {
  std::vector<std::int64_t> ids;
  Query q(db, "SELECT id FROM jobs WHERE depends_on = ?1 AND state = ?2 ORDER BY id");
  q.i64(1, dependency).i64(2, v1::JOB_STATE_WAITING);
  while (q.step()) ids.push_back(q.col_i64(0));
  return ids;
}

void Store::Impl::resolve_dependents(std::int64_t job, v1::JobKind kind, const v1::PorosityBounds& bounds,
                                     std::int64_t now, Effects& fx) {
  std::string what;
  if (kind == v1::JOB_KIND_POROSITY_BOUNDS) {
    const std::string key = spec_key(job);
    if (!key.empty()) {
      Query q(db,
              "INSERT INTO bounds_cache (key, job_id, bounds, create_time_ms) VALUES (?1, ?2, ?3, ?4) "
              "ON CONFLICT (key) DO NOTHING");
      q.text(1, key).i64(2, job).blob(3, serialize(bounds)).i64(4, now).run();
    }
    what = "porosity bounds from job ";
  } else {
    what = "prepared sample of job ";
  }
  for (std::int64_t id : waiting_dependents(job)) {
    v1::JobSpec spec = spec_of(id);
    if (kind == v1::JOB_KIND_POROSITY_BOUNDS) {
      give_bounds(spec, bounds);
    } else {
      give_prepared_sample(spec, job);
    }
    Query u(db, "UPDATE jobs SET spec = ?2, state = ?3 WHERE id = ?1");
    u.i64(1, id).blob(2, serialize(spec)).i64(3, v1::JOB_STATE_QUEUED).run();
    fx.touched(id);
    fx.change.queued = true;
    fx.log.push_back(job_label(id, spec.kind()) + " queued: " + what + std::to_string(job));
  }
}

void Store::Impl::fail_dependents(std::int64_t dependency, const std::string& error, std::int64_t now, Effects& fx) {
  for (std::int64_t id : waiting_dependents(dependency)) {
    {  // reset before the recursion reuses the statement
      Query u(db, "UPDATE jobs SET state = ?2, error = ?3, end_time_ms = ?4 WHERE id = ?1");
      u.i64(1, id).i64(2, v1::JOB_STATE_FAILED).text(3, error).i64(4, now).run();
    }
    fx.touched(id);
    fx.log.push_back("job " + std::to_string(id) + " failed: " + error);
    const v1::JobKind kind = spec_of(id).kind();
    if (is_dependency_kind(kind)) fail_dependents(id, std::string(kind_text(kind)) + " job " + std::to_string(id) +
                                                          " failed: " + error, now, fx);
  }
}

void Store::Impl::end_unsuccessfully(std::int64_t id, v1::JobKind kind, v1::JobState state, const std::string& error,
                                     std::int64_t now, Effects& fx) {
  Query u(db,
          "UPDATE jobs SET state = ?2, error = ?3, end_time_ms = ?4, lease_deadline_ms = NULL WHERE id = ?1");
  u.i64(1, id).i64(2, state).text(3, error).i64(4, now).run();
  drop_checkpoint(id);
  fx.touched(id);
  fx.log.push_back(job_label(id, kind) + (state == v1::JOB_STATE_CANCELLED ? " cancelled: " : " failed: ") + error);
  if (is_dependency_kind(kind)) {
    drop_prepared_sample(id);  // uploaded before the job failed: no result, never shared
    const std::string why = std::string(kind_text(kind)) + " job " + std::to_string(id) +
                            (state == v1::JOB_STATE_CANCELLED ? " was cancelled" : " failed: " + error);
    fail_dependents(id, why, now, fx);
  }
}

void Store::Impl::requeue(std::int64_t id, v1::JobKind kind, const std::string& why, Effects& fx) {
  Query u(db, "UPDATE jobs SET state = ?2 WHERE id = ?1");
  u.i64(1, id).i64(2, v1::JOB_STATE_QUEUED).run();
  fx.touched(id);
  fx.change.queued = true;
  fx.log.push_back(job_label(id, kind) + " " + why);
}

void Store::Impl::cancel_unfinished(std::int64_t id, const LeaseRow& row, const std::string& why, std::int64_t now,
                                    Effects& fx) {
  if (row.state == v1::JOB_STATE_RUNNING) {
    if (row.cancel_requested) return;  // the first reason stays
    Query u(db, "UPDATE jobs SET cancel_requested = 1, cancel_reason = ?2 WHERE id = ?1");
    u.i64(1, id).text(2, why).run();
    fx.touched(id);
    fx.log.push_back(job_label(id, row.kind) + ": cancel requested");
  } else {
    end_unsuccessfully(id, row.kind, v1::JOB_STATE_CANCELLED, why, now, fx);
  }
}

void Store::Impl::cancel_unneeded_dependency(std::int64_t job, const std::string& why, std::int64_t now, Effects& fx) {
  for (std::int64_t id = job; id > 0;) {
    std::int64_t dep = 0;
    {
      Query q(db, "SELECT depends_on FROM jobs WHERE id = ?1");
      q.i64(1, id);
      if (q.step()) dep = q.col_i64(0);
    }
    if (dep <= 0) return;
    {
      // Only one the server made for others, that nothing unfinished still waits for.
      Query q(db,
              "SELECT (SELECT server_made FROM jobs WHERE id = ?1), "
              "(SELECT count(*) FROM jobs WHERE depends_on = ?1 AND state IN (?2, ?3, ?4))");
      q.i64(1, dep).i64(2, v1::JOB_STATE_WAITING).i64(3, v1::JOB_STATE_QUEUED).i64(4, v1::JOB_STATE_RUNNING);
      if (!q.step() || q.col_i64(0) != 1 || q.col_i64(1) != 0) return;
    }
    const LeaseRow row = lease_row(dep);
    if (is_terminal(row.state)) return;
    cancel_unfinished(dep, row, why, now, fx);
    id = dep;
  }
}

void Store::Impl::require_job_owner(std::int64_t id, const Caller& by) {
  if (by.acts_on_all) return;
  const std::string job = "job " + std::to_string(id);
  {
    Query q(db, "SELECT owner FROM jobs WHERE id = ?1");
    q.i64(1, id);
    if (!q.step()) throw not_found(id);
    require_owner(by, q.col_text(0), job);
  }
  Query q(db, "SELECT count(*) FROM jobs WHERE depends_on = ?1 AND owner != ?2 AND state = ?3");
  q.i64(1, id).text(2, by.name).i64(3, v1::JOB_STATE_WAITING);
  const std::int64_t others = q.step() ? q.col_i64(0) : 0;
  if (others > 0)
    throw RequestError(Code::PermissionDenied, job + " is shared: " + std::to_string(others) +
                                                   " waiting job(s) of other tokens depend on it, so token '" +
                                                   by.name + "' may not cancel it (an admin token may)");
}

void Store::Impl::require_sweep_owner(const std::string& sweep, const Caller& by) {
  if (by.acts_on_all) return;
  const std::string what = "sweep \"" + sweep + "\"";
  if (const std::optional<std::int64_t> campaign = campaign_of_sweep(sweep)) {
    Query q(db, "SELECT owner FROM campaigns WHERE id = ?1");
    q.i64(1, *campaign);
    if (q.step()) return require_owner(by, q.col_text(0), what);
  }
  Query q(db, "SELECT owner FROM jobs WHERE sweep = ?1 ORDER BY id LIMIT 1");
  q.text(1, sweep);
  if (q.step()) require_owner(by, q.col_text(0), what);
}

v1::Job Store::submit(const v1::JobSpec& spec, const std::string& sweep, const Caller& by, std::int64_t now) {
  validate_submission(spec, sweep, impl_->options.limits);
  return impl_->write([&](Impl::Effects& fx) {
    if (!sweep.empty()) impl_->require_sweep_owner(sweep, by);
    return impl_->load(impl_->submit_in(spec, sweep, by.name, now, fx));
  });
}

v1::Job Store::cancel(std::int64_t id, const Caller& by, std::int64_t now) {
  return impl_->write([&](Impl::Effects& fx) {
    const Impl::LeaseRow row = impl_->lease_row(id);
    impl_->require_job_owner(id, by);
    switch (row.state) {
      case v1::JOB_STATE_WAITING:
      case v1::JOB_STATE_QUEUED:
      case v1::JOB_STATE_RUNNING:
        impl_->cancel_unfinished(id, row, kUserCancel, now, fx);
        break;
      case v1::JOB_STATE_SUCCEEDED:
        throw RequestError(Code::FailedPrecondition, "job " + std::to_string(id) + " has already succeeded");
      case v1::JOB_STATE_FAILED:
        throw RequestError(Code::FailedPrecondition, "job " + std::to_string(id) + " has already failed");
      case v1::JOB_STATE_CANCELLED:
        throw RequestError(Code::FailedPrecondition, "job " + std::to_string(id) + " has already been cancelled");
      default:
        throw StoreError("job " + std::to_string(id) + " has an unknown state " + std::to_string(row.state));
    }
    return impl_->load(id);
  });
}

}  // namespace dem::server
