#include "store_schema.hpp"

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
};
constexpr int kMigrationCount = static_cast<int>(sizeof kMigrations / sizeof kMigrations[0]);
static_assert(kMigrationCount == Store::kSchemaVersion, "one migration per schema version");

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
    db.exec(("PRAGMA user_version = " + std::to_string(version + 1)).c_str());
    txn.commit();
  }
}

}  // namespace dem::server
