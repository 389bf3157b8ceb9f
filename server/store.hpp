#pragma once
// The durable job queue: every job, sample, cached porosity bounds and sweep in one SQLite file
// (WAL, synchronous=FULL). All SQL of the server lives behind this class. Thread-safe: one
// connection, one mutex; every change is one BEGIN IMMEDIATE transaction, and the change
// notification (Change) is delivered after the commit, outside the lock.
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "dem/v1/dem.pb.h"
#include "request_error.hpp"
#include "submission.hpp"

namespace dem::server {

/// Milliseconds since the Unix epoch (system clock).
std::int64_t unix_ms();

/// The database itself failed (I/O, corruption, a newer schema): INTERNAL / FAILED_PRECONDITION.
class StoreError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// What a committed change touched: jobs whose watchers should look again; whether a job became QUEUED.
struct Change {
  std::vector<std::int64_t> jobs;
  bool queued = false;
};

struct StoreOptions {
  std::int64_t lease_timeout_ms = 30000;
  int max_lease_expiries = 5;  ///< a job whose lease expired this often fails (a job that kills its workers)
  std::int64_t max_checkpoint_bytes = 1ll << 30;  ///< one checkpoint [bytes]
  std::function<void(const Change&)> on_change;   ///< after each commit, outside the store lock
  std::function<void(const std::string&)> log;    ///< one line per state change; unset: stderr
  SubmissionLimits limits;                         ///< what one submission may ask for
};

struct JobFilter {
  v1::JobState state = v1::JOB_STATE_UNSPECIFIED;  ///< UNSPECIFIED: all
  v1::JobKind kind = v1::JOB_KIND_UNSPECIFIED;
  std::string sweep;                               ///< empty: all
};

struct JobPage {
  std::vector<v1::Job> jobs;
  std::string next_page_token;  ///< empty on the last page
};

struct LeaseGrant {
  v1::Job job;
  std::string lease_id;
  std::int64_t deadline_ms = 0;
};

/// A stored checkpoint: metadata (dem.v1.Checkpoint) and the blob.
struct StoredCheckpoint {
  v1::Checkpoint meta;
  std::string data;
};

struct ReportReply {
  std::int64_t deadline_ms = 0;
  bool cancel = false;
};

struct JobResults {
  v1::Job job;
  std::string result_json;
  std::vector<v1::Sample> samples;
};

bool is_terminal(v1::JobState state);


class Store {
 public:
  static constexpr int kSchemaVersion = 2;
  static constexpr int kMaxPageSize = 1000;
  static constexpr int kDefaultPageSize = 100;

  /// Opens (creating) the file and migrates it to kSchemaVersion. Throws StoreError, also for a
  /// file from a newer dem-server.
  explicit Store(const std::string& path, StoreOptions options = {});
  ~Store();
  Store(const Store&) = delete;
  Store& operator=(const Store&) = delete;

  int schema_version();
  std::int64_t lease_timeout_ms() const;
  std::int64_t max_checkpoint_bytes() const;

  // --- JobService -------------------------------------------------------------------------------
  /// Validates, checks the limits (sweep size, unfinished jobs of `owner`: ResourceExhausted),
  /// resolves porosity bounds (cache, a running bounds job, or a new one) and stores. `owner` is the
  /// submitting token's name (empty without authentication).
  v1::Job submit(const v1::JobSpec& spec, const std::string& sweep = {}, const std::string& owner = {},
                 std::int64_t now_ms = unix_ms());
  v1::Job get_job(std::int64_t id);  ///< NotFound
  JobPage list_jobs(const JobFilter& filter, int page_size = 0, const std::string& page_token = {});
  /// WAITING/QUEUED: cancelled now; RUNNING: cancel_requested; terminal: FailedPrecondition.
  v1::Job cancel(std::int64_t id, std::int64_t now_ms = unix_ms());
  /// Samples with seq > after_seq in order, at most `limit` (<= 0: all). Does not check the job.
  std::vector<v1::Sample> samples_after(std::int64_t id, std::int64_t after_seq, int limit = 0);
  JobResults results(std::int64_t id);  ///< NotFound
  std::vector<v1::Sweep> list_sweeps();
  std::int64_t job_count();

  // --- WorkerService ----------------------------------------------------------------------------
  /// The oldest QUEUED job, now RUNNING under a fresh lease; nullopt when none is queued.
  std::optional<LeaseGrant> lease(const std::string& worker, std::int64_t now_ms = unix_ms());
  /// Stores samples (duplicates ignored, a gap refused), progress; extends the lease.
  ReportReply report(const v1::ReportRequest& request, std::int64_t now_ms = unix_ms());
  void complete(const v1::CompleteRequest& request, std::int64_t now_ms = unix_ms());
  void fail(const v1::FailRequest& request, std::int64_t now_ms = unix_ms());
  /// Replaces the job's checkpoint (current lease only; FailedPrecondition while fewer samples than
  /// meta.samples are stored). Extends the lease; returns the new deadline.
  std::int64_t put_checkpoint(std::int64_t job_id, const std::string& lease_id, const v1::Checkpoint& meta,
                              const std::string& data, std::int64_t now_ms = unix_ms());
  /// The job's checkpoint for its current lease holder; nullopt when it has none.
  std::optional<StoredCheckpoint> checkpoint(std::int64_t job_id, const std::string& lease_id);
  /// A stopping worker hands the job back: QUEUED again at once (CANCELLED if cancel was requested).
  void release(const v1::ReleaseJobRequest& request, std::int64_t now_ms = unix_ms());
  /// RUNNING jobs whose deadline is before now_ms: QUEUED again (CANCELLED if cancel was requested,
  /// FAILED after max_lease_expiries expiries). Returns their ids.
  std::vector<std::int64_t> expire_leases(std::int64_t now_ms = unix_ms());

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace dem::server
