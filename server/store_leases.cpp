// Leases: a worker takes the oldest queued job, reports samples and progress under its lease (each
// report renews it), completes, fails or hands the job back; leases that were not renewed expire.
#include <cstdio>
#include <mutex>
#include <random>

#include "store_impl.hpp"
#include "store_rows.hpp"
#include "submission.hpp"

namespace dem::server {

namespace {

std::string new_lease_id() {
  static std::mutex mu;
  static std::random_device device;
  std::lock_guard lock(mu);
  std::string id;
  char buf[9];
  for (int i = 0; i < 4; ++i) {
    std::snprintf(buf, sizeof buf, "%08x", static_cast<unsigned>(device()));
    id += buf;
  }
  return id;
}

}  // namespace

Store::Impl::LeaseRow Store::Impl::lease_row(std::int64_t id) {
  Query q(db,
          "SELECT state, kind, coalesce(lease_id, ''), cancel_requested, "
          "(SELECT coalesce(max(seq), 0) FROM samples WHERE samples.job_id = jobs.id), "
          "coalesce(cancel_reason, ?2) FROM jobs WHERE id = ?1");
  q.i64(1, id).text(2, kUserCancel);
  if (!q.step()) throw not_found(id);
  return {static_cast<v1::JobState>(q.col_i64(0)), static_cast<v1::JobKind>(q.col_i64(1)), q.col_text(2),
          q.col_i64(3) != 0, q.col_i64(4), q.col_text(5)};
}

void Store::Impl::require_current(const LeaseRow& row, const std::string& lease_id, std::int64_t id) {
  if (row.state != v1::JOB_STATE_RUNNING || row.lease_id.empty() || row.lease_id != lease_id)
    throw RequestError(Code::FailedPrecondition,
                       "lease " + lease_id + " is not current for job " + std::to_string(id));
}

Store::Impl::LeaseRow Store::Impl::current_lease(std::int64_t id, const std::string& lease_id) {
  LeaseRow row = lease_row(id);
  require_current(row, lease_id, id);
  return row;
}

std::int64_t Store::Impl::renew_lease(std::int64_t id, std::int64_t now) {
  const std::int64_t deadline = now + options.lease_timeout_ms;
  Query q(db, "UPDATE jobs SET lease_deadline_ms = ?2 WHERE id = ?1");
  q.i64(1, id).i64(2, deadline).run();
  return deadline;
}

std::int64_t Store::Impl::sample_step(std::int64_t id, std::int64_t seq) {
  Query q(db, "SELECT data FROM samples WHERE job_id = ?1 AND seq = ?2");
  q.i64(1, id).i64(2, seq);
  if (!q.step()) throw StoreError("sample " + std::to_string(seq) + " of job " + std::to_string(id) + " missing");
  return parse<v1::Sample>(q.col_blob(0), "sample", id).step();
}

std::optional<LeaseGrant> Store::lease(const std::string& worker, std::int64_t now) {
  return impl_->write([&](Impl::Effects& fx) -> std::optional<LeaseGrant> {
    std::int64_t id = 0;
    {
      Query q(impl_->db, "SELECT id FROM jobs WHERE state = ?1 ORDER BY id LIMIT 1");
      q.i64(1, v1::JOB_STATE_QUEUED);
      if (q.step()) id = q.col_i64(0);
    }
    if (id == 0) return std::nullopt;
    LeaseGrant grant;
    grant.lease_id = new_lease_id();
    grant.deadline_ms = now + impl_->options.lease_timeout_ms;
    Query u(impl_->db,
            "UPDATE jobs SET state = ?2, attempt = attempt + 1, lease_id = ?3, worker = ?4, lease_deadline_ms = ?5, "
            "cancel_requested = 0, cancel_reason = NULL, start_time_ms = CASE WHEN start_time_ms = 0 THEN ?6 ELSE start_time_ms END "
            "WHERE id = ?1");
    u.i64(1, id).i64(2, v1::JOB_STATE_RUNNING).text(3, grant.lease_id).text(4, worker);
    u.i64(5, grant.deadline_ms).i64(6, now).run();
    grant.job = impl_->load(id);
    fx.touched(id);
    fx.log.push_back(job_label(id, grant.job.spec().kind()) + " running: attempt " +
                     std::to_string(grant.job.attempt()) + " on " + worker);
    return grant;
  });
}

ReportReply Store::report(const v1::ReportRequest& request, std::int64_t now) {
  const std::int64_t id = request.job_id();
  ReportReply reply;
  // Why the worker's report was refused, if it was: the job's failure is committed, then this throws.
  const std::string refused = impl_->write([&](Impl::Effects& fx) {
    const Impl::LeaseRow row = impl_->current_lease(id, request.lease_id());
    // First every check, then the writes: a refused report leaves nothing of itself.
    std::string refused;
    std::vector<const v1::Sample*> fresh;  // not stored yet (a resumed stream sends some again)
    try {
      std::int64_t max_seq = row.max_seq;
      std::optional<std::int64_t> previous_step;  // of sample max_seq, read when a new sample needs it
      for (int k = 0; k < request.samples_size(); ++k) {
        const v1::Sample& s = request.samples(k);
        if (s.seq() < 1)
          throw RequestError(Code::InvalidArgument, "samples.seq = " + std::to_string(s.seq()) + " for job " +
                                                        std::to_string(id) + ": allowed >= 1");
        if (s.seq() > max_seq + 1)
          throw RequestError(Code::FailedPrecondition, "sample seq " + std::to_string(s.seq()) + " of job " +
                                                           std::to_string(id) + " leaves a gap: expected at most " +
                                                           std::to_string(max_seq + 1));
        if (s.seq() <= max_seq) continue;
        if (!previous_step) previous_step = max_seq > 0 ? impl_->sample_step(id, max_seq) : -1;
        validate_sample(s, k, *previous_step);
        fresh.push_back(&s);
        max_seq = s.seq();
        previous_step = s.step();
      }
      if (request.has_progress()) validate_progress(request.progress());
    } catch (const RequestError& e) {
      if (e.code() != Code::InvalidArgument) throw;  // a gap: the stream's fault, the job goes on
      refused = e.what();
    }
    if (!refused.empty()) {
      // As a refused Complete: the attempt fails with the reason, and its waiting dependents with it.
      impl_->end_unsuccessfully(id, row.kind, v1::JOB_STATE_FAILED, "the worker's report was refused: " + refused, now,
                                fx);
      return refused;
    }
    for (const v1::Sample* s : fresh) {
      Query q(impl_->db, "INSERT INTO samples (job_id, seq, data) VALUES (?1, ?2, ?3)");
      q.i64(1, id).i64(2, s->seq()).blob(3, serialize(*s)).run();
    }
    if (request.has_progress()) {
      Query q(impl_->db, "UPDATE jobs SET progress = ?2 WHERE id = ?1");
      q.i64(1, id).blob(2, serialize(request.progress())).run();
    }
    reply.deadline_ms = impl_->renew_lease(id, now);
    reply.cancel = row.cancel_requested;
    fx.samples_received = request.samples_size();
    if (request.samples_size() > 0 || request.has_progress()) fx.touched(id);
    return refused;
  });
  if (!refused.empty())
    throw RequestError(Code::InvalidArgument, "Report of job " + std::to_string(id) + " refused: " + refused);
  return reply;
}

std::int64_t Store::samples_received() const { return impl_->samples_received.load(); }

void Store::complete(const v1::CompleteRequest& request, std::int64_t now) {
  const std::int64_t id = request.job_id();
  // Why the worker's result was refused, if it was: the job's failure is committed, then this throws.
  const std::string refused = impl_->write([&](Impl::Effects& fx) -> std::string {
    const Impl::LeaseRow row = impl_->lease_row(id);
    if (row.state == v1::JOB_STATE_SUCCEEDED && !row.lease_id.empty() && row.lease_id == request.lease_id())
      return {};  // a repeated Complete (the reply was lost): nothing to do
    Impl::require_current(row, request.lease_id(), id);
    std::string refused;
    try {
      validate_upload(request, row.kind);
    } catch (const RequestError& e) {
      refused = e.what();
    }
    if (!refused.empty()) {
      // Nothing of a refused result is stored or cached: the attempt fails with the reason, and so do
      // the jobs waiting for it (a later job of the same material starts a new bounds job).
      impl_->end_unsuccessfully(id, row.kind, v1::JOB_STATE_FAILED, "the worker's result was refused: " + refused,
                                now, fx);
      return refused;
    }
    if (row.kind == v1::JOB_KIND_PREPARATION && !impl_->has_prepared_sample(id))
      throw RequestError(Code::FailedPrecondition, "prepared sample: not stored for preparation job " +
                                                       std::to_string(id) +
                                                       ": send it (PutPreparedSample) before Complete");
    v1::CompleteRequest result;
    if (request.has_bounds()) *result.mutable_bounds() = request.bounds();
    if (request.has_macro()) *result.mutable_macro() = request.macro();
    result.set_porosity(request.porosity());
    result.set_rd_reached(request.rd_reached());
    result.set_rd_prepared(request.rd_prepared());
    result.set_rd_at_sigma3(request.rd_at_sigma3());
    *result.mutable_rd_attempts() = request.rd_attempts();
    *result.mutable_warnings() = request.warnings();
    {
      Query u(impl_->db,
              "UPDATE jobs SET state = ?2, end_time_ms = ?3, result_json = ?4, result = ?5, lease_deadline_ms = "
              "NULL, error = '' WHERE id = ?1");
      u.i64(1, id).i64(2, v1::JOB_STATE_SUCCEEDED).i64(3, now).text(4, request.result_json());
      u.blob(5, serialize(result)).run();
    }
    impl_->drop_checkpoint(id);
    fx.touched(id);
    fx.log.push_back(job_label(id, row.kind) + " succeeded");
    if (is_dependency_kind(row.kind)) impl_->resolve_dependents(id, row.kind, request.bounds(), now, fx);
    return {};
  });
  if (!refused.empty())
    throw RequestError(Code::InvalidArgument, "Complete of job " + std::to_string(id) + " refused: " + refused);
}

void Store::fail(const v1::FailRequest& request, std::int64_t now) {
  const std::int64_t id = request.job_id();
  impl_->write([&](Impl::Effects& fx) {
    const Impl::LeaseRow row = impl_->lease_row(id);
    if ((row.state == v1::JOB_STATE_FAILED || row.state == v1::JOB_STATE_CANCELLED) && !row.lease_id.empty() &&
        row.lease_id == request.lease_id())
      return;  // a repeated Fail
    Impl::require_current(row, request.lease_id(), id);
    if (request.cancelled()) {
      // On request: the same message as a cancel before the start. Otherwise the worker's reason.
      std::string why = row.cancel_requested ? row.cancel_reason : "cancelled by the worker";
      if (!row.cancel_requested && !request.error().empty()) why += ": " + request.error();
      impl_->end_unsuccessfully(id, row.kind, v1::JOB_STATE_CANCELLED, why, now, fx);
    } else {
      impl_->end_unsuccessfully(id, row.kind, v1::JOB_STATE_FAILED,
                                request.error().empty() ? "failed without a message" : request.error(), now, fx);
    }
  });
}

void Store::release(const v1::ReleaseJobRequest& request, std::int64_t now) {
  const std::int64_t id = request.job_id();
  impl_->write([&](Impl::Effects& fx) {
    const Impl::LeaseRow row = impl_->lease_row(id);
    if (row.state != v1::JOB_STATE_RUNNING && row.lease_id.empty())
      return;  // a repeated release (the reply was lost), or the lease expired meanwhile
    Impl::require_current(row, request.lease_id(), id);
    {
      Query u(impl_->db, "UPDATE jobs SET lease_id = NULL, lease_deadline_ms = NULL WHERE id = ?1");
      u.i64(1, id).run();
    }
    const std::string why = request.reason().empty() ? "handed back by its worker"
                                                     : "handed back by its worker: " + request.reason().substr(0, 200);
    if (row.cancel_requested) {
      impl_->end_unsuccessfully(id, row.kind, v1::JOB_STATE_CANCELLED, row.cancel_reason, now, fx);
    } else {
      impl_->requeue(id, row.kind, why, fx);
    }
  });
}

std::vector<std::int64_t> Store::expire_leases(std::int64_t now) {
  return impl_->write([&](Impl::Effects& fx) {
    struct Row {
      std::int64_t id;
      v1::JobKind kind;
      bool cancel;
      std::int64_t expiries;  // including this one
      std::string worker;
      std::string cancel_reason;
    };
    std::vector<Row> rows;
    {
      Query q(impl_->db,
              "SELECT id, kind, cancel_requested, lease_expiries + 1, worker, coalesce(cancel_reason, ?3) FROM jobs "
              "WHERE state = ?1 AND lease_deadline_ms < ?2 ORDER BY id");
      q.i64(1, v1::JOB_STATE_RUNNING).i64(2, now).text(3, kUserCancel);
      while (q.step())
        rows.push_back({q.col_i64(0), static_cast<v1::JobKind>(q.col_i64(1)), q.col_i64(2) != 0, q.col_i64(3),
                        q.col_text(4), q.col_text(5)});
    }
    std::vector<std::int64_t> expired;
    for (const Row& r : rows) {
      expired.push_back(r.id);
      fx.log.push_back("lease of job " + std::to_string(r.id) + " expired (" + std::to_string(r.expiries) +
                       (r.expiries == 1 ? " time)" : " times)"));
      {
        Query u(impl_->db,
                "UPDATE jobs SET lease_id = NULL, lease_deadline_ms = NULL, lease_expiries = ?2 WHERE id = ?1");
        u.i64(1, r.id).i64(2, r.expiries).run();
      }
      if (r.cancel) {
        impl_->end_unsuccessfully(r.id, r.kind, v1::JOB_STATE_CANCELLED, r.cancel_reason, now, fx);
      } else if (r.expiries >= impl_->options.max_lease_expiries) {
        impl_->end_unsuccessfully(r.id, r.kind, v1::JOB_STATE_FAILED,
                                  "its lease expired " + std::to_string(r.expiries) +
                                      " times (workers died or lost the server; last on " + r.worker + ")",
                                  now, fx);
      } else {
        impl_->requeue(r.id, r.kind, "queued again", fx);
      }
    }
    return expired;
  });
}

}  // namespace dem::server
