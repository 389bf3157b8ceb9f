#include "store_schema.hpp"

#include <vector>

#include "bounds_key.hpp"
#include "store_rows.hpp"

namespace dem::server {
namespace {

// Applied in order, each in one transaction with its user_version. Never edit a released entry;
// append a new one.
const char* const kMigrations[] = {
    // 1: jobs, samples, cached porosity bounds, sweeps.
    R"sql(
CREATE TABLE sweeps (
  name TEXT PRIMARY KEY,
  create_time_ms INTEGER NOT NULL
) WITHOUT ROWID;
CREATE TABLE jobs (
  id INTEGER PRIMARY KEY AUTOINCREMENT,
  kind INTEGER NOT NULL,
  state INTEGER NOT NULL,
  spec BLOB NOT NULL,                      -- serialized dem.v1.JobSpec
  sweep TEXT REFERENCES sweeps(name),
  depends_on INTEGER REFERENCES jobs(id),
  bounds_key TEXT,
  attempt INTEGER NOT NULL DEFAULT 0,
  lease_id TEXT,
  worker TEXT NOT NULL DEFAULT '',
  lease_deadline_ms INTEGER,
  cancel_requested INTEGER NOT NULL DEFAULT 0,
  create_time_ms INTEGER NOT NULL,
  start_time_ms INTEGER NOT NULL DEFAULT 0,
  end_time_ms INTEGER NOT NULL DEFAULT 0,
  error TEXT NOT NULL DEFAULT '',
  progress BLOB,                           -- serialized dem.v1.Progress, the last reported
  result_json TEXT NOT NULL DEFAULT '',
  result BLOB                              -- serialized dem.v1.CompleteRequest (bounds, macro, porosity, rd)
);
CREATE INDEX jobs_by_state ON jobs(state, id);
CREATE INDEX jobs_by_sweep ON jobs(sweep, id);
CREATE INDEX jobs_by_depends_on ON jobs(depends_on, state);
CREATE INDEX jobs_by_bounds_key ON jobs(bounds_key, kind, state);
CREATE INDEX jobs_by_lease_deadline ON jobs(state, lease_deadline_ms);
CREATE TABLE samples (
  job_id INTEGER NOT NULL REFERENCES jobs(id),
  seq INTEGER NOT NULL,
  data BLOB NOT NULL,                      -- serialized dem.v1.Sample
  PRIMARY KEY (job_id, seq)
) WITHOUT ROWID;
CREATE TABLE bounds_cache (
  key TEXT PRIMARY KEY,
  job_id INTEGER NOT NULL REFERENCES jobs(id),
  bounds BLOB NOT NULL,                    -- serialized dem.v1.PorosityBounds, with the REFD path
  create_time_ms INTEGER NOT NULL
) WITHOUT ROWID;
)sql",
    // 2: owners (per-token quotas), lease expiries (attempt limit), checkpoints (resume).
    R"sql(
ALTER TABLE jobs ADD COLUMN owner TEXT NOT NULL DEFAULT '';
ALTER TABLE jobs ADD COLUMN lease_expiries INTEGER NOT NULL DEFAULT 0;
CREATE INDEX jobs_by_owner ON jobs(owner, state);
CREATE TABLE checkpoints (
  job_id INTEGER PRIMARY KEY REFERENCES jobs(id),
  meta BLOB NOT NULL,                      -- serialized dem.v1.Checkpoint
  data BLOB NOT NULL                       -- the core's checkpoint (dem/checkpoint.hpp)
);
)sql",
    // 3: experiments and calibration campaigns (a campaign's rounds are jobs of its sweep).
    R"sql(
CREATE TABLE experiments (
  name TEXT PRIMARY KEY,
  data BLOB NOT NULL,                      -- serialized dem.v1.Experiment (points and macro)
  owner TEXT NOT NULL DEFAULT '',
  create_time_ms INTEGER NOT NULL
) WITHOUT ROWID;
CREATE TABLE campaigns (
  id INTEGER PRIMARY KEY AUTOINCREMENT,
  experiment TEXT NOT NULL REFERENCES experiments(name),
  spec BLOB NOT NULL,                      -- serialized dem.v1.CampaignSpec
  state INTEGER NOT NULL,
  message TEXT NOT NULL DEFAULT '',
  owner TEXT NOT NULL DEFAULT '',
  rounds INTEGER NOT NULL DEFAULT 0,
  create_time_ms INTEGER NOT NULL,
  end_time_ms INTEGER NOT NULL DEFAULT 0
);
CREATE INDEX campaigns_by_state ON campaigns(state, id);
CREATE TABLE campaign_candidates (
  campaign_id INTEGER NOT NULL REFERENCES campaigns(id),
  idx INTEGER NOT NULL,                    -- proposal order, from 0
  round INTEGER NOT NULL,
  step INTEGER NOT NULL,                   -- dem.v1.CalibrationStep
  params BLOB NOT NULL,                    -- serialized dem.v1.ModelParameters
  job_id INTEGER NOT NULL REFERENCES jobs(id),
  PRIMARY KEY (campaign_id, idx)
) WITHOUT ROWID;
)sql",
    // 4: VTK snapshots of triaxial jobs (dem/vtk_snapshot.hpp), kept like samples.
    R"sql(
CREATE TABLE snapshots (
  job_id INTEGER NOT NULL REFERENCES jobs(id),
  idx INTEGER NOT NULL,                    -- into spec.triaxial.snapshot_strains
  eps1_target REAL NOT NULL,
  eps1 REAL NOT NULL,
  step INTEGER NOT NULL,
  time_s REAL NOT NULL,
  particles BLOB NOT NULL,                 -- .vtp text
  walls BLOB NOT NULL,                     -- .vtp text
  PRIMARY KEY (job_id, idx)
);
)sql",
    // 5: prepared samples of preparation jobs (dem/job.hpp), shared by the sample and triaxial jobs
    // of one prepared_key (kept in jobs.bounds_key, which holds each job's dependency key).
    R"sql(
CREATE TABLE prepared_samples (
  job_id INTEGER PRIMARY KEY REFERENCES jobs(id),
  key TEXT NOT NULL,                       -- prepared_key (bounds_key.hpp)
  data BLOB NOT NULL,                      -- the core's prepared sample: SampleResult and Simulation state
  create_time_ms INTEGER NOT NULL
);
CREATE INDEX prepared_samples_by_key ON prepared_samples(key, job_id);
)sql",
    // 6: the cache keys written from core's one list of result inputs (dem/result_inputs.hpp,
    // key_version=2); rekey_caches rewrites the stored ones from their jobs' specs.
    "",
    // 7: which jobs the server made as another job's dependency (bounds, preparation), so that
    // cancelling the jobs that need one can cancel it too; 0 for every job made before.
    R"sql(
ALTER TABLE jobs ADD COLUMN server_made INTEGER NOT NULL DEFAULT 0;
)sql",
    // 8: replicates of campaign candidates (issue 21): the jobs of replicates 1, 2, ... of a
    // candidate (replicate 0's is campaign_candidates.job_id); none for every candidate made before.
    R"sql(
CREATE TABLE campaign_replicates (
  campaign_id INTEGER NOT NULL,
  idx INTEGER NOT NULL,                    -- the candidate (campaign_candidates.idx)
  replicate INTEGER NOT NULL,              -- from 1; its job's seed is the base seed + replicate
  job_id INTEGER NOT NULL REFERENCES jobs(id),
  PRIMARY KEY (campaign_id, idx, replicate),
  FOREIGN KEY (campaign_id, idx) REFERENCES campaign_candidates(campaign_id, idx)
) WITHOUT ROWID;
)sql",
    // 9: early-stopped campaign candidates (issue 21 part 5): the bound the driver found and why; none
    // for every candidate made before (their campaigns have early stop off).
    R"sql(
CREATE TABLE campaign_early_stops (
  campaign_id INTEGER NOT NULL,
  idx INTEGER NOT NULL,                    -- the candidate (campaign_candidates.idx)
  bound REAL NOT NULL,                     -- its step's macro is at least this (phi_peak [deg])
  reason TEXT NOT NULL,
  stop_time_ms INTEGER NOT NULL,
  PRIMARY KEY (campaign_id, idx),
  FOREIGN KEY (campaign_id, idx) REFERENCES campaign_candidates(campaign_id, idx)
) WITHOUT ROWID;
)sql",
    // 10: several experiments per campaign (issue 21 part 6): an early stop's bound at each
    // experiment. NULL for one experiment (every stop recorded before). A candidate's jobs at
    // experiment k, replicate r are campaign_replicates rows with replicate = k * R + r (R the
    // campaign's replicates; k * R + r = 0 is the candidate's own job): no change there.
    R"sql(
ALTER TABLE campaign_early_stops ADD COLUMN experiment_bounds BLOB;  -- serialized dem.v1.CandidateEarlyStop (only experiment_bounds)
)sql",
    // 11: why a running job's cancel was requested ("stopped early: ...", "campaign cancelled"), its
    // message once its worker stops it. NULL: a user's cancel (every request stored before).
    R"sql(
ALTER TABLE jobs ADD COLUMN cancel_reason TEXT;
)sql",
};
constexpr int kMigrationCount = static_cast<int>(sizeof kMigrations / sizeof kMigrations[0]);
static_assert(kMigrationCount == Store::kSchemaVersion, "one migration per schema version");

v1::JobSpec stored_spec(Db& db, std::int64_t job) {
  Query q(db, "SELECT spec FROM jobs WHERE id = ?1");
  q.i64(1, job);
  if (!q.step()) throw StoreError("job " + std::to_string(job) + " of a cache entry is missing");
  return parse<v1::JobSpec>(q.col_blob(0), "spec", job);
}

/// The key jobs.bounds_key holds for a job of `spec` (the store's resolve): what it makes (porosity
/// bounds, a prepared sample) or what it waits for, each under today's key.
std::string dependency_key(const v1::JobSpec& spec) {
  const bool prepared = spec.kind() == v1::JOB_KIND_PREPARATION || shares_prepared_sample(spec) ||
                        spec.prepared_sample_job() != 0;
  return prepared ? prepared_key(spec) : bounds_key(spec);
}

/// Migration 6: every stored cache key (bounds_cache, prepared_samples, jobs.bounds_key) rewritten
/// from its job's spec, so that every cached result is found again under the new keys. Two old keys
/// that now name the same inputs (refd.damping given as -1 and unset) keep one entry.
void rekey_caches(Db& db) {
  struct Row {
    std::string key;
    std::int64_t job;
  };
  const auto rows = [&db](const char* sql) {
    std::vector<Row> out;
    Query q(db, sql);
    while (q.step()) out.push_back({q.col_text(0), q.col_i64(1)});
    return out;
  };
  for (const Row& r : rows("SELECT key, job_id FROM bounds_cache")) {
    const std::string key = bounds_key(stored_spec(db, r.job));
    Query(db, "UPDATE OR IGNORE bounds_cache SET key = ?2 WHERE key = ?1").text(1, r.key).text(2, key).run();
    if (key != r.key) Query(db, "DELETE FROM bounds_cache WHERE key = ?1").text(1, r.key).run();
  }
  for (const Row& r : rows("SELECT key, job_id FROM prepared_samples"))
    Query(db, "UPDATE prepared_samples SET key = ?2 WHERE job_id = ?1").i64(1, r.job).text(2, prepared_key(stored_spec(db, r.job))).run();
  for (const Row& r : rows("SELECT bounds_key, id FROM jobs WHERE bounds_key IS NOT NULL"))
    Query(db, "UPDATE jobs SET bounds_key = ?2 WHERE id = ?1").i64(1, r.job).text(2, dependency_key(stored_spec(db, r.job))).run();
}

/// What a migration does besides its SQL, by the version it makes (none for most).
void after_sql(Db& db, int version) {
  if (version == 6) rekey_caches(db);
}

}  // namespace

int user_version(Db& db) {
  Query q(db, "PRAGMA user_version");
  if (!q.step()) throw StoreError("PRAGMA user_version returned nothing");
  return static_cast<int>(q.col_i64(0));
}

void configure(Db& db) {
  {
    Query q(db, "PRAGMA journal_mode=WAL");
    const std::string mode = q.step() ? q.col_text(0) : std::string();
    if (mode != "wal") throw StoreError("cannot switch the database to WAL mode (journal_mode is \"" + mode + "\")");
  }
  db.exec("PRAGMA synchronous=FULL");
  db.exec("PRAGMA foreign_keys=ON");
  Query q(db, "PRAGMA foreign_keys");
  if (!q.step() || q.col_i64(0) != 1) throw StoreError("cannot enable foreign keys");
}

void migrate(Db& db, const std::string& path) {
  for (;;) {
    Transaction txn(db);
    const int version = user_version(db);
    if (version > Store::kSchemaVersion)
      throw StoreError("database " + path + " has schema version " + std::to_string(version) +
                       ", newer than this dem-server supports (" + std::to_string(Store::kSchemaVersion) +
                       "): use a newer dem-server");
    if (version == Store::kSchemaVersion) {
      txn.commit();
      return;
    }
    db.exec(kMigrations[version]);
    after_sql(db, version + 1);
    db.exec(("PRAGMA user_version = " + std::to_string(version + 1)).c_str());
    txn.commit();
  }
}

}  // namespace dem::server
