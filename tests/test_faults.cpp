// Faults with real processes (issue 6): a worker SIGKILLed mid-job, the server SIGKILLed and
// restarted, a worker stopped with SIGTERM, the server killed at random points under load, an
// online backup taken while a job runs and a server started on it. Each
// finished job's samples must equal those of an uninterrupted `demctl run`, byte for byte (the CSV
// holds 17 significant digits, so equal text is equal doubles), with no seq missing or doubled, and
// the SQLite file must pass PRAGMA integrity_check after every kill.
#include <gtest/gtest.h>
#include <sqlite3.h>

#include <atomic>
#include <mutex>
#include <random>
#include <thread>

#include "service_fixture.hpp"

using namespace service_test;

namespace {

// Checkpoints every second: several are taken during kLong's shear.
const std::vector<std::string> kCheckpointEverySecond = {"--checkpoint-interval", "1"};

/// PRAGMA integrity_check of a database no process has open: "ok" or the problems found.
std::string integrity_check(const fs::path& db) {
  sqlite3* h = nullptr;
  if (sqlite3_open_v2(db.c_str(), &h, SQLITE_OPEN_READWRITE, nullptr) != SQLITE_OK) {
    const std::string msg = h ? sqlite3_errmsg(h) : "cannot open";
    sqlite3_close(h);
    return "cannot open " + db.string() + ": " + msg;
  }
  std::string out;
  sqlite3_stmt* st = nullptr;
  if (sqlite3_prepare_v2(h, "PRAGMA integrity_check", -1, &st, nullptr) != SQLITE_OK) {
    out = std::string("prepare: ") + sqlite3_errmsg(h);
  } else {
    int rc;
    while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
      if (!out.empty()) out += "; ";
      out += reinterpret_cast<const char*>(sqlite3_column_text(st, 0));
    }
    if (rc != SQLITE_DONE) out += std::string(" step: ") + sqlite3_errmsg(h);
  }
  sqlite3_finalize(st);
  sqlite3_close(h);
  return out;
}

long count_of(const std::string& text, const std::string& what) {
  long n = 0;
  for (std::size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
  return n;
}

bool ended(const json& j) { return j["state"] == "succeeded" || j["state"] == "failed" || j["state"] == "cancelled"; }

class FaultTest : public ServiceTest {
 protected:
  /// samples.csv of kLong run in-process without interruption.
  std::string reference_samples() {
    const fs::path dir = root_ / "reference";
    const Result run = demctl(cat(cat({"run", "triaxial"}, kLong), {"--threads", "1", "--out", dir.string()}), 600s);
    if (run.code != 0) throw std::runtime_error("demctl run failed: " + run.err);
    return read_text(dir / "samples.csv");
  }
  std::string results_csv(long id) {
    const Result r = demctl({"results", std::to_string(id), "--format", "csv"});
    if (r.code != 0) throw std::runtime_error("results failed: " + r.err);
    return r.out;
  }
  /// Waits until the running job has a checkpoint counting at least `samples` samples.
  json wait_checkpoint(long id, long samples) {
    return wait_job(
        id,
        [&](const json& j) {
          return ended(j) || (j.contains("checkpoint") && j["checkpoint"]["samples"].get<long>() >= samples);
        },
        300s);
  }
  std::string all_server_logs() {
    std::string logs;
    for (const auto& e : fs::directory_iterator(root_))
      if (e.path().filename().string().rfind("server.err", 0) == 0) logs += read_text(e.path());
    return logs;
  }
};

}  // namespace

TEST_F(FaultTest, AWorkerKilledMidJobIsResumedFromItsCheckpointByAnother) {
  start_server(0, {"--lease-timeout-ms", "2000"});
  start_workers(1, kCheckpointEverySecond);
  const long id = submit(cat({"triaxial"}, kLong));
  const json before = wait_checkpoint(id, 3);
  ASSERT_EQ(before["state"], "running") << "the job ended before it could be killed";
  workers_[0].kill_and_reap();  // SIGKILL: no goodbye, the lease expires

  start_workers(1, kCheckpointEverySecond);
  const json done = wait_job(id, ended, 600s);
  ASSERT_EQ(done["state"], "succeeded") << done.dump(2);
  EXPECT_EQ(done["attempt"], 2);
  EXPECT_EQ(done["worker"], "w2");
  EXPECT_NE(workers_[1].err().find("resumes from its checkpoint"), std::string::npos) << workers_[1].err();
  EXPECT_FALSE(done.contains("checkpoint")) << "a finished job keeps no checkpoint";

  const std::string expected = reference_samples();
  EXPECT_GT(std::count(expected.begin(), expected.end(), '\n'), 30);
  EXPECT_EQ(results_csv(id), expected);  // every seq once, in order, bit for bit
  EXPECT_EQ(integrity_check(db_), "ok");
}

TEST_F(FaultTest, TheServerKilledAndRestartedLosesNothingAndTheWorkerCarriesOn) {
  const int port = closed_port();
  // A lease that outlives the restart: the worker's lease is still current when the server is back.
  const std::vector<std::string> flags = {"--lease-timeout-ms", "60000"};
  start_server(port, flags);
  start_workers(1, kCheckpointEverySecond);
  const long id = submit(cat({"triaxial"}, kLong));
  const json before = wait_checkpoint(id, 3);
  ASSERT_EQ(before["state"], "running");
  server_.kill_and_reap();  // SIGKILL mid-run
  EXPECT_EQ(integrity_check(db_), "ok");

  start_server(port, flags);
  const json after = show(id);
  ASSERT_TRUE(after.contains("checkpoint")) << after.dump(2);
  EXPECT_GE(after["checkpoint"]["samples"].get<long>(), before["checkpoint"]["samples"].get<long>());
  EXPECT_GE(after["sample_count"].get<long>(), before["sample_count"].get<long>());
  const json done = wait_job(id, ended, 600s);
  ASSERT_EQ(done["state"], "succeeded") << done.dump(2);
  EXPECT_EQ(done["attempt"], 1) << "the worker carried on under its lease";
  EXPECT_NE(workers_[0].err().find("report stream open again"), std::string::npos) << workers_[0].err();
  // Ran to completion once: one success in the two servers' logs.
  EXPECT_EQ(count_of(all_server_logs(), "job " + std::to_string(id) + " (triaxial) succeeded"), 1);
  EXPECT_EQ(results_csv(id), reference_samples());
  stop_server();
  EXPECT_EQ(integrity_check(db_), "ok");
}

// Backups (issue 23): `dem-server backup` while a job runs (writing samples every few steps and a
// checkpoint every second) copies the database as of one commit, verified; refusals write nothing.
// A server started on the copy has the job, its samples and its checkpoint up to that point, and a
// worker there resumes it from the copied checkpoint to the samples of an uninterrupted run.
TEST_F(FaultTest, AnOnlineBackupWhileAJobRunsRestoresItsSamplesAndCheckpoint) {
  start_server(0, {"--lease-timeout-ms", "2000"});
  start_workers(1, kCheckpointEverySecond);
  const long id = submit(cat({"triaxial"}, kLong));
  const json before = wait_checkpoint(id, 3);
  ASSERT_EQ(before["state"], "running") << "the job ended before the backup";
  const fs::path copy = root_ / "backup" / "copy.db";
  fs::create_directories(copy.parent_path());
  const auto backup = [&](const std::vector<std::string>& args) {
    Process p(cat({DEM_SERVER_PATH, "backup"}, args), file("backup.out"), file("backup.err"));
    Result r;
    r.code = p.wait_or_kill(120s);
    r.out = p.out();
    r.err = p.err();
    return r;
  };
  Result r = backup({"--db", db_.string(), "--to", copy.string()});
  ASSERT_EQ(r.code, 0) << r.err;
  const json after = show(id);
  EXPECT_EQ(after["state"], "running") << "the backup did not stop the job";
  // "...: schema 5, 1 jobs, N samples, 1 checkpoints, B bytes in T s"
  long jobs = -1, samples = -1, checkpoints = -1;
  const std::size_t at = r.out.find(": schema ");
  ASSERT_NE(at, std::string::npos) << r.out;
  ASSERT_EQ(std::sscanf(r.out.c_str() + at, ": schema %*d, %ld jobs, %ld samples, %ld checkpoints", &jobs, &samples,
                        &checkpoints),
            3)
      << r.out;
  EXPECT_EQ(jobs, 1);
  EXPECT_EQ(checkpoints, 1);
  EXPECT_GE(samples, before["sample_count"].get<long>());
  EXPECT_LE(samples, after["sample_count"].get<long>());
  EXPECT_FALSE(fs::exists(copy.string() + ".partial"));

  // Refused before any copying: an existing --to (kept as it is), a missing --db, a missing directory.
  const auto size = fs::file_size(copy);
  r = backup({"--db", db_.string(), "--to", copy.string()});
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_NE(r.err.find("--to " + copy.string() + ": exists already"), std::string::npos) << r.err;
  EXPECT_EQ(fs::file_size(copy), size);
  r = backup({"--db", (root_ / "none.db").string(), "--to", (root_ / "x.db").string()});
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_NE(r.err.find("no such database file"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(root_ / "x.db"));
  r = backup({"--db", db_.string(), "--to", (root_ / "no" / "dir.db").string()});
  EXPECT_EQ(r.code, 2) << r.err;
  r = backup({"--db", db_.string()});
  EXPECT_EQ(r.code, 2) << r.err;  // a required flag is missing
  EXPECT_NE(r.err.find("--to"), std::string::npos) << r.err;

  workers_[0].kill_and_reap();
  stop_server();
  EXPECT_EQ(integrity_check(copy), "ok");

  // A server on the copy: the job as of the backup, then resumed from the copied checkpoint.
  db_ = copy;
  start_server(0, {"--lease-timeout-ms", "2000"});
  const json restored = show(id);
  EXPECT_EQ(restored["sample_count"].get<long>(), samples);
  ASSERT_TRUE(restored.contains("checkpoint")) << restored.dump(2);
  EXPECT_GE(restored["checkpoint"]["samples"].get<long>(), before["checkpoint"]["samples"].get<long>());
  start_workers(1, kCheckpointEverySecond);
  const json done = wait_job(id, ended, 600s);
  ASSERT_EQ(done["state"], "succeeded") << done.dump(2);
  EXPECT_NE(workers_[1].err().find("resumes from its checkpoint"), std::string::npos) << workers_[1].err();
  EXPECT_EQ(results_csv(id), reference_samples());
  stop_server();
  EXPECT_EQ(integrity_check(copy), "ok");
}

TEST_F(FaultTest, SigtermHandsTheJobBackWithAFinalCheckpoint) {
  // A lease timeout far beyond the test: only the hand-back can queue the job again in time.
  start_server(0, {"--lease-timeout-ms", "600000"});
  const std::vector<std::string> rare = {"--checkpoint-interval", "3600"};  // only the final one
  start_workers(1, rare);
  const long id = submit(cat({"triaxial"}, kLong));
  const json running = wait_job(id, [](const json& j) { return ended(j) || j["sample_count"] >= 5; }, 300s);
  ASSERT_EQ(running["state"], "running");
  EXPECT_FALSE(running.contains("checkpoint"));
  workers_[0].signal(SIGTERM);
  ASSERT_EQ(workers_[0].wait_or_kill(120s), 0) << workers_[0].err();
  EXPECT_NE(workers_[0].err().find("handed back to the server"), std::string::npos) << workers_[0].err();

  const json back = show(id);
  EXPECT_EQ(back["state"], "queued") << back.dump(2);
  ASSERT_TRUE(back.contains("checkpoint")) << back.dump(2);
  EXPECT_GE(back["checkpoint"]["samples"].get<long>(), 5);
  EXPECT_LE(back["checkpoint"]["samples"].get<long>(), back["sample_count"].get<long>());

  start_workers(1, rare);
  const json done = wait_job(id, ended, 600s);
  ASSERT_EQ(done["state"], "succeeded") << done.dump(2);
  EXPECT_EQ(done["attempt"], 2);
  EXPECT_NE(workers_[1].err().find("resumes from its checkpoint"), std::string::npos) << workers_[1].err();
  EXPECT_EQ(results_csv(id), reference_samples());
}

TEST_F(FaultTest, ServerKillsAtRandomPointsNeverCorruptTheDatabaseOrLoseAJob) {
  const int port = closed_port();
  start_server(port);
  start_workers(2, kCheckpointEverySecond);
  std::mt19937 rng(20261213);  // the kill points vary with the machine's speed; the checks do not
  std::uniform_int_distribution<int> delay_ms(200, 1500);
  std::vector<long> accepted;
  for (int round = 0; round < 6; ++round) {
    if (round > 0) start_server(port);
    // Submissions while workers write samples, progress and checkpoints.
    std::atomic<bool> stop{false};
    std::mutex mu;
    std::thread submitter([&] {
      for (int k = 0; !stop.load(); ++k) {
        Process p = start_demctl(cat(cat({"submit", "triaxial"}, kSmall),
                                     {"--rd", std::to_string(30 + (round * 7 + k) % 40), "--sigma3", "20"}));
        if (p.wait_or_kill(30s) == 0) {
          std::lock_guard lock(mu);
          accepted.push_back(std::stol(lines_of(p.out()).back()));
        }
      }
    });
    std::this_thread::sleep_for(std::chrono::milliseconds(delay_ms(rng)));
    server_.kill_and_reap();
    stop = true;
    submitter.join();
    ASSERT_EQ(integrity_check(db_), "ok") << "after kill " << round + 1;
  }
  ASSERT_FALSE(accepted.empty());
  start_server(port);
  // Every accepted job is there and runs to its end.
  for (long id : accepted) {
    const json j = wait_job(id, ended, 600s);
    EXPECT_EQ(j["state"], "succeeded") << j.dump(2);
    const long n = j["sample_count"];
    const Result r = demctl({"results", std::to_string(id), "--format", "csv"});
    EXPECT_EQ(static_cast<long>(lines_of(r.out).size()), n + 1) << "job " << id;  // header + one row per seq
  }
  stop_server();
  EXPECT_EQ(integrity_check(db_), "ok");
}
