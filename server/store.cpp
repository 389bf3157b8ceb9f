#include "store.hpp"

#include <sqlite3.h>

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <mutex>
#include <optional>
#include <random>
#include <unordered_map>
#include <utility>
#include <vector>

#include "bounds_key.hpp"
#include "convert.hpp"
#include "submission.hpp"

namespace dem::server {

std::int64_t unix_ms() {
  using namespace std::chrono;
  return duration_cast<milliseconds>(system_clock::now().time_since_epoch()).count();
}

std::string campaign_sweep(std::int64_t id) { return "campaign-" + std::to_string(id); }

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

bool is_terminal(v1::JobState state) {
  return state == v1::JOB_STATE_SUCCEEDED || state == v1::JOB_STATE_FAILED || state == v1::JOB_STATE_CANCELLED;
}

namespace {

using Code = RequestError::Code;

// --- A thin, checked SQLite layer ------------------------------------------------------------------

class Db {
 public:
  /// `create`: make the file when it is missing (a backup's source must exist).
  explicit Db(const std::string& path, bool create = true) {
    const int rc = sqlite3_open_v2(
        path.c_str(), &db_, SQLITE_OPEN_READWRITE | (create ? SQLITE_OPEN_CREATE : 0) | SQLITE_OPEN_FULLMUTEX, nullptr);
    if (rc != SQLITE_OK) {
      const std::string msg = db_ ? sqlite3_errmsg(db_) : sqlite3_errstr(rc);
      sqlite3_close(db_);
      db_ = nullptr;
      throw StoreError("cannot open database " + path + ": " + msg);
    }
    check(sqlite3_extended_result_codes(db_, 1), "sqlite3_extended_result_codes", nullptr);
    check(sqlite3_busy_timeout(db_, 10000), "sqlite3_busy_timeout", nullptr);
  }
  ~Db() {
    for (auto& [sql, stmt] : stmts_) sqlite3_finalize(stmt);  // returns the last step's error: already reported
    const int rc = sqlite3_close(db_);
    if (rc != SQLITE_OK) std::cerr << "dem-server: closing the database failed: " << sqlite3_errstr(rc) << std::endl;
  }
  Db(const Db&) = delete;
  Db& operator=(const Db&) = delete;

  sqlite3* get() const { return db_; }

  [[noreturn]] void raise(int rc, const char* what, const char* sql) const {
    std::string msg = std::string("SQLite ") + what + " failed (" + sqlite3_errstr(rc) + "): " + sqlite3_errmsg(db_);
    if (sql) msg += " [SQL: " + std::string(sql) + "]";
    throw StoreError(msg);
  }
  void check(int rc, const char* what, const char* sql) const {
    if (rc != SQLITE_OK) raise(rc, what, sql);
  }

  /// Runs one or more statements without results.
  void exec(const char* sql) {
    char* err = nullptr;
    const int rc = sqlite3_exec(db_, sql, nullptr, nullptr, &err);
    if (rc != SQLITE_OK) {
      std::string msg = std::string("SQLite exec failed (") + sqlite3_errstr(rc) + "): " + (err ? err : sqlite3_errmsg(db_)) +
                        " [SQL: " + sql + "]";
      sqlite3_free(err);
      throw StoreError(msg);
    }
  }

  sqlite3_stmt* prepared(const char* sql) {
    auto it = stmts_.find(sql);
    if (it != stmts_.end()) return it->second;
    sqlite3_stmt* stmt = nullptr;
    check(sqlite3_prepare_v3(db_, sql, -1, SQLITE_PREPARE_PERSISTENT, &stmt, nullptr), "prepare", sql);
    stmts_.emplace(sql, stmt);
    return stmt;
  }

 private:
  sqlite3* db_ = nullptr;
  std::unordered_map<std::string, sqlite3_stmt*> stmts_;
};

/// One use of a cached prepared statement; reset on destruction.
class Query {
 public:
  Query(Db& db, const char* sql) : db_(db), sql_(sql), stmt_(db.prepared(sql)) {}
  ~Query() {
    sqlite3_reset(stmt_);
    sqlite3_clear_bindings(stmt_);
  }
  Query(const Query&) = delete;
  Query& operator=(const Query&) = delete;

  Query& i64(int i, std::int64_t v) {
    db_.check(sqlite3_bind_int64(stmt_, i, v), "bind", sql_);
    return *this;
  }
  Query& text(int i, const std::string& v) {
    db_.check(sqlite3_bind_text(stmt_, i, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT), "bind", sql_);
    return *this;
  }
  Query& text_or_null(int i, const std::string& v) { return v.empty() ? null(i) : text(i, v); }
  Query& blob(int i, const std::string& v) {
    db_.check(sqlite3_bind_blob(stmt_, i, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT), "bind", sql_);
    return *this;
  }
  Query& null(int i) {
    db_.check(sqlite3_bind_null(stmt_, i), "bind", sql_);
    return *this;
  }
  Query& f64(int i, double v) {
    db_.check(sqlite3_bind_double(stmt_, i, v), "bind", sql_);
    return *this;
  }

  /// True when a row is ready, false when done.
  bool step() {
    const int rc = sqlite3_step(stmt_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    db_.raise(rc, "step", sql_);
  }
  /// A statement without a result row.
  void run() {
    if (step()) throw StoreError(std::string("unexpected result row [SQL: ") + sql_ + "]");
  }
  int changes() const { return sqlite3_changes(db_.get()); }

  std::int64_t col_i64(int c) const { return sqlite3_column_int64(stmt_, c); }
  double col_f64(int c) const { return sqlite3_column_double(stmt_, c); }
  bool col_null(int c) const { return sqlite3_column_type(stmt_, c) == SQLITE_NULL; }
  std::string col_text(int c) const {
    const unsigned char* p = sqlite3_column_text(stmt_, c);
    const int n = sqlite3_column_bytes(stmt_, c);
    return p ? std::string(reinterpret_cast<const char*>(p), static_cast<std::size_t>(n)) : std::string();
  }
  std::string col_blob(int c) const {
    const void* p = sqlite3_column_blob(stmt_, c);
    const int n = sqlite3_column_bytes(stmt_, c);
    return p ? std::string(static_cast<const char*>(p), static_cast<std::size_t>(n)) : std::string();
  }

 private:
  Db& db_;
  const char* sql_;
  sqlite3_stmt* stmt_;
};

/// BEGIN IMMEDIATE ... COMMIT; rolled back unless committed.
class Transaction {
 public:
  explicit Transaction(Db& db) : db_(db) { db_.exec("BEGIN IMMEDIATE"); }
  ~Transaction() {
    if (!done_) sqlite3_exec(db_.get(), "ROLLBACK", nullptr, nullptr, nullptr);  // nothing to do on failure
  }
  Transaction(const Transaction&) = delete;
  Transaction& operator=(const Transaction&) = delete;
  void commit() {
    db_.exec("COMMIT");
    done_ = true;
  }

 private:
  Db& db_;
  bool done_ = false;
};

// --- Schema -----------------------------------------------------------------------------------------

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

#define DEM_JOB_COLUMNS                                                                                        \
  "id, kind, state, spec, sweep, depends_on, attempt, worker, create_time_ms, start_time_ms, end_time_ms, "  \
  "error, progress, cancel_requested, result, "                                                              \
  "(SELECT coalesce(max(seq), 0) FROM samples WHERE samples.job_id = jobs.id), owner, "                      \
  "(SELECT meta FROM checkpoints WHERE checkpoints.job_id = jobs.id)"

template <class Message>
Message parse(const std::string& bytes, const char* what, std::int64_t id) {
  Message m;
  if (!m.ParseFromString(bytes)) throw StoreError(std::string("corrupt ") + what + " of job " + std::to_string(id));
  return m;
}

std::string serialize(const google::protobuf::Message& m) {
  std::string out;
  if (!m.SerializeToString(&out)) throw StoreError(std::string("cannot serialize ") + m.GetTypeName());
  return out;
}

v1::Job job_from_row(const Query& q) {
  v1::Job job;
  const std::int64_t id = q.col_i64(0);
  job.set_id(id);
  job.set_name("jobs/" + std::to_string(id));
  *job.mutable_spec() = parse<v1::JobSpec>(q.col_blob(3), "spec", id);
  job.set_state(static_cast<v1::JobState>(q.col_i64(2)));
  job.set_sweep(q.col_text(4));
  job.set_depends_on(q.col_i64(5));
  job.set_attempt(static_cast<std::int32_t>(q.col_i64(6)));
  job.set_worker(q.col_text(7));
  job.set_create_time_ms(q.col_i64(8));
  job.set_start_time_ms(q.col_i64(9));
  job.set_end_time_ms(q.col_i64(10));
  job.set_error(q.col_text(11));
  if (!q.col_null(12)) *job.mutable_progress() = parse<v1::Progress>(q.col_blob(12), "progress", id);
  job.set_cancel_requested(q.col_i64(13) != 0);
  if (!q.col_null(14)) {
    const auto r = parse<v1::CompleteRequest>(q.col_blob(14), "result", id);
    if (r.has_macro()) *job.mutable_macro() = r.macro();
    job.set_porosity(r.porosity());
    job.set_rd_reached(r.rd_reached());
    if (r.has_bounds()) *job.mutable_bounds() = r.bounds();
    *job.mutable_warnings() = r.warnings();
  }
  if (!job.has_bounds() && job.spec().has_bounds()) *job.mutable_bounds() = job.spec().bounds();
  job.set_sample_count(q.col_i64(15));
  job.set_owner(q.col_text(16));
  if (!q.col_null(17)) *job.mutable_checkpoint() = parse<v1::Checkpoint>(q.col_blob(17), "checkpoint", id);
  return job;
}

/// The kind's name as core names it (dem::job_kind_name); "unknown" for a value no kind has.
const char* kind_text(v1::JobKind kind) {
  try {
    return dem::job_kind_name(wire::from_proto(kind));
  } catch (const std::invalid_argument&) {
    return "unknown";
  }
}

std::string job_label(std::int64_t id, v1::JobKind kind) {
  return "job " + std::to_string(id) + " (" + kind_text(kind) + ")";
}

/// Jobs that other jobs wait for (depends_on), whose results the store caches.
bool is_dependency_kind(v1::JobKind kind) {
  return kind == v1::JOB_KIND_POROSITY_BOUNDS || kind == v1::JOB_KIND_PREPARATION;
}

void give_bounds(v1::JobSpec& spec, const v1::PorosityBounds& bounds) {
  *spec.mutable_bounds() = bounds;
  spec.set_bounds_given(false);
}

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

RequestError not_found(std::int64_t id) {
  return RequestError(Code::NotFound, "job " + std::to_string(id) + " not found");
}

}  // namespace

// --- Store ------------------------------------------------------------------------------------------

struct Store::Impl {
  Impl(const std::string& path, StoreOptions opts) : options(std::move(opts)), db(path) {}

  StoreOptions options;
  std::mutex mu;
  Db db;

  /// What one operation did, delivered after commit and unlock.
  struct Effects {
    Change change;
    std::vector<std::string> log;
    void touched(std::int64_t id) { change.jobs.push_back(id); }
  };

  void deliver(const Effects& fx) const {
    for (const std::string& line : fx.log) {
      if (options.log) {
        options.log(line);
      } else {
        std::cerr << "dem-server: " << line << std::endl;
      }
    }
    if (options.on_change && (!fx.change.jobs.empty() || fx.change.queued)) options.on_change(fx.change);
  }

  int user_version() {
    Query q(db, "PRAGMA user_version");
    if (!q.step()) throw StoreError("PRAGMA user_version returned nothing");
    return static_cast<int>(q.col_i64(0));
  }

  void configure() {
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

  void migrate(const std::string& path) {
    for (;;) {
      Transaction txn(db);
      const int version = user_version();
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

  std::optional<v1::Job> find(std::int64_t id) {
    Query q(db, "SELECT " DEM_JOB_COLUMNS " FROM jobs WHERE id = ?1");
    q.i64(1, id);
    if (!q.step()) return std::nullopt;
    return job_from_row(q);
  }
  v1::Job load(std::int64_t id) {
    auto job = find(id);
    if (!job) throw not_found(id);
    return *std::move(job);
  }

  std::int64_t insert_job(const v1::JobSpec& spec, v1::JobState state, const std::string& sweep,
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
    return sqlite3_last_insert_rowid(db.get());
  }

  /// Submit's work inside the caller's lock and transaction (Store::submit, campaign rounds): the
  /// quotas, the sweep, porosity bounds (cached, running or a new job) and the job row.
  std::int64_t submit_in(const v1::JobSpec& spec_in, const std::string& sweep, const std::string& owner,
                         std::int64_t now, Effects& fx) {
    const SubmissionLimits& limits = options.limits;
    v1::JobSpec spec = spec_in;
    // Quotas inside the transaction, so that concurrent submissions cannot both pass the count.
    {
      Query q(db, "SELECT count(*) FROM jobs WHERE owner = ?1 AND state IN (?2, ?3, ?4)");
      q.text(1, owner).i64(2, v1::JOB_STATE_WAITING).i64(3, v1::JOB_STATE_QUEUED).i64(4, v1::JOB_STATE_RUNNING);
      const std::int64_t n = q.step() ? q.col_i64(0) : 0;
      if (n >= limits.max_unfinished_per_owner)
        throw RequestError(Code::ResourceExhausted,
                           "unfinished jobs of " + (owner.empty() ? std::string("this server") : "token " + owner) +
                               " = " + std::to_string(n) + ": allowed at most " +
                               std::to_string(limits.max_unfinished_per_owner) +
                               " waiting, queued or running (--max-unfinished-per-token)");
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

  /// How a new job starts: queued, or waiting for the job (depends_on) that makes its dependency;
  /// key: jobs.bounds_key, the key of what the job makes (porosity-bounds, preparation: found by it
  /// while unfinished) or, for the others, of what it waits for.
  struct Resolved {
    v1::JobState state = v1::JOB_STATE_QUEUED;
    std::int64_t depends_on = 0;
    std::string key;
    std::string note;  ///< for the log line
  };

  /// Inserts a job after resolving its dependency (which may insert the dependency job first, with
  /// its own dependency: triaxial -> preparation -> porosity bounds).
  std::int64_t insert_resolved(v1::JobSpec spec, const std::string& sweep, const std::string& owner,
                               std::int64_t now, Effects& fx) {
    const Resolved r = resolve(spec, owner, now, fx);
    const std::int64_t id = insert_job(spec, r.state, sweep, r.depends_on, r.key, owner, now);
    fx.touched(id);
    if (r.state == v1::JOB_STATE_QUEUED) fx.change.queued = true;
    fx.log.push_back(job_label(id, spec.kind()) + " submitted: " + wire::state_name(r.state) + r.note);
    return id;
  }

  /// The dependency of `spec`: a cached result written into it, or a job to wait for.
  Resolved resolve(v1::JobSpec& spec, const std::string& owner, std::int64_t now, Effects& fx) {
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

  /// r waits for the unfinished job of `kind` under `key`, or for a new one of spec `dependency`.
  void wait_for(Resolved& r, v1::JobKind kind, const std::string& key, const v1::JobSpec& dependency,
                const std::string& owner, std::int64_t now, Effects& fx) {
    r.depends_on = active_job(key, kind);
    if (r.depends_on == 0) r.depends_on = insert_resolved(dependency, {}, owner, now, fx);
    r.state = v1::JOB_STATE_WAITING;
    r.note = std::string(" for ") + kind_text(kind) + " job " + std::to_string(r.depends_on);
  }

  /// The cached bounds of `key`. An entry that fails today's checks (cached before the server
  /// checked workers' results) is evicted, so that the bounds are found again.
  std::optional<v1::PorosityBounds> cached_bounds(const std::string& key) {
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

  /// The succeeded preparation job whose prepared sample has this key (the oldest), or 0.
  std::int64_t cached_preparation(const std::string& key) {
    Query q(db,
            "SELECT p.job_id FROM prepared_samples p JOIN jobs j ON j.id = p.job_id "
            "WHERE p.key = ?1 AND j.state = ?2 ORDER BY p.job_id LIMIT 1");
    q.text(1, key).i64(2, v1::JOB_STATE_SUCCEEDED);
    return q.step() ? q.col_i64(0) : 0;
  }

  v1::JobSpec spec_of(std::int64_t id) {
    Query q(db, "SELECT spec FROM jobs WHERE id = ?1");
    q.i64(1, id);
    if (!q.step()) throw StoreError("job " + std::to_string(id) + " vanished");
    return parse<v1::JobSpec>(q.col_blob(0), "spec", id);
  }

  /// spec starts from the prepared sample of preparation job p, with the bounds it was prepared with.
  void give_prepared_sample(v1::JobSpec& spec, std::int64_t p) {
    give_bounds(spec, spec_of(p).bounds());
    spec.set_prepared_sample_job(p);
  }

  /// A job of this kind and key that has not ended, or 0.
  std::int64_t active_job(const std::string& key, v1::JobKind kind) {
    Query q(db,
            "SELECT id FROM jobs WHERE bounds_key = ?1 AND kind = ?2 AND state IN (?3, ?4, ?5) "
            "ORDER BY id LIMIT 1");
    q.text(1, key).i64(2, kind);
    q.i64(3, v1::JOB_STATE_WAITING).i64(4, v1::JOB_STATE_QUEUED).i64(5, v1::JOB_STATE_RUNNING);
    return q.step() ? q.col_i64(0) : 0;
  }

  std::vector<std::int64_t> waiting_dependents(std::int64_t dependency) {
    std::vector<std::int64_t> ids;
    Query q(db, "SELECT id FROM jobs WHERE depends_on = ?1 AND state = ?2 ORDER BY id");
    q.i64(1, dependency).i64(2, v1::JOB_STATE_WAITING);
    while (q.step()) ids.push_back(q.col_i64(0));
    return ids;
  }

  /// A porosity-bounds or preparation job succeeded: cache its result (bounds: bounds_cache; a
  /// prepared sample is in prepared_samples already) and queue every job waiting for it, with it.
  void resolve_dependents(std::int64_t job, v1::JobKind kind, const v1::PorosityBounds& bounds, std::int64_t now,
                          Effects& fx) {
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

  /// The dependency key of a job (jobs.bounds_key), empty when it has none.
  std::string spec_key(std::int64_t id) {
    Query q(db, "SELECT coalesce(bounds_key, '') FROM jobs WHERE id = ?1");
    q.i64(1, id);
    return q.step() ? q.col_text(0) : std::string();
  }

  /// A dependency job failed or was cancelled: every job waiting for it fails, and so on down the
  /// chain (a preparation job waiting for failed bounds fails its own dependents).
  void fail_dependents(std::int64_t dependency, const std::string& error, std::int64_t now, Effects& fx) {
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

  bool has_prepared_sample(std::int64_t id) {
    Query q(db, "SELECT 1 FROM prepared_samples WHERE job_id = ?1");
    q.i64(1, id);
    return q.step();
  }

  /// A finished job needs its checkpoint no more (they are the largest rows).
  void drop_checkpoint(std::int64_t id) {
    Query d(db, "DELETE FROM checkpoints WHERE job_id = ?1");
    d.i64(1, id).run();
  }

  /// A job ended without success: its own row, then its dependents.
  void end_unsuccessfully(std::int64_t id, v1::JobKind kind, v1::JobState state, const std::string& error,
                          std::int64_t now, Effects& fx) {
    Query u(db,
            "UPDATE jobs SET state = ?2, error = ?3, end_time_ms = ?4, lease_deadline_ms = NULL WHERE id = ?1");
    u.i64(1, id).i64(2, state).text(3, error).i64(4, now).run();
    drop_checkpoint(id);
    fx.touched(id);
    fx.log.push_back(job_label(id, kind) + (state == v1::JOB_STATE_CANCELLED ? " cancelled: " : " failed: ") + error);
    if (is_dependency_kind(kind)) {
      // A prepared sample uploaded before the job failed is no result: never shared.
      Query d(db, "DELETE FROM prepared_samples WHERE job_id = ?1");
      d.i64(1, id).run();
      const std::string why = std::string(kind_text(kind)) + " job " + std::to_string(id) +
                              (state == v1::JOB_STATE_CANCELLED ? " was cancelled" : " failed: " + error);
      fail_dependents(id, why, now, fx);
    }
  }

  /// QUEUED again (after a lease expiry or a hand-back); its checkpoint stays for the next lease.
  void requeue(std::int64_t id, v1::JobKind kind, const std::string& why, Effects& fx) {
    Query u(db, "UPDATE jobs SET state = ?2 WHERE id = ?1");
    u.i64(1, id).i64(2, v1::JOB_STATE_QUEUED).run();
    fx.touched(id);
    fx.change.queued = true;
    fx.log.push_back(job_label(id, kind) + " " + why);
  }

  struct LeaseRow {
    v1::JobState state;
    v1::JobKind kind;
    std::string lease_id;
    bool cancel_requested;
    std::int64_t max_seq;
  };
  /// A WAITING or QUEUED job ends CANCELLED now; a RUNNING one gets cancel_requested (its worker stops it).
  void cancel_unfinished(std::int64_t id, const LeaseRow& row, const std::string& why, std::int64_t now, Effects& fx) {
    if (row.state == v1::JOB_STATE_RUNNING) {
      if (row.cancel_requested) return;
      Query u(db, "UPDATE jobs SET cancel_requested = 1 WHERE id = ?1");
      u.i64(1, id).run();
      fx.touched(id);
      fx.log.push_back(job_label(id, row.kind) + ": cancel requested");
    } else {
      end_unsuccessfully(id, row.kind, v1::JOB_STATE_CANCELLED, why, now, fx);
    }
  }

  /// The step of a stored sample (the one before the next a worker sends).
  std::int64_t sample_step(std::int64_t id, std::int64_t seq) {
    Query q(db, "SELECT data FROM samples WHERE job_id = ?1 AND seq = ?2");
    q.i64(1, id).i64(2, seq);
    if (!q.step()) throw StoreError("sample " + std::to_string(seq) + " of job " + std::to_string(id) + " missing");
    return parse<v1::Sample>(q.col_blob(0), "sample", id).step();
  }
  /// The owner rule of Store::cancel: `by` owns the job, and (unless admin) no job of another owner
  /// waits on it.
  void require_job_owner(std::int64_t id, const Caller& by) {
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
  /// The owner rule of Store::submit for a sweep: its first job's owner, or for the sweep of an existing
  /// campaign ("campaign-ID") the campaign's owner.
  void require_sweep_owner(const std::string& sweep, const Caller& by) {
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
  LeaseRow lease_row(std::int64_t id) {
    Query q(db,
            "SELECT state, kind, coalesce(lease_id, ''), cancel_requested, "
            "(SELECT coalesce(max(seq), 0) FROM samples WHERE samples.job_id = jobs.id) FROM jobs WHERE id = ?1");
    q.i64(1, id);
    if (!q.step()) throw not_found(id);
    return {static_cast<v1::JobState>(q.col_i64(0)), static_cast<v1::JobKind>(q.col_i64(1)), q.col_text(2),
            q.col_i64(3) != 0, q.col_i64(4)};
  }
  /// A checkpoint or a prepared sample: 1..--max-checkpoint-bytes bytes.
  void require_upload_size(const std::string& what, const std::string& data) const {
    const std::int64_t max = options.max_checkpoint_bytes;
    if (data.empty() || static_cast<std::int64_t>(data.size()) > max)
      throw RequestError(Code::InvalidArgument, what + " size = " + std::to_string(data.size()) + " bytes: allowed 1.." +
                                                    std::to_string(max) + " (--max-checkpoint-bytes)");
  }

  /// Every upload under a lease renews it: the new deadline (now + the lease timeout), stored.
  std::int64_t renew_lease(std::int64_t id, std::int64_t now) {
    const std::int64_t deadline = now + options.lease_timeout_ms;
    Query q(db, "UPDATE jobs SET lease_deadline_ms = ?2 WHERE id = ?1");
    q.i64(1, id).i64(2, deadline).run();
    return deadline;
  }
  static void require_current(const LeaseRow& row, const std::string& lease_id, std::int64_t id) {
    if (row.state != v1::JOB_STATE_RUNNING || row.lease_id.empty() || row.lease_id != lease_id)
      throw RequestError(Code::FailedPrecondition,
                         "lease " + lease_id + " is not current for job " + std::to_string(id));
  }
};

Store::Store(const std::string& path, StoreOptions options) : impl_(std::make_unique<Impl>(path, std::move(options))) {
  impl_->configure();
  impl_->migrate(path);
}

Store::~Store() = default;

int Store::schema_version() {
  std::lock_guard lock(impl_->mu);
  return impl_->user_version();
}

std::int64_t Store::lease_timeout_ms() const { return impl_->options.lease_timeout_ms; }
std::int64_t Store::max_checkpoint_bytes() const { return impl_->options.max_checkpoint_bytes; }
const SubmissionLimits& Store::limits() const { return impl_->options.limits; }

v1::Job Store::submit(const v1::JobSpec& spec, const std::string& sweep, const Caller& by, std::int64_t now) {
  validate_submission(spec, sweep, impl_->options.limits);
  Impl::Effects fx;
  v1::Job job;
  {
    std::lock_guard lock(impl_->mu);
    Transaction txn(impl_->db);
    if (!sweep.empty()) impl_->require_sweep_owner(sweep, by);
    job = impl_->load(impl_->submit_in(spec, sweep, by.name, now, fx));
    txn.commit();
  }
  impl_->deliver(fx);
  return job;
}

v1::Job Store::get_job(std::int64_t id) {
  std::lock_guard lock(impl_->mu);
  return impl_->load(id);
}

std::int64_t Store::job_count() {
  std::lock_guard lock(impl_->mu);
  Query q(impl_->db, "SELECT count(*) FROM jobs");
  return q.step() ? q.col_i64(0) : 0;
}

namespace {

/// Fills every named value of a proto enum but 0 (UNSPECIFIED) with the counts of `sql`
/// (SELECT state, count(*) ... GROUP BY state), 0 for states without rows.
template <class State, class IsValid>
std::map<State, std::int64_t> counts_by_state(Db& db, const char* sql, int max_state, IsValid is_valid) {
  std::map<State, std::int64_t> counts;
  for (int s = 1; s <= max_state; ++s)
    if (is_valid(s)) counts[static_cast<State>(s)] = 0;
  Query q(db, sql);
  while (q.step()) {
    const auto state = q.col_i64(0);
    if (is_valid(static_cast<int>(state)) && state != 0) counts[static_cast<State>(state)] = q.col_i64(1);
  }
  return counts;
}

}  // namespace

std::map<v1::JobState, std::int64_t> Store::job_counts_by_state() {
  std::lock_guard lock(impl_->mu);
  return counts_by_state<v1::JobState>(impl_->db, "SELECT state, count(*) FROM jobs GROUP BY state",
                                       v1::JobState_MAX, v1::JobState_IsValid);
}

std::map<v1::CampaignState, std::int64_t> Store::campaign_counts_by_state() {
  std::lock_guard lock(impl_->mu);
  return counts_by_state<v1::CampaignState>(impl_->db, "SELECT state, count(*) FROM campaigns GROUP BY state",
                                            v1::CampaignState_MAX, v1::CampaignState_IsValid);
}

JobPage Store::list_jobs(const JobFilter& filter, int page_size, const std::string& page_token) {
  if (page_size < 0 || page_size > kMaxPageSize)
    throw RequestError(Code::InvalidArgument, "page_size = " + std::to_string(page_size) + ": allowed 0 (default " +
                                                  std::to_string(kDefaultPageSize) + ") to " +
                                                  std::to_string(kMaxPageSize));
  if (page_size == 0) page_size = kDefaultPageSize;
  // An unknown enum value would match no job: say so instead of an empty page.
  if (!v1::JobState_IsValid(filter.state))
    throw RequestError(Code::InvalidArgument, "state = " + std::to_string(filter.state) +
                                                  ": allowed 0 (every state) or a JobState");
  if (!v1::JobKind_IsValid(filter.kind))
    throw RequestError(Code::InvalidArgument, "kind = " + std::to_string(filter.kind) +
                                                  ": allowed 0 (every kind) or a JobKind");
  std::int64_t after = 0;
  if (!page_token.empty()) {
    bool ok = page_token.size() <= 18;
    for (char c : page_token) ok = ok && c >= '0' && c <= '9';
    if (ok) after = std::stoll(page_token);
    if (!ok || after <= 0)
      throw RequestError(Code::InvalidArgument, "page_token = " + shown_text(page_token) + ": not a token from ListJobs");
  }
  JobPage page;
  std::lock_guard lock(impl_->mu);
  Query q(impl_->db,
          "SELECT " DEM_JOB_COLUMNS
          " FROM jobs WHERE id > ?1 AND (?2 = 0 OR state = ?2) AND (?3 = 0 OR kind = ?3) "
          "AND (?4 = '' OR sweep = ?4) ORDER BY id LIMIT ?5");
  q.i64(1, after).i64(2, filter.state).i64(3, filter.kind).text(4, filter.sweep).i64(5, page_size + 1);
  while (q.step()) {
    if (static_cast<int>(page.jobs.size()) == page_size) {
      page.next_page_token = std::to_string(page.jobs.back().id());
      break;
    }
    page.jobs.push_back(job_from_row(q));
  }
  return page;
}

v1::Job Store::cancel(std::int64_t id, const Caller& by, std::int64_t now) {
  Impl::Effects fx;
  v1::Job job;
  {
    std::lock_guard lock(impl_->mu);
    Transaction txn(impl_->db);
    const Impl::LeaseRow row = impl_->lease_row(id);
    impl_->require_job_owner(id, by);
    switch (row.state) {
      case v1::JOB_STATE_WAITING:
      case v1::JOB_STATE_QUEUED:
      case v1::JOB_STATE_RUNNING:
        impl_->cancel_unfinished(id, row, "cancelled by user", now, fx);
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
    job = impl_->load(id);
    txn.commit();
  }
  impl_->deliver(fx);
  return job;
}

std::vector<v1::Sample> Store::samples_after(std::int64_t id, std::int64_t after_seq, int limit) {
  std::vector<v1::Sample> out;
  std::lock_guard lock(impl_->mu);
  Query q(impl_->db, "SELECT data FROM samples WHERE job_id = ?1 AND seq > ?2 ORDER BY seq LIMIT ?3");
  q.i64(1, id).i64(2, after_seq).i64(3, limit > 0 ? limit : -1);
  while (q.step()) out.push_back(parse<v1::Sample>(q.col_blob(0), "sample", id));
  return out;
}

JobResults Store::results(std::int64_t id) {
  JobResults r;
  std::lock_guard lock(impl_->mu);  // the job and its samples agree: every write takes this lock too
  r.job = impl_->load(id);
  {
    Query q(impl_->db, "SELECT result_json FROM jobs WHERE id = ?1");
    q.i64(1, id);
    if (q.step() && r.job.state() == v1::JOB_STATE_SUCCEEDED) r.result_json = q.col_text(0);
  }
  {
    Query q(impl_->db, "SELECT data FROM samples WHERE job_id = ?1 ORDER BY seq");
    q.i64(1, id);
    while (q.step()) r.samples.push_back(parse<v1::Sample>(q.col_blob(0), "sample", id));
  }
  return r;
}

std::vector<v1::Sweep> Store::list_sweeps() {
  std::vector<v1::Sweep> out;
  std::lock_guard lock(impl_->mu);
  Query q(impl_->db,
          "SELECT name, create_time_ms, (SELECT count(*) FROM jobs WHERE jobs.sweep = sweeps.name) "
          "FROM sweeps ORDER BY name");
  while (q.step()) {
    v1::Sweep& s = out.emplace_back();
    s.set_name(q.col_text(0));
    s.set_create_time_ms(q.col_i64(1));
    s.set_jobs(static_cast<std::int32_t>(q.col_i64(2)));
  }
  return out;
}

std::optional<LeaseGrant> Store::lease(const std::string& worker, std::int64_t now) {
  Impl::Effects fx;
  LeaseGrant grant;
  {
    std::lock_guard lock(impl_->mu);
    Transaction txn(impl_->db);
    std::int64_t id = 0;
    {
      Query q(impl_->db, "SELECT id FROM jobs WHERE state = ?1 ORDER BY id LIMIT 1");
      q.i64(1, v1::JOB_STATE_QUEUED);
      if (q.step()) id = q.col_i64(0);
    }
    if (id == 0) {
      txn.commit();
      return std::nullopt;
    }
    grant.lease_id = new_lease_id();
    grant.deadline_ms = now + impl_->options.lease_timeout_ms;
    Query u(impl_->db,
            "UPDATE jobs SET state = ?2, attempt = attempt + 1, lease_id = ?3, worker = ?4, lease_deadline_ms = ?5, "
            "cancel_requested = 0, start_time_ms = CASE WHEN start_time_ms = 0 THEN ?6 ELSE start_time_ms END "
            "WHERE id = ?1");
    u.i64(1, id).i64(2, v1::JOB_STATE_RUNNING).text(3, grant.lease_id).text(4, worker);
    u.i64(5, grant.deadline_ms).i64(6, now).run();
    grant.job = impl_->load(id);
    txn.commit();
    fx.touched(id);
    fx.log.push_back(job_label(id, grant.job.spec().kind()) + " running: attempt " +
                     std::to_string(grant.job.attempt()) + " on " + worker);
  }
  impl_->deliver(fx);
  return grant;
}

ReportReply Store::report(const v1::ReportRequest& request, std::int64_t now) {
  const std::int64_t id = request.job_id();
  Impl::Effects fx;
  ReportReply reply;
  std::string refused;  // why the worker's report was refused, if it was
  {
    std::lock_guard lock(impl_->mu);
    Transaction txn(impl_->db);
    const Impl::LeaseRow row = impl_->lease_row(id);
    Impl::require_current(row, request.lease_id(), id);
    // First every check, then the writes: a refused report leaves nothing of itself.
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
      txn.commit();
    } else {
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
      txn.commit();
      if (request.samples_size() > 0 || request.has_progress()) fx.touched(id);
    }
  }
  impl_->deliver(fx);
  if (!refused.empty())
    throw RequestError(Code::InvalidArgument, "Report of job " + std::to_string(id) + " refused: " + refused);
  return reply;
}

void Store::complete(const v1::CompleteRequest& request, std::int64_t now) {
  const std::int64_t id = request.job_id();
  Impl::Effects fx;
  std::string refused;  // why the worker's result was refused, if it was
  {
    std::lock_guard lock(impl_->mu);
    Transaction txn(impl_->db);
    const Impl::LeaseRow row = impl_->lease_row(id);
    if (row.state == v1::JOB_STATE_SUCCEEDED && !row.lease_id.empty() && row.lease_id == request.lease_id()) {
      txn.commit();  // a repeated Complete (the reply was lost): nothing to do
      return;
    }
    Impl::require_current(row, request.lease_id(), id);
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
      txn.commit();
    } else {
      if (row.kind == v1::JOB_KIND_PREPARATION && !impl_->has_prepared_sample(id))
        throw RequestError(Code::FailedPrecondition, "prepared sample: not stored for preparation job " +
                                                         std::to_string(id) +
                                                         ": send it (PutPreparedSample) before Complete");
      v1::CompleteRequest result;
      if (request.has_bounds()) *result.mutable_bounds() = request.bounds();
      if (request.has_macro()) *result.mutable_macro() = request.macro();
      result.set_porosity(request.porosity());
      result.set_rd_reached(request.rd_reached());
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
      txn.commit();
    }
  }
  impl_->deliver(fx);
  if (!refused.empty())
    throw RequestError(Code::InvalidArgument, "Complete of job " + std::to_string(id) + " refused: " + refused);
}

void Store::fail(const v1::FailRequest& request, std::int64_t now) {
  const std::int64_t id = request.job_id();
  Impl::Effects fx;
  {
    std::lock_guard lock(impl_->mu);
    Transaction txn(impl_->db);
    const Impl::LeaseRow row = impl_->lease_row(id);
    if ((row.state == v1::JOB_STATE_FAILED || row.state == v1::JOB_STATE_CANCELLED) && !row.lease_id.empty() &&
        row.lease_id == request.lease_id()) {
      txn.commit();  // a repeated Fail
      return;
    }
    Impl::require_current(row, request.lease_id(), id);
    if (request.cancelled()) {
      // On request: the same message as a cancel before the start. Otherwise the worker's reason.
      std::string why = row.cancel_requested ? "cancelled by user" : "cancelled by the worker";
      if (!row.cancel_requested && !request.error().empty()) why += ": " + request.error();
      impl_->end_unsuccessfully(id, row.kind, v1::JOB_STATE_CANCELLED, why, now, fx);
    } else {
      impl_->end_unsuccessfully(id, row.kind, v1::JOB_STATE_FAILED,
                                request.error().empty() ? "failed without a message" : request.error(), now, fx);
    }
    txn.commit();
  }
  impl_->deliver(fx);
}

std::vector<std::int64_t> Store::expire_leases(std::int64_t now) {
  Impl::Effects fx;
  std::vector<std::int64_t> expired;
  {
    std::lock_guard lock(impl_->mu);
    Transaction txn(impl_->db);
    struct Row {
      std::int64_t id;
      v1::JobKind kind;
      bool cancel;
      std::int64_t expiries;  // including this one
      std::string worker;
    };
    std::vector<Row> rows;
    {
      Query q(impl_->db,
              "SELECT id, kind, cancel_requested, lease_expiries + 1, worker FROM jobs "
              "WHERE state = ?1 AND lease_deadline_ms < ?2 ORDER BY id");
      q.i64(1, v1::JOB_STATE_RUNNING).i64(2, now);
      while (q.step())
        rows.push_back({q.col_i64(0), static_cast<v1::JobKind>(q.col_i64(1)), q.col_i64(2) != 0, q.col_i64(3),
                        q.col_text(4)});
    }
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
        impl_->end_unsuccessfully(r.id, r.kind, v1::JOB_STATE_CANCELLED, "cancelled by user", now, fx);
      } else if (r.expiries >= impl_->options.max_lease_expiries) {
        impl_->end_unsuccessfully(r.id, r.kind, v1::JOB_STATE_FAILED,
                                  "its lease expired " + std::to_string(r.expiries) +
                                      " times (workers died or lost the server; last on " + r.worker + ")",
                                  now, fx);
      } else {
        impl_->requeue(r.id, r.kind, "queued again", fx);
      }
    }
    txn.commit();
  }
  impl_->deliver(fx);
  return expired;
}

std::int64_t Store::put_checkpoint(std::int64_t id, const std::string& lease_id, const v1::Checkpoint& meta_in,
                                   const std::string& data, std::int64_t now) {
  if (meta_in.samples() < 0 || meta_in.step() < 0)
    throw RequestError(Code::InvalidArgument, "checkpoint.samples = " + std::to_string(meta_in.samples()) +
                                                  ", checkpoint.step = " + std::to_string(meta_in.step()) +
                                                  ": allowed >= 0");
  impl_->require_upload_size("checkpoint", data);
  std::int64_t deadline = 0;
  Impl::Effects fx;
  {
    std::lock_guard lock(impl_->mu);
    Transaction txn(impl_->db);
    const Impl::LeaseRow row = impl_->lease_row(id);
    Impl::require_current(row, lease_id, id);
    // A checkpoint counting samples the server has not stored would make a resumed job skip them.
    if (meta_in.samples() > row.max_seq)
      throw RequestError(Code::FailedPrecondition, "checkpoint of job " + std::to_string(id) + " counts " +
                                                       std::to_string(meta_in.samples()) + " samples but " +
                                                       std::to_string(row.max_seq) +
                                                       " are stored: report the samples first");
    v1::Checkpoint meta = meta_in;
    meta.set_size_bytes(static_cast<std::int64_t>(data.size()));
    meta.set_time_ms(now);
    {
      Query q(impl_->db, "SELECT attempt FROM jobs WHERE id = ?1");
      q.i64(1, id);
      if (q.step()) meta.set_attempt(static_cast<std::int32_t>(q.col_i64(0)));
    }
    {
      Query q(impl_->db, "INSERT OR REPLACE INTO checkpoints (job_id, meta, data) VALUES (?1, ?2, ?3)");
      q.i64(1, id).blob(2, serialize(meta)).blob(3, data).run();
    }
    deadline = impl_->renew_lease(id, now);
    txn.commit();
    fx.touched(id);
  }
  impl_->deliver(fx);
  return deadline;
}

std::int64_t Store::put_prepared_sample(std::int64_t id, const std::string& lease_id, const std::string& data,
                                       std::int64_t now) {
  impl_->require_upload_size("prepared sample", data);  // a prepared sample is a checkpoint's Simulation
  std::int64_t deadline = 0;
  Impl::Effects fx;
  {
    std::lock_guard lock(impl_->mu);
    Transaction txn(impl_->db);
    const Impl::LeaseRow row = impl_->lease_row(id);
    Impl::require_current(row, lease_id, id);
    if (row.kind != v1::JOB_KIND_PREPARATION)
      throw RequestError(Code::InvalidArgument, "prepared sample for " + job_label(id, row.kind) +
                                                    ": allowed only for a preparation job");
    {
      Query q(impl_->db,
              "INSERT OR REPLACE INTO prepared_samples (job_id, key, data, create_time_ms) VALUES (?1, ?2, ?3, ?4)");
      q.i64(1, id).text(2, impl_->spec_key(id)).blob(3, data).i64(4, now).run();
    }
    deadline = impl_->renew_lease(id, now);
    txn.commit();
    fx.touched(id);
  }
  impl_->deliver(fx);
  return deadline;
}

std::string Store::prepared_sample(std::int64_t id, const std::string& lease_id) {
  std::lock_guard lock(impl_->mu);
  const Impl::LeaseRow row = impl_->lease_row(id);
  Impl::require_current(row, lease_id, id);
  const std::int64_t p = impl_->spec_of(id).prepared_sample_job();
  if (p == 0) throw RequestError(Code::NotFound, "job " + std::to_string(id) + " has no prepared sample");
  Query q(impl_->db, "SELECT data FROM prepared_samples WHERE job_id = ?1");
  q.i64(1, p);
  if (!q.step())
    throw RequestError(Code::NotFound, "prepared sample of preparation job " + std::to_string(p) + " (for job " +
                                           std::to_string(id) + ") not found");
  return q.col_blob(0);
}

bool Store::put_snapshot(const std::string& lease_id, const v1::Snapshot& s, std::int64_t now) {
  const std::int64_t id = s.job_id();
  if (!std::isfinite(s.eps1()) || !std::isfinite(s.time_s()) || s.step() < 0)
    throw RequestError(Code::InvalidArgument, "snapshot.eps1 = " + std::to_string(s.eps1()) + ", snapshot.time_s = " +
                                                  std::to_string(s.time_s()) + ", snapshot.step = " +
                                                  std::to_string(s.step()) + ": allowed finite, step >= 0");
  if (s.particles_vtp().empty() || s.walls_vtp().empty())
    throw RequestError(Code::InvalidArgument, "snapshot.particles_vtp and snapshot.walls_vtp: allowed non-empty");
  bool stored = false;
  Impl::Effects fx;
  {
    std::lock_guard lock(impl_->mu);
    Transaction txn(impl_->db);
    const Impl::LeaseRow row = impl_->lease_row(id);
    Impl::require_current(row, lease_id, id);
    v1::JobSpec spec;
    {
      Query q(impl_->db, "SELECT spec FROM jobs WHERE id = ?1");
      q.i64(1, id);
      if (!q.step()) throw not_found(id);
      spec = parse<v1::JobSpec>(q.col_blob(0), "spec", id);
    }
    // The index and strain must be the spec's: GetSnapshots and the .pvd rely on it.
    const auto& strains = spec.triaxial().snapshot_strains();
    if (strains.empty())
      throw RequestError(Code::InvalidArgument, "snapshot.index = " + std::to_string(s.index()) + ": job " +
                                                    std::to_string(id) + " asks for no snapshots");
    if (s.index() < 0 || s.index() >= strains.size())
      throw RequestError(Code::InvalidArgument, "snapshot.index = " + std::to_string(s.index()) + ": allowed 0.." +
                                                    std::to_string(strains.size() - 1) + " (job " +
                                                    std::to_string(id) + " asks for " +
                                                    std::to_string(strains.size()) + " snapshots)");
    if (s.eps1_target() != strains[s.index()])
      throw RequestError(Code::InvalidArgument, "snapshot.eps1_target = " + shown_number(s.eps1_target()) +
                                                    ": job " + std::to_string(id) + " asks for " +
                                                    shown_number(strains[s.index()]) + " at index " +
                                                    std::to_string(s.index()));
    {
      Query q(impl_->db,
              "INSERT INTO snapshots (job_id, idx, eps1_target, eps1, step, time_s, particles, walls) "
              "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8) ON CONFLICT (job_id, idx) DO NOTHING");
      q.i64(1, id).i64(2, s.index()).f64(3, s.eps1_target()).f64(4, s.eps1()).i64(5, s.step()).f64(6, s.time_s());
      q.blob(7, s.particles_vtp()).blob(8, s.walls_vtp()).run();
      stored = q.changes() > 0;
    }
    impl_->renew_lease(id, now);
    txn.commit();
    if (stored) fx.log.push_back(job_label(id, row.kind) + ": snapshot " + std::to_string(s.index()) + " stored");
  }
  impl_->deliver(fx);
  return stored;
}

std::vector<int> Store::snapshot_indexes(std::int64_t id) {
  std::lock_guard lock(impl_->mu);
  if (!impl_->find(id)) throw not_found(id);
  Query q(impl_->db, "SELECT idx FROM snapshots WHERE job_id = ?1 ORDER BY idx");
  q.i64(1, id);
  std::vector<int> out;
  while (q.step()) out.push_back(static_cast<int>(q.col_i64(0)));
  return out;
}

std::optional<v1::Snapshot> Store::snapshot(std::int64_t id, int index) {
  std::lock_guard lock(impl_->mu);
  Query q(impl_->db,
          "SELECT eps1_target, eps1, step, time_s, particles, walls FROM snapshots WHERE job_id = ?1 AND idx = ?2");
  q.i64(1, id).i64(2, index);
  if (!q.step()) return std::nullopt;
  v1::Snapshot s;
  s.set_job_id(id);
  s.set_index(index);
  s.set_eps1_target(q.col_f64(0));
  s.set_eps1(q.col_f64(1));
  s.set_step(q.col_i64(2));
  s.set_time_s(q.col_f64(3));
  s.set_particles_vtp(q.col_blob(4));
  s.set_walls_vtp(q.col_blob(5));
  return s;
}

std::optional<StoredCheckpoint> Store::checkpoint(std::int64_t id, const std::string& lease_id) {
  std::lock_guard lock(impl_->mu);
  const Impl::LeaseRow row = impl_->lease_row(id);
  Impl::require_current(row, lease_id, id);
  Query q(impl_->db, "SELECT meta, data FROM checkpoints WHERE job_id = ?1");
  q.i64(1, id);
  if (!q.step()) return std::nullopt;
  StoredCheckpoint c;
  c.meta = parse<v1::Checkpoint>(q.col_blob(0), "checkpoint", id);
  c.data = q.col_blob(1);
  if (static_cast<std::int64_t>(c.data.size()) != c.meta.size_bytes())
    throw StoreError("checkpoint of job " + std::to_string(id) + " has " + std::to_string(c.data.size()) +
                     " bytes, its record says " + std::to_string(c.meta.size_bytes()));
  return c;
}

void Store::release(const v1::ReleaseJobRequest& request, std::int64_t now) {
  const std::int64_t id = request.job_id();
  Impl::Effects fx;
  {
    std::lock_guard lock(impl_->mu);
    Transaction txn(impl_->db);
    const Impl::LeaseRow row = impl_->lease_row(id);
    if (row.state != v1::JOB_STATE_RUNNING && row.lease_id.empty()) {
      txn.commit();  // a repeated release (the reply was lost), or the lease expired meanwhile
      return;
    }
    Impl::require_current(row, request.lease_id(), id);
    {
      Query u(impl_->db, "UPDATE jobs SET lease_id = NULL, lease_deadline_ms = NULL WHERE id = ?1");
      u.i64(1, id).run();
    }
    const std::string why = request.reason().empty() ? "handed back by its worker"
                                                     : "handed back by its worker: " + request.reason().substr(0, 200);
    if (row.cancel_requested) {
      impl_->end_unsuccessfully(id, row.kind, v1::JOB_STATE_CANCELLED, "cancelled by user", now, fx);
    } else {
      impl_->requeue(id, row.kind, why, fx);
    }
    txn.commit();
  }
  impl_->deliver(fx);
}

// --- Experiments and campaigns ----------------------------------------------------------------------

v1::Experiment Store::import_experiment(const v1::Experiment& in, const std::string& owner, std::int64_t now) {
  v1::Experiment e = in;
  e.set_owner(owner);
  e.set_create_time_ms(now);
  Impl::Effects fx;
  {
    std::lock_guard lock(impl_->mu);
    Transaction txn(impl_->db);
    {
      Query q(impl_->db, "SELECT 1 FROM experiments WHERE name = ?1");
      q.text(1, e.name());
      if (q.step())
        throw RequestError(Code::AlreadyExists, "experiment " + shown_text(e.name()) + " exists already: choose another --name");
    }
    Query q(impl_->db, "INSERT INTO experiments (name, data, owner, create_time_ms) VALUES (?1, ?2, ?3, ?4)");
    q.text(1, e.name()).blob(2, serialize(e)).text(3, owner).i64(4, now).run();
    txn.commit();
    fx.log.push_back("experiment \"" + e.name() + "\" imported (" + std::to_string(e.points_size()) + " points)");
  }
  impl_->deliver(fx);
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

struct Store::CampaignRows {
  /// The campaign row (no candidates), or nullopt.
  static std::optional<CampaignRecord> find(Impl& impl, std::int64_t id) {
    Query q(impl.db,
            "SELECT id, spec, state, message, owner, create_time_ms, end_time_ms, rounds FROM campaigns WHERE id = ?1");
    q.i64(1, id);
    if (!q.step()) return std::nullopt;
    return row(q);
  }
  static CampaignRecord row(const Query& q) {
    CampaignRecord r;
    r.id = q.col_i64(0);
    r.spec = parse<v1::CampaignSpec>(q.col_blob(1), "campaign spec", r.id);
    r.state = static_cast<v1::CampaignState>(q.col_i64(2));
    r.message = q.col_text(3);
    r.owner = q.col_text(4);
    r.create_time_ms = q.col_i64(5);
    r.end_time_ms = q.col_i64(6);
    r.rounds = static_cast<int>(q.col_i64(7));
    return r;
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
    for (v1::CampaignCandidate& c : r.candidates) {
      const v1::Job job = impl.load(c.job_id());
      c.set_job_state(job.state());
      if (job.state() == v1::JOB_STATE_SUCCEEDED) *c.mutable_macro() = job.macro();
      c.set_error(job.error());
    }
  }
};

CampaignRecord Store::create_campaign(const v1::CampaignSpec& spec, const std::string& owner, std::int64_t now) {
  Impl::Effects fx;
  CampaignRecord r;
  {
    std::lock_guard lock(impl_->mu);
    Transaction txn(impl_->db);
    {
      Query q(impl_->db, "SELECT 1 FROM experiments WHERE name = ?1");
      q.text(1, spec.experiment());
      if (!q.step()) throw RequestError(Code::NotFound, "experiment " + shown_text(spec.experiment()) + " not found");
    }
    Query q(impl_->db,
            "INSERT INTO campaigns (experiment, spec, state, owner, create_time_ms) VALUES (?1, ?2, ?3, ?4, ?5)");
    q.text(1, spec.experiment()).blob(2, serialize(spec)).i64(3, v1::CAMPAIGN_STATE_RUNNING).text(4, owner).i64(5, now);
    q.run();
    const std::int64_t id = sqlite3_last_insert_rowid(impl_->db.get());
    r = *CampaignRows::find(*impl_, id);
    txn.commit();
    fx.log.push_back("campaign " + std::to_string(id) + " started on experiment \"" + spec.experiment() + "\"");
  }
  impl_->deliver(fx);
  return r;
}

CampaignRecord Store::campaign(std::int64_t id) {
  std::lock_guard lock(impl_->mu);
  auto r = CampaignRows::find(*impl_, id);
  if (!r) throw RequestError(Code::NotFound, "campaign " + std::to_string(id) + " not found");
  CampaignRows::load_candidates(*impl_, *r);
  return *std::move(r);
}

std::vector<CampaignRecord> Store::list_campaigns() {
  std::vector<CampaignRecord> out;
  std::lock_guard lock(impl_->mu);
  Query q(impl_->db,
          "SELECT id, spec, state, message, owner, create_time_ms, end_time_ms, rounds FROM campaigns ORDER BY id");
  while (q.step()) out.push_back(CampaignRows::row(q));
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
  for (const CampaignRoundEntry& e : round) validate_submission(e.spec, campaign_sweep(id), impl_->options.limits);
  Impl::Effects fx;
  {
    std::lock_guard lock(impl_->mu);
    Transaction txn(impl_->db);
    const auto r = CampaignRows::find(*impl_, id);
    if (!r) throw RequestError(Code::NotFound, "campaign " + std::to_string(id) + " not found");
    std::int64_t have = 0;
    {
      Query q(impl_->db, "SELECT count(*) FROM campaign_candidates WHERE campaign_id = ?1");
      q.i64(1, id);
      have = q.step() ? q.col_i64(0) : 0;
    }
    if (r->state != v1::CAMPAIGN_STATE_RUNNING || have != known_candidates) return false;
    const int number = r->rounds + 1;
    int idx = known_candidates;
    for (const CampaignRoundEntry& e : round) {
      const std::int64_t job = impl_->submit_in(e.spec, campaign_sweep(id), r->owner, now, fx);
      Query q(impl_->db,
              "INSERT INTO campaign_candidates (campaign_id, idx, round, step, params, job_id) "
              "VALUES (?1, ?2, ?3, ?4, ?5, ?6)");
      q.i64(1, id).i64(2, idx++).i64(3, number).i64(4, e.step).blob(5, serialize(e.params)).i64(6, job).run();
    }
    Query u(impl_->db, "UPDATE campaigns SET rounds = ?2 WHERE id = ?1");
    u.i64(1, id).i64(2, number).run();
    txn.commit();
    fx.log.push_back("campaign " + std::to_string(id) + ": round " + std::to_string(number) + " submitted (" +
                     std::to_string(round.size()) + " candidates)");
  }
  impl_->deliver(fx);
  return true;
}

bool Store::finish_campaign(std::int64_t id, v1::CampaignState state, const std::string& message, std::int64_t now) {
  Impl::Effects fx;
  {
    std::lock_guard lock(impl_->mu);
    Transaction txn(impl_->db);
    Query u(impl_->db, "UPDATE campaigns SET state = ?2, message = ?3, end_time_ms = ?4 WHERE id = ?1 AND state = ?5");
    u.i64(1, id).i64(2, state).text(3, message).i64(4, now).i64(5, v1::CAMPAIGN_STATE_RUNNING).run();
    if (u.changes() == 0) return false;
    txn.commit();
    fx.log.push_back("campaign " + std::to_string(id) + " " + (state == v1::CAMPAIGN_STATE_SUCCEEDED ? "succeeded" : "failed") +
                     ": " + message);
  }
  impl_->deliver(fx);
  return true;
}

CampaignRecord Store::cancel_campaign(std::int64_t id, const Caller& by, std::int64_t now) {
  Impl::Effects fx;
  CampaignRecord r;
  {
    std::lock_guard lock(impl_->mu);
    Transaction txn(impl_->db);
    auto found = CampaignRows::find(*impl_, id);
    if (!found) throw RequestError(Code::NotFound, "campaign " + std::to_string(id) + " not found");
    require_owner(by, found->owner, "campaign " + std::to_string(id));
    if (found->state != v1::CAMPAIGN_STATE_RUNNING)
      throw RequestError(Code::FailedPrecondition, "campaign " + std::to_string(id) + " has already ended");
    Query u(impl_->db, "UPDATE campaigns SET state = ?2, message = ?3, end_time_ms = ?4 WHERE id = ?1");
    u.i64(1, id).i64(2, v1::CAMPAIGN_STATE_CANCELLED).text(3, "cancelled by user").i64(4, now).run();
    std::vector<std::int64_t> jobs;
    {
      Query q(impl_->db, "SELECT job_id FROM campaign_candidates WHERE campaign_id = ?1");
      q.i64(1, id);
      while (q.step()) jobs.push_back(q.col_i64(0));
    }
    for (std::int64_t job : jobs) {
      const Impl::LeaseRow row = impl_->lease_row(job);
      if (!is_terminal(row.state)) impl_->cancel_unfinished(job, row, "campaign cancelled", now, fx);
    }
    r = *CampaignRows::find(*impl_, id);
    CampaignRows::load_candidates(*impl_, r);
    txn.commit();
    fx.log.push_back("campaign " + std::to_string(id) + " cancelled");
  }
  impl_->deliver(fx);
  return r;
}

// --- Backups ------------------------------------------------------------------------------------

namespace {

std::int64_t count_rows(Db& db, const char* sql) {
  Query q(db, sql);
  return q.step() ? q.col_i64(0) : 0;
}

/// fsync of a file or directory; StoreError naming it when it fails.
void sync_path(const std::string& path, bool directory) {
  const int fd = ::open(path.c_str(), directory ? O_RDONLY | O_DIRECTORY : O_RDONLY);
  if (fd < 0) throw StoreError("backup: cannot open " + path + " to sync it: " + std::strerror(errno));
  const int rc = ::fsync(fd);
  const int saved = errno;
  ::close(fd);
  if (rc != 0) throw StoreError("backup: fsync of " + path + " failed: " + std::strerror(saved));
}

}  // namespace

BackupSummary backup_database(const std::string& from, const std::string& to) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (fs::exists(to, ec)) throw BackupError("--to " + to + ": exists already (a backup never overwrites a file)");
  if (!fs::is_regular_file(from, ec)) throw BackupError("--db " + from + ": no such database file");
  const fs::path target(to);
  const fs::path dir = target.has_parent_path() ? target.parent_path() : fs::path(".");
  if (!fs::is_directory(dir, ec)) throw BackupError("--to " + to + ": no directory " + dir.string());
  // Written under another name and renamed when complete, verified and synced: a crash or a failure
  // leaves no file at `to` that looks like a backup.
  const std::string partial = to + ".partial";
  fs::remove(partial, ec);
  BackupSummary out;
  try {
    Db source(from, /*create=*/false);
    Db copy(partial);
    sqlite3_backup* b = sqlite3_backup_init(copy.get(), "main", source.get(), "main");
    if (b == nullptr) copy.raise(sqlite3_errcode(copy.get()), "backup_init", nullptr);
    // All pages in one step: one read transaction, so the copy is the database as of one commit. A
    // WAL reader does not block the server's writers; the busy timeout covers a checkpoint or recovery.
    int rc = SQLITE_OK;
    for (int attempt = 0; attempt < 10; ++attempt) {
      rc = sqlite3_backup_step(b, -1);
      if (rc != SQLITE_BUSY && rc != SQLITE_LOCKED) break;
      sqlite3_sleep(100);
    }
    const int finish = sqlite3_backup_finish(b);
    if (rc != SQLITE_DONE) copy.raise(rc, "backup_step", nullptr);
    copy.check(finish, "backup_finish", nullptr);
    // One self-contained file (the copy's WAL folded in); dem-server switches it back to WAL on open.
    {
      Query q(copy, "PRAGMA journal_mode=DELETE");
      const std::string mode = q.step() ? q.col_text(0) : std::string();
      if (mode != "delete") throw StoreError("backup: cannot leave WAL mode on the copy (\"" + mode + "\")");
    }
    {
      Query q(copy, "PRAGMA integrity_check");
      const std::string verdict = q.step() ? q.col_text(0) : std::string("no answer");
      if (verdict != "ok") throw StoreError("backup: the copy fails PRAGMA integrity_check: " + verdict);
    }
    out.schema_version = static_cast<int>(count_rows(copy, "PRAGMA user_version"));
    if (out.schema_version >= 1) {
      out.jobs = count_rows(copy, "SELECT count(*) FROM jobs");
      out.samples = count_rows(copy, "SELECT count(*) FROM samples");
    }
    if (out.schema_version >= 2) out.checkpoints = count_rows(copy, "SELECT count(*) FROM checkpoints");
  } catch (...) {
    fs::remove(partial, ec);
    throw;
  }
  sync_path(partial, false);
  fs::rename(partial, to, ec);
  if (ec) {
    fs::remove(partial, ec);
    throw StoreError("backup: cannot rename " + partial + " to " + to + ": " + ec.message());
  }
  sync_path(dir.string(), true);
  out.bytes = static_cast<std::int64_t>(fs::file_size(to, ec));
  return out;
}

}  // namespace dem::server
