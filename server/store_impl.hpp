#pragma once
// The inside of Store, shared by the store's sources (one concern each: store.cpp opens it,
// store_queries.cpp reads, store_jobs.cpp the job state machine, store_leases.cpp leases and
// reports, store_blobs.cpp checkpoints, prepared samples and snapshots, store_campaigns.cpp
// experiments and campaigns): the connection, its lock, the one write path and the helpers that
// more than one concern uses. Not for code outside the store.
#include <atomic>
#include <mutex>
#include <optional>
#include <string>
#include <type_traits>
#include <vector>

#include "sqlite_db.hpp"
#include "store.hpp"

namespace dem::server {

using Code = RequestError::Code;  ///< the store's sources refuse with Code::NotFound, ...

/// The kind's name as core names it (dem::job_kind_name); "unknown" for a value no kind has.
const char* kind_text(v1::JobKind kind);
/// "job 7 (triaxial)": a job as log lines and messages name it.
std::string job_label(std::int64_t id, v1::JobKind kind);
/// NotFound: "job <id> not found".
RequestError not_found(std::int64_t id);
/// Jobs that other jobs wait for (depends_on), whose results the store caches.
bool is_dependency_kind(v1::JobKind kind);
/// A cancelled job's message when a user cancelled it (and a requested cancel stored without reason).
inline constexpr const char* kUserCancel = "cancelled by user";

struct Store::Impl {
  Impl(const std::string& path, StoreOptions opts) : options(std::move(opts)), db(path) {}

  StoreOptions options;
  std::mutex mu;
  Db db;
  /// Samples in accepted reports (Store::samples_received), counted at commit under `mu`.
  std::atomic<std::int64_t> samples_received{0};

  /// What one operation did, delivered after commit and unlock.
  struct Effects {
    Change change;
    std::vector<std::string> log;
    std::int64_t samples_received = 0;  // added to Impl::samples_received at commit
    void touched(std::int64_t id) { change.jobs.push_back(id); }
  };

  /// The one way to change the store: `body(fx)` runs under the lock in one BEGIN IMMEDIATE
  /// transaction, committed when it returns; then, outside the lock, deliver(fx). A body that throws
  /// leaves nothing: the transaction rolls back, nothing is logged and no watcher is woken.
  /// Returns what the body returns.
  template <class Body>
  auto write(Body&& body) {
    using Result = std::invoke_result_t<Body&, Effects&>;
    if constexpr (std::is_void_v<Result>) {  // the same path, with a result nobody reads
      write([&](Effects& fx) {
        body(fx);
        return true;
      });
    } else {
      Effects fx;
      Result result = [&] {
        std::lock_guard lock(mu);
        Transaction txn(db);
        Result r = body(fx);
        txn.commit();
        // Before the lock is released: no reader can see a sample the counter has not counted.
        samples_received += fx.samples_received;
        return r;
      }();
      deliver(fx);
      return result;
    }
  }

  /// The log lines of `fx`, then on_change with its Change when it touched a job or queued one.
  void deliver(const Effects& fx) const;

  // --- Reading one job (store_queries.cpp) ----------------------------------------------------
  std::optional<v1::Job> find(std::int64_t id);
  v1::Job load(std::int64_t id);  ///< NotFound
  v1::JobSpec spec_of(std::int64_t id);  ///< StoreError when the job vanished
  /// The dependency key of a job (jobs.bounds_key), empty when it has none.
  std::string spec_key(std::int64_t id);

  // --- The job state machine and its dependencies (store_jobs.cpp) -----------------------------
  /// How a new job starts: queued, or waiting for the job (depends_on) that makes its dependency;
  /// key: jobs.bounds_key, the key of what the job makes (porosity-bounds, preparation: found by it
  /// while unfinished) or, for the others, of what it waits for.
  struct Resolved {
    v1::JobState state = v1::JOB_STATE_QUEUED;
    std::int64_t depends_on = 0;
    std::string key;
    std::string note;  ///< for the log line
  };
  /// A job's state as the state machine reads it (cancel, leases, uploads).
  struct LeaseRow {
    v1::JobState state;
    v1::JobKind kind;
    std::string lease_id;
    bool cancel_requested;
    std::int64_t max_seq;
    std::string cancel_reason;  ///< the message a requested cancel ends the job with
  };

  std::int64_t insert_job(const v1::JobSpec& spec, v1::JobState state, const std::string& sweep,
                          std::int64_t depends_on, const std::string& key, const std::string& owner, std::int64_t now);
  /// Waiting, queued and running jobs of `owner`: what the unfinished-jobs quota counts.
  std::int64_t unfinished_jobs(const std::string& owner);
  /// Submit's work inside the caller's write (Store::submit, campaign rounds): the quotas, the
  /// sweep, porosity bounds (cached, running or a new job) and the job row.
  std::int64_t submit_in(const v1::JobSpec& spec_in, const std::string& sweep, const std::string& owner,
                         std::int64_t now, Effects& fx);
  /// Inserts a job after resolving its dependency (which may insert the dependency job first, with
  /// its own dependency: triaxial -> preparation -> porosity bounds).
  std::int64_t insert_resolved(v1::JobSpec spec, const std::string& sweep, const std::string& owner, std::int64_t now,
                               Effects& fx);
  /// The dependency of `spec`: a cached result written into it, or a job to wait for.
  Resolved resolve(v1::JobSpec& spec, const std::string& owner, std::int64_t now, Effects& fx);
  /// r waits for the unfinished job of `kind` under `key`, or for a new one of spec `dependency`.
  void wait_for(Resolved& r, v1::JobKind kind, const std::string& key, const v1::JobSpec& dependency,
                const std::string& owner, std::int64_t now, Effects& fx);
  /// The cached bounds of `key`. An entry that fails today's checks (cached before the server
  /// checked workers' results) is evicted, so that the bounds are found again.
  std::optional<v1::PorosityBounds> cached_bounds(const std::string& key);
  /// The succeeded preparation job whose prepared sample has this key (the oldest), or 0.
  std::int64_t cached_preparation(const std::string& key);
  /// spec starts from the prepared sample of preparation job p, with the bounds it was prepared with.
  void give_prepared_sample(v1::JobSpec& spec, std::int64_t p);
  /// A job of this kind and key that has not ended, or 0.
  std::int64_t active_job(const std::string& key, v1::JobKind kind);
  std::vector<std::int64_t> waiting_dependents(std::int64_t dependency);
  /// A porosity-bounds or preparation job succeeded: cache its result (bounds: bounds_cache; a
  /// prepared sample is in prepared_samples already) and queue every job waiting for it, with it.
  void resolve_dependents(std::int64_t job, v1::JobKind kind, const v1::PorosityBounds& bounds, std::int64_t now,
                          Effects& fx);
  /// A dependency job failed or was cancelled: every job waiting for it fails, and so on down the
  /// chain (a preparation job waiting for failed bounds fails its own dependents).
  void fail_dependents(std::int64_t dependency, const std::string& error, std::int64_t now, Effects& fx);
  /// A job ended without success: its own row, then its dependents.
  void end_unsuccessfully(std::int64_t id, v1::JobKind kind, v1::JobState state, const std::string& error,
                          std::int64_t now, Effects& fx);
  /// QUEUED again (after a lease expiry or a hand-back); its checkpoint stays for the next lease.
  void requeue(std::int64_t id, v1::JobKind kind, const std::string& why, Effects& fx);
  /// A WAITING or QUEUED job ends CANCELLED now; a RUNNING one gets cancel_requested (its worker stops it).
  void cancel_unfinished(std::int64_t id, const LeaseRow& row, const std::string& why, std::int64_t now, Effects& fx);
  /// After `job` was cancelled: cancels the dependency it waited for (and that one's, up the chain)
  /// when the server made it as a dependency and no unfinished job waits for it any more. A job a
  /// user submitted, or one another job still needs, is left as it is.
  void cancel_unneeded_dependency(std::int64_t job, const std::string& why, std::int64_t now, Effects& fx);
  /// The owner rule of Store::cancel: `by` owns the job, and (unless admin) no job of another owner
  /// waits on it.
  void require_job_owner(std::int64_t id, const Caller& by);
  /// The owner rule of Store::submit for a sweep: its first job's owner, or for the sweep of an existing
  /// campaign ("campaign-ID") the campaign's owner.
  void require_sweep_owner(const std::string& sweep, const Caller& by);

  // --- Leases (store_leases.cpp) ---------------------------------------------------------------
  LeaseRow lease_row(std::int64_t id);  ///< NotFound
  /// FailedPrecondition unless `lease_id` is the running job's current lease.
  static void require_current(const LeaseRow& row, const std::string& lease_id, std::int64_t id);
  /// The job's row for the holder of its current lease (uploads, downloads, reports): NotFound,
  /// FailedPrecondition for anyone else.
  LeaseRow current_lease(std::int64_t id, const std::string& lease_id);
  /// Every upload under a lease renews it: the new deadline (now + the lease timeout), stored.
  std::int64_t renew_lease(std::int64_t id, std::int64_t now);
  /// The step of a stored sample (the one before the next a worker sends).
  std::int64_t sample_step(std::int64_t id, std::int64_t seq);

  // --- Blobs (store_blobs.cpp) -----------------------------------------------------------------
  /// A checkpoint or a prepared sample: 1..--max-checkpoint-bytes bytes.
  void require_upload_size(const std::string& what, const std::string& data) const;
  bool has_prepared_sample(std::int64_t id);
  /// A finished job needs its checkpoint no more (they are the largest rows).
  void drop_checkpoint(std::int64_t id);
  /// The prepared sample of a preparation job that did not succeed: it is never shared.
  void drop_prepared_sample(std::int64_t id);
};

}  // namespace dem::server
