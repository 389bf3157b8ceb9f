#pragma once
// The durable job queue: every job, sample, cached porosity bounds, prepared sample and sweep in one SQLite file
// (WAL, synchronous=FULL). All SQL of the server lives behind this class. Thread-safe: one
// connection, one mutex; every change is one BEGIN IMMEDIATE transaction, and the change
// notification (Change) is delivered after the commit, outside the lock.
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "caller.hpp"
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

/// A backup that cannot start (a flag's value is wrong): what() names the flag (exit 2).
class BackupError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// What a backup holds.
struct BackupSummary {
  int schema_version = 0;
  std::int64_t jobs = 0, samples = 0, checkpoints = 0, bytes = 0;
};

/// Copies the database at `from` (a dem-server may be running on it) to the new file `to` with
/// SQLite's online backup API: the state as of one commit, checked (integrity_check), synced and
/// renamed into place, so `to` is either a complete backup or absent. A dem-server started on `to`
/// has every job, sample, checkpoint and campaign of that commit. Throws BackupError when `to`
/// exists, `from` does not or `to`'s directory is missing; StoreError when SQLite fails.
BackupSummary backup_database(const std::string& from, const std::string& to);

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

/// The sweep of campaign `id`'s jobs: "campaign-<id>".
std::string campaign_sweep(std::int64_t id);
/// The campaign whose sweep campaign_sweep names `sweep`, or nullopt for any other name.
std::optional<std::int64_t> campaign_of_sweep(const std::string& sweep);

/// A campaign as stored: its spec, state and candidates (each with its replicates' jobs, their
/// states, macros and errors, and the candidate's summary of them: campaign_candidate_summary). The planner's view (step, best, outcomes) is computed from it (campaign.hpp).
struct CampaignRecord {
  std::int64_t id = 0;
  v1::CampaignSpec spec;
  v1::CampaignState state = v1::CAMPAIGN_STATE_UNSPECIFIED;
  std::string message;
  std::string owner;
  std::int64_t create_time_ms = 0;
  std::int64_t end_time_ms = 0;
  int rounds = 0;
  std::vector<v1::CampaignCandidate> candidates;  ///< in proposal order
};

/// The experiments campaign `spec` runs at: spec.experiment, then spec.more_experiments.
std::vector<std::string> campaign_experiment_names(const v1::CampaignSpec& spec);

/// A candidate's summary of its replicates (the wire's CampaignCandidate comments): job_id and
/// job_state of them all, macro their mean and macro_sd their spread over those that succeeded
/// (calibration::summarize), error the first failure's. With several experiments (`experiments`,
/// the campaign's names, more than one; each replicate's experiment field set) the same per
/// experiment in CampaignCandidate.experiments, macro the first's, and job_state SUCCEEDED only when
/// each experiment has a success. Nothing changes without replicates.
void campaign_candidate_summary(v1::CampaignCandidate& candidate, const std::vector<std::string>& experiments = {});

/// One candidate of a new campaign round: what it tries and the jobs that evaluate it: `spec` is
/// replicate 0's, `replicates` those of replicates 1, 2, ... (the same but for the seed).
struct CampaignRoundEntry {
  v1::CalibrationStep step = v1::CALIBRATION_STEP_UNSPECIFIED;
  v1::ModelParameters params;
  v1::JobSpec spec;
  std::vector<v1::JobSpec> replicates;
};


class Store {
 public:
  static constexpr int kSchemaVersion = 11;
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
  const SubmissionLimits& limits() const;

  // --- JobService -------------------------------------------------------------------------------
  /// Validates, checks the limits (sweep size, unfinished jobs of `owner`: ResourceExhausted),
  /// resolves porosity bounds (cache, a running bounds job, or a new one) and stores. The job's owner
  /// is `by`'s name (empty without authentication); a sweep that has jobs belongs to the owner of its
  /// first (a campaign's to the campaign's), and only it or an admin adds to it (PermissionDenied).
  v1::Job submit(const v1::JobSpec& spec, const std::string& sweep = {}, const Caller& by = {},
                 std::int64_t now_ms = unix_ms());
  v1::Job get_job(std::int64_t id);  ///< NotFound
  /// One page of the jobs `filter` matches, by ascending id (oldest first), or with `newest_first`
  /// by descending id; next_page_token goes on in the same order (a token from the other order is a
  /// valid id bound, just a different page). InvalidArgument for a bad page size or token.
  JobPage list_jobs(const JobFilter& filter, int page_size = 0, const std::string& page_token = {},
                    bool newest_first = false);
  /// WAITING/QUEUED: cancelled now; RUNNING: cancel_requested; terminal: FailedPrecondition.
  /// PermissionDenied unless `by` may act on the job's owner, and, for a caller that is not admin,
  /// when jobs of other owners wait on it (a shared porosity-bounds or sample job).
  v1::Job cancel(std::int64_t id, const Caller& by = {}, std::int64_t now_ms = unix_ms());
  /// Samples with seq > after_seq in order, at most `limit` (<= 0: all). Does not check the job.
  std::vector<v1::Sample> samples_after(std::int64_t id, std::int64_t after_seq, int limit = 0);
  JobResults results(std::int64_t id);  ///< NotFound
  std::vector<v1::Sweep> list_sweeps();
  std::int64_t job_count();
  /// Jobs in each state, every state of JobState but UNSPECIFIED (0 included): one GROUP BY query.
  std::map<v1::JobState, std::int64_t> job_counts_by_state();
  /// Campaigns in each state, every state but UNSPECIFIED (0 included): one GROUP BY query.
  std::map<v1::CampaignState, std::int64_t> campaign_counts_by_state();

  // --- Experiments and campaigns ---------------------------------------------------------------
  /// Stores an experiment (already validated, macro computed). AlreadyExists for a taken name.
  v1::Experiment import_experiment(const v1::Experiment& experiment, const std::string& owner,
                                   std::int64_t now_ms = unix_ms());
  v1::Experiment experiment(const std::string& name);  ///< NotFound
  std::vector<v1::Experiment> list_experiments();     ///< without points, by name
  /// A new RUNNING campaign without candidates (spec complete and validated); its sweep is
  /// "campaign-<id>". NotFound when the experiment does not exist.
  CampaignRecord create_campaign(const v1::CampaignSpec& spec, const std::string& owner,
                                 std::int64_t now_ms = unix_ms());
  CampaignRecord campaign(std::int64_t id);            ///< NotFound
  std::vector<CampaignRecord> list_campaigns();        ///< with their candidates, by id
  std::vector<std::int64_t> running_campaigns();
  /// Submits one round (each spec a job in the campaign's sweep, as owner) and records its
  /// candidates, in one transaction. False (nothing done) unless the campaign is RUNNING with exactly
  /// `known_candidates` candidates: someone else advanced it. Throws like submit (limits, bad spec);
  /// a quota refusal passes_later() only if the owner had other unfinished jobs when it was refused.
  bool add_campaign_round(std::int64_t id, int known_candidates, const std::vector<CampaignRoundEntry>& round,
                          std::int64_t now_ms = unix_ms());
  /// Records candidate `index` of RUNNING campaign `id` as stopped early (the driver's verdict,
  /// dem/early_stop.hpp: its step's macro is at least `stop.bound`, at each experiment
  /// `stop.experiment_bounds` when there are several, for `stop.reason`) and cancels its unfinished
  /// jobs (running ones: cancel requested), in one transaction. False (nothing written) when the
  /// campaign is not RUNNING or the candidate was recorded before; NotFound for no such candidate.
  bool stop_campaign_candidate(std::int64_t id, int index, const v1::CandidateEarlyStop& stop,
                               std::int64_t now_ms = unix_ms());
  /// A RUNNING campaign's message (e.g. why its next round waits), written only when it changes;
  /// add_campaign_round clears it. False when not RUNNING or unchanged.
  bool note_campaign(std::int64_t id, const std::string& message);
  /// RUNNING -> state (SUCCEEDED, FAILED): false when it was not RUNNING.
  bool finish_campaign(std::int64_t id, v1::CampaignState state, const std::string& message,
                       std::int64_t now_ms = unix_ms());
  /// RUNNING -> CANCELLED, its unfinished jobs cancelled (running ones: cancel requested).
  /// FailedPrecondition once ended; PermissionDenied unless `by` may act on the campaign's owner.
  CampaignRecord cancel_campaign(std::int64_t id, const Caller& by = {}, std::int64_t now_ms = unix_ms());

  // --- WorkerService ----------------------------------------------------------------------------
  /// The oldest QUEUED job, now RUNNING under a fresh lease; nullopt when none is queued.
  std::optional<LeaseGrant> lease(const std::string& worker, std::int64_t now_ms = unix_ms());
  /// Stores samples (duplicates ignored, a gap refused), progress; extends the lease.
  ReportReply report(const v1::ReportRequest& request, std::int64_t now_ms = unix_ms());
  /// Samples in accepted reports since start (a resent duplicate counts again). Counted when the
  /// report commits, so it is never behind the samples that reads (a long poll) return.
  std::int64_t samples_received() const;
  void complete(const v1::CompleteRequest& request, std::int64_t now_ms = unix_ms());
  void fail(const v1::FailRequest& request, std::int64_t now_ms = unix_ms());
  /// Replaces the job's checkpoint (current lease only; FailedPrecondition while fewer samples than
  /// meta.samples are stored). Extends the lease; returns the new deadline.
  std::int64_t put_checkpoint(std::int64_t job_id, const std::string& lease_id, const v1::Checkpoint& meta,
                              const std::string& data, std::int64_t now_ms = unix_ms());
  /// Stores the prepared sample (the core's blob, dem/job.hpp) of a running preparation job: current
  /// lease only (FailedPrecondition), another kind or a size outside 1..max_checkpoint_bytes
  /// (InvalidArgument). Replaces an earlier upload. Kept (and shared) once the job succeeds, dropped
  /// when it fails. Extends the lease; returns the new deadline.
  std::int64_t put_prepared_sample(std::int64_t job_id, const std::string& lease_id, const std::string& data,
                                   std::int64_t now_ms = unix_ms());
  /// The prepared sample a leased job starts from (that of its spec.prepared_sample_job), for its
  /// current lease holder (FailedPrecondition); NotFound when the job has none.
  std::string prepared_sample(std::int64_t job_id, const std::string& lease_id);
  /// The job's checkpoint for its current lease holder; nullopt when it has none.
  std::optional<StoredCheckpoint> checkpoint(std::int64_t job_id, const std::string& lease_id);
  /// Stores a snapshot of a triaxial job (current lease only: FailedPrecondition; index and
  /// eps1_target must be the spec's: InvalidArgument). Idempotent per (job, index): false when that
  /// index was stored before (the first one is kept). Extends the lease. Snapshots stay with the
  /// job whatever its end, like samples.
  bool put_snapshot(const std::string& lease_id, const v1::Snapshot& snapshot, std::int64_t now_ms = unix_ms());
  /// Indexes of the job's stored snapshots, ascending (NotFound for an unknown job); each one is
  /// then read on its own (snapshot), so that a stream never holds them all in memory.
  std::vector<int> snapshot_indexes(std::int64_t job_id);
  std::optional<v1::Snapshot> snapshot(std::int64_t job_id, int index);
  /// A stopping worker hands the job back: QUEUED again at once (CANCELLED if cancel was requested).
  void release(const v1::ReleaseJobRequest& request, std::int64_t now_ms = unix_ms());
  /// RUNNING jobs whose deadline is before now_ms: QUEUED again (CANCELLED if cancel was requested,
  /// FAILED after max_lease_expiries expiries). Returns their ids.
  std::vector<std::int64_t> expire_leases(std::int64_t now_ms = unix_ms());

 private:
  struct Impl;
  struct CampaignRows;
  std::unique_ptr<Impl> impl_;
};

}  // namespace dem::server
