// The service end to end with real processes: dem-server (127.0.0.1, port 0, a temporary database),
// dem-worker processes (--threads 1) and the demctl binary, each a subprocess with a deadline, killed
// and reaped by RAII guards (process_support.hpp) whatever happens; the temporary folder is removed.
// No network beyond loopback; conditions are polled with deadlines, never slept for.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <vector>

#include "service_fixture.hpp"
#include "sweep_expand.hpp"

using namespace service_test;  // fs, json, Process, poll_until, read_text, the chrono literals

TEST(SweepExpand, ProductOfListsLastFlagFastest) {
  demctl::FlagTexts f;
  f.text = {{"--rd", "40,60"}, {"--sigma3", "20,30,40"}, {"--phi", "30"}, {"--cycles", "1:0.5,2"}};
  f.given = {"--rd", "--sigma3", "--phi", "--cycles"};
  const std::vector<demctl::FlagTexts> jobs = demctl::expand_sweep(f);
  ASSERT_EQ(jobs.size(), 6u);
  EXPECT_EQ(jobs[0].text.at("--rd"), "40");
  EXPECT_EQ(jobs[0].text.at("--sigma3"), "20");
  EXPECT_EQ(jobs[1].text.at("--sigma3"), "30");
  EXPECT_EQ(jobs[3].text.at("--rd"), "60");
  for (const auto& j : jobs) EXPECT_EQ(j.text.at("--cycles"), "1:0.5,2");  // not a list: one job's cycles
  EXPECT_EQ(demctl::swept_flags(f), (std::vector<std::string>{"--rd", "--sigma3"}));
  f.text["--cycles"] = "1;2";
  EXPECT_THROW(demctl::expand_sweep(f), std::runtime_error);
}

TEST_F(ServiceTest, SweepRunsOnBothWorkersAndGivesTheSamplesOfRun) {
  start_server();
  start_workers(2);
  const Result sweep =
      demctl(cat(cat({"sweep", "triaxial"}, kSmall), {"--rd", "40,60", "--sigma3", "20,30", "--name", "grid-1"}));
  ASSERT_EQ(sweep.code, 0) << sweep.err;
  const std::vector<std::string> out = lines_of(sweep.out);
  ASSERT_EQ(out.size(), 5u) << sweep.out;
  EXPECT_EQ(out.back(), "grid-1");
  for (int i = 0; i < 4; ++i) {
    const Result w = demctl({"watch", out[i]}, 300s);
    EXPECT_EQ(w.code, 0) << "job " << out[i] << ": " << w.err;
  }
  const json listed = jobs({"--sweep", "grid-1"});
  ASSERT_EQ(listed.size(), 4u);
  std::set<std::string> workers;
  long reference = 0;
  for (const json& j : listed) {
    EXPECT_EQ(j["state"], "succeeded");
    workers.insert(j["worker"].get<std::string>());
    if (j["inputs"]["rd_percent"] == 40.0 && j["inputs"]["sigma3_kPa"] == 20.0) reference = j["id"];
  }
  EXPECT_EQ(workers.size(), 2u) << listed.dump(2);
  ASSERT_NE(reference, 0);

  // The same job in-process, without bounds: the same samples, byte for byte.
  const fs::path run_dir = root_ / "run";
  const Result run = demctl(cat(cat({"run", "triaxial"}, kSmall),
                                {"--rd", "40", "--sigma3", "20", "--threads", "1", "--out", run_dir.string()}),
                            300s);
  ASSERT_EQ(run.code, 0) << run.err;
  const fs::path csv = root_ / "results.csv";
  const Result results = demctl({"results", std::to_string(reference), "--format", "csv", "--out", csv.string()});
  ASSERT_EQ(results.code, 0) << results.err;
  const std::string expected = read_text(run_dir / "samples.csv");
  EXPECT_GT(std::count(expected.begin(), expected.end(), '\n'), 10);
  EXPECT_EQ(read_text(csv), expected);
  const Result stdout_csv = demctl({"results", std::to_string(reference), "--format", "csv"});
  EXPECT_EQ(stdout_csv.out, expected);

  // result.json: the same keys as run's (but the command line, which a worker has not).
  const Result rj = demctl({"results", std::to_string(reference), "--format", "json"});
  ASSERT_EQ(rj.code, 0) << rj.err;
  const json worker_json = json::parse(rj.out), run_json = json::parse(read_text(run_dir / "result.json"));
  for (const auto& [key, value] : run_json.items()) {
    if (key != "command_line") {
      EXPECT_TRUE(worker_json.contains(key)) << key;
    }
  }
  for (const auto& [key, value] : worker_json.items()) {
    EXPECT_TRUE(run_json.contains(key)) << key;
  }

  // sweep show: one row per job, the varying inputs, the macro parameters.
  const Result shown = demctl({"sweep", "show", "grid-1", "--format", "json"});
  ASSERT_EQ(shown.code, 0) << shown.err;
  const json rows = json::parse(shown.out);
  ASSERT_EQ(rows.size(), 4u);
  for (const json& row : rows) {
    std::set<std::string> keys;
    for (const auto& [k, v] : row["inputs"].items()) keys.insert(k);
    EXPECT_EQ(keys, (std::set<std::string>{"rd_percent", "sigma3_kPa"})) << row.dump();
    EXPECT_EQ(row["state"], "succeeded");
    EXPECT_TRUE(row["phi_peak_deg"].is_number() && row["E0_MPa"].is_number() && row["nu0"].is_number() &&
                row["phi_c_deg"].is_number() && row["psi_deg"].is_number())
        << row.dump();
  }
  const Result table = demctl({"sweep", "show", "grid-1"});
  EXPECT_EQ(table.code, 0) << table.err;
  EXPECT_EQ(lines_of(table.out).size(), 5u) << table.out;
  EXPECT_NE(table.out.find("rd_percent"), std::string::npos) << table.out;
  EXPECT_NE(table.out.find("E0[MPa]"), std::string::npos) << table.out;
}

TEST_F(ServiceTest, TwoJobsOnANewMaterialShareOnePorosityBoundsJob) {
  start_server();
  // A new material (--phi 31; given twice --phi would be refused, so replace the 30 of kSmall).
  std::vector<std::string> flags = kSmall;
  *(std::find(flags.begin(), flags.end(), "--phi") + 1) = "31";
  flags = cat(flags, {"--sigma3", "20"});
  const long a = submit(cat(cat({"triaxial"}, flags), {"--rd", "40"}));
  const long b = submit(cat(cat({"triaxial"}, flags), {"--rd", "60"}));
  const json ja = show(a), jb = show(b);
  EXPECT_EQ(ja["state"], "waiting");
  EXPECT_NE(ja["depends_on"], 0);
  // Each RD its own preparation job, both waiting for the one bounds job.
  EXPECT_NE(ja["depends_on"], jb["depends_on"]);
  const json pa = show(ja["depends_on"].get<long>()), pb = show(jb["depends_on"].get<long>());
  EXPECT_EQ(pa["kind"], "preparation");
  EXPECT_NE(pa["depends_on"], 0);
  EXPECT_EQ(pa["depends_on"], pb["depends_on"]);
  start_workers(2);
  EXPECT_EQ(demctl({"watch", std::to_string(a)}, 300s).code, 0);
  EXPECT_EQ(demctl({"watch", std::to_string(b)}, 300s).code, 0);
  const json bounds = jobs({"--kind", "porosity-bounds"});
  ASSERT_EQ(bounds.size(), 1u) << bounds.dump(2);
  EXPECT_EQ(bounds[0]["id"], pa["depends_on"]);
  EXPECT_EQ(bounds[0]["state"], "succeeded");
  EXPECT_EQ(bounds[0]["inputs"]["friction_deg"], 31.0);
  EXPECT_EQ(jobs({"--kind", "triaxial", "--state", "succeeded"}).size(), 2u);
}

// Issue 18 part 3: a sweep over sigma3 at one RD prepares its sample once; each job compresses that
// sample to its own sigma3 and gives the samples.csv of `demctl run` (which prepares its own), byte
// for byte; after a server restart a new job at that RD still starts from the stored sample.
TEST_F(ServiceTest, SweepOverSigma3PreparesItsSampleOnce) {
  const auto t0 = std::chrono::steady_clock::now();
  start_server();
  start_workers(2);
  const Result sweep =
      demctl(cat(cat({"sweep", "triaxial"}, kSmall), {"--rd", "50", "--sigma3", "20,30", "--name", "s3"}));
  ASSERT_EQ(sweep.code, 0) << sweep.err;
  const std::vector<std::string> out = lines_of(sweep.out);
  ASSERT_EQ(out.size(), 3u) << sweep.out;
  for (int i = 0; i < 2; ++i) {
    const Result w = demctl({"watch", out[i]}, 300s);
    EXPECT_EQ(w.code, 0) << "job " << out[i] << ": " << w.err;
  }
  const json preps = jobs({"--kind", "preparation"});
  ASSERT_EQ(preps.size(), 1u) << preps.dump(2);
  EXPECT_EQ(preps[0]["state"], "succeeded");
  const long prep = preps[0]["id"];
  long at30 = 0;
  for (const json& j : jobs({"--sweep", "s3"})) {
    EXPECT_EQ(j["state"], "succeeded");
    EXPECT_EQ(j["prepared_sample_job"], prep) << j.dump(2);
    if (j["inputs"]["sigma3_kPa"] == 30.0) at30 = j["id"];
  }
  ASSERT_NE(at30, 0);
  const Result rj = demctl({"results", std::to_string(at30), "--format", "json"});
  ASSERT_EQ(rj.code, 0) << rj.err;
  EXPECT_EQ(json::parse(rj.out)["prepared_sample_source"], "preparation job " + std::to_string(prep));
  const Result shown = demctl({"show", std::to_string(at30)});
  EXPECT_NE(shown.out.find("prepared_sample_job:"), std::string::npos) << shown.out;

  // The same job in-process, preparing its own sample: the same samples, byte for byte.
  const fs::path run_dir = root_ / "run";
  const Result run = demctl(cat(cat({"run", "triaxial"}, kSmall),
                                {"--rd", "50", "--sigma3", "30", "--threads", "1", "--out", run_dir.string()}),
                            300s);
  ASSERT_EQ(run.code, 0) << run.err;
  const Result csv = demctl({"results", std::to_string(at30), "--format", "csv"});
  ASSERT_EQ(csv.code, 0) << csv.err;
  const std::string expected = read_text(run_dir / "samples.csv");
  EXPECT_GT(std::count(expected.begin(), expected.end(), '\n'), 10);
  EXPECT_EQ(csv.out, expected);

  // The prepared sample survives a restart of the server (workers stopped first, new ones after).
  for (Process& w : workers_) w.signal(SIGTERM);
  for (Process& w : workers_) ASSERT_TRUE(w.wait_for(60s).has_value());
  stop_server();
  start_server();
  const long later = submit(cat(cat({"triaxial"}, kSmall), {"--rd", "50", "--sigma3", "25"}));
  const json queued = show(later);
  EXPECT_EQ(queued["state"], "queued");
  EXPECT_EQ(queued["prepared_sample_job"], prep);
  start_workers(1);
  const Result w = demctl({"watch", std::to_string(later)}, 300s);
  EXPECT_EQ(w.code, 0) << w.err;
  EXPECT_EQ(jobs({"--kind", "preparation"}).size(), 1u);

  // Issue 20: --rd-at sigma3 at the same RD does not share that sample (its preparation's target
  // depends on sigma3): it waits for nothing (the bounds are cached), prepares its own, and both RDs
  // and the attempts come back on the wire, as `demctl run` computes them.
  const std::vector<std::string> at_sigma3 = {"--rd", "50", "--sigma3", "25", "--rd-at", "sigma3"};
  const long own = submit(cat(cat({"triaxial"}, kSmall), at_sigma3));
  const json own_queued = show(own);
  EXPECT_EQ(own_queued["prepared_sample_job"], 0) << own_queued.dump(2);
  EXPECT_EQ(own_queued["depends_on"], 0) << own_queued.dump(2);
  EXPECT_EQ(own_queued["inputs"]["rd_at"], "sigma3");
  const Result wo = demctl({"watch", std::to_string(own)}, 300s);
  EXPECT_EQ(wo.code, 0) << wo.err;
  const json done = show(own);
  ASSERT_EQ(done["state"], "succeeded") << done.dump(2);
  ASSERT_TRUE(done["rd_attempts"].is_array()) << done.dump(2);
  ASSERT_GE(done["rd_attempts"].size(), 1u);
  EXPECT_EQ(done["rd_attempts"][0]["target_rd_percent"], 50.0);
  EXPECT_EQ(done["rd_at_sigma3_percent"], done["rd_reached_percent"]);
  EXPECT_EQ(done["rd_at_sigma3_percent"], done["rd_attempts"].back()["rd_at_sigma3_percent"]);
  EXPECT_EQ(done["rd_prepared_percent"], done["rd_attempts"].back()["rd_prepared_percent"]);
  const fs::path own_dir = root_ / "run-rd-at";
  const Result own_run = demctl(cat(cat({"run", "triaxial"}, kSmall),
                                    cat(at_sigma3, {"--threads", "1", "--out", own_dir.string()})),
                                300s);
  ASSERT_EQ(own_run.code, 0) << own_run.err;
  const json own_result = json::parse(read_text(own_dir / "result.json"));
  EXPECT_EQ(own_result["rd_at_sigma3_percent"], done["rd_at_sigma3_percent"]);
  EXPECT_EQ(own_result["rd_prepared_percent"], done["rd_prepared_percent"]);
  EXPECT_EQ(own_result["rd_attempts"].size(), done["rd_attempts"].size());
  EXPECT_EQ(demctl({"results", std::to_string(own), "--format", "csv"}).out, read_text(own_dir / "samples.csv"));
  const Result own_shown = demctl({"show", std::to_string(own)});
  EXPECT_NE(own_shown.out.find("% at sigma0"), std::string::npos) << own_shown.out;
  EXPECT_NE(own_shown.out.find("--rd-at sigma3:"), std::string::npos) << own_shown.out;
  EXPECT_EQ(jobs({"--kind", "preparation"}).size(), 1u);
  EXPECT_EQ(jobs({"--kind", "porosity-bounds"}).size(), 1u);
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 600.0);
}

TEST_F(ServiceTest, WatchersGetEverySampleOnceInOrder) {
  start_server();
  start_workers(1);
  const long id = submit(cat({"triaxial"}, kLong));
  const std::string ids = std::to_string(id);
  const json running = wait_job(
      id, [](const json& j) { return j["sample_count"] >= 3 || j["state"] == "succeeded" || j["state"] == "failed"; },
      240s);
  ASSERT_EQ(running["state"], "running") << "the job ended before a watcher could start mid-job";

  Process a = start_demctl({"watch", ids, "--format", "json"});  // mid-job: replays from seq 1
  Process b = start_demctl({"watch", ids, "--format", "json"});
  ASSERT_TRUE(poll_until([&] { return sample_seqs(b.out()).size() >= 5 || b.exited(); }, 120s));
  b.kill_and_reap();  // a watcher that goes away mid-stream ...
  const std::vector<long> first = sample_seqs(b.out());
  ASSERT_FALSE(first.empty());
  // ... and comes back after the last seq it saw.
  Process c = start_demctl({"watch", ids, "--after-seq", std::to_string(first.back()), "--format", "json"});
  ASSERT_EQ(a.wait_or_kill(300s), 0) << a.err();
  ASSERT_EQ(c.wait_or_kill(300s), 0) << c.err();

  const long n = show(id)["sample_count"];
  EXPECT_GT(n, 20);
  EXPECT_EQ(sample_seqs(a.out()), one_to(n));
  std::vector<long> resumed = first;
  for (long s : sample_seqs(c.out())) resumed.push_back(s);
  EXPECT_EQ(resumed, one_to(n));
  // The last event says how the job ended.
  const json last = json::parse(lines_of(a.out()).back());
  EXPECT_EQ(last["event"], "job");
  EXPECT_EQ(last["state"], "succeeded");
}

TEST_F(ServiceTest, WatchReconnectsAcrossAServerRestartWithoutLosingASample) {
  // A short lease timeout: the worker loses its lease when the server goes, and the job is leased
  // again (attempt 2) soon after the restart.
  const std::vector<std::string> lease = {"--lease-timeout-ms", "5000"};
  start_server(0, lease);
  const int port = std::stoi(address_.substr(address_.rfind(':') + 1));
  start_workers(1);
  const long id = submit(cat({"triaxial"}, kLong));
  Process watcher = start_demctl({"watch", std::to_string(id), "--format", "json"});
  ASSERT_TRUE(poll_until([&] { return sample_seqs(watcher.out()).size() >= 5 || watcher.exited(); }, 240s));
  ASSERT_FALSE(watcher.exited()) << watcher.err();
  stop_server();
  start_server(port, lease);
  ASSERT_EQ(watcher.wait_or_kill(300s), 0) << watcher.err();
  const json job = show(id);
  EXPECT_EQ(job["state"], "succeeded");
  EXPECT_EQ(sample_seqs(watcher.out()), one_to(job["sample_count"].get<long>()));
}

TEST_F(ServiceTest, CancelAQueuedAndARunningJob) {
  start_server();
  const long queued = submit(cat({"triaxial"}, kLong));
  EXPECT_EQ(show(queued)["state"], "queued");
  const Result c1 = demctl({"cancel", std::to_string(queued)});
  EXPECT_EQ(c1.code, 0) << c1.err;
  EXPECT_EQ(show(queued)["state"], "cancelled");
  const Result w1 = demctl({"watch", std::to_string(queued)});
  EXPECT_EQ(w1.code, 1);
  EXPECT_NE(w1.err.find("cancelled"), std::string::npos) << w1.err;
  const Result again = demctl({"cancel", std::to_string(queued)});
  EXPECT_EQ(again.code, 1);
  EXPECT_NE(again.err.find("cancelled"), std::string::npos) << again.err;
  const Result no_results = demctl({"results", std::to_string(queued), "--format", "csv"});
  EXPECT_EQ(no_results.code, 1);
  EXPECT_NE(no_results.err.find("is cancelled"), std::string::npos) << no_results.err;

  const long run = submit(cat({"triaxial"}, cat(kLong, {"--seed", "2"})));
  start_workers(1);
  wait_job(run, [](const json& j) { return j["state"] != "queued"; }, 120s);
  Process watcher = start_demctl({"watch", std::to_string(run)});
  const Result c2 = demctl({"cancel", std::to_string(run)});
  EXPECT_EQ(c2.code, 0) << c2.err;
  EXPECT_EQ(watcher.wait_or_kill(120s), 1) << watcher.err();
  EXPECT_NE(watcher.err().find("was cancelled"), std::string::npos) << watcher.err();
  const json job = show(run);
  EXPECT_EQ(job["state"], "cancelled") << job.dump();
}

TEST_F(ServiceTest, ServerRestartKeepsQueuedAndFinishedJobsAndSamples) {
  start_server();
  start_workers(1);
  const std::vector<std::string> flags = cat(kSmall, {"--rd", "50", "--sigma3", "20", "--n-min", "0.42", "--n-max", "0.47"});
  const long done = submit(cat({"triaxial"}, flags));
  ASSERT_EQ(demctl({"watch", std::to_string(done)}, 300s).code, 0);
  workers_.back().signal(SIGTERM);
  ASSERT_TRUE(workers_.back().wait_for(60s).has_value());
  // Restarted once before the queued job exists: a long poll of the stopped worker could still be
  // pending on the server and take it (see the report: Lease checks for a gone caller only after a
  // failed attempt).
  stop_server();
  start_server();
  const long queued = submit(cat({"triaxial"}, cat(flags, {"--seed", "2"})));
  const json before = jobs();
  const Result csv_before = demctl({"results", std::to_string(done), "--format", "csv"});
  ASSERT_EQ(csv_before.code, 0);
  ASSERT_GT(csv_before.out.size(), 100u);

  stop_server();
  start_server();
  EXPECT_EQ(jobs(), before);
  EXPECT_EQ(demctl({"results", std::to_string(done), "--format", "csv"}).out, csv_before.out);
  EXPECT_EQ(show(queued)["state"], "queued");
  start_workers(1);
  const Result watched = demctl({"watch", std::to_string(queued)}, 300s);
  EXPECT_EQ(watched.code, 0) << watched.err;
  EXPECT_EQ(watched.out, "job " + std::to_string(queued) + " succeeded (" +
                             std::to_string(show(queued)["sample_count"].get<long>()) + " samples)\n");
}

TEST_F(ServiceTest, ClosedPortExits3AndUnknownJobExits4) {
  address_ = "127.0.0.1:" + std::to_string(closed_port());
  const auto t0 = test_support::Clock::now();
  const Result down = demctl({"jobs"}, 30s);
  EXPECT_EQ(down.code, 3) << down.err;
  EXPECT_LT(test_support::Clock::now() - t0, 20s);
  EXPECT_EQ(down.err.rfind("demctl: cannot reach the server at " + address_ + " (", 0), 0u) << down.err;
  EXPECT_EQ(std::count(down.err.begin(), down.err.end(), '\n'), 1) << down.err;
  EXPECT_EQ(demctl({"submit", "triaxial", "--rd", "50", "--sigma3", "100"}, 30s).code, 3);

  start_server();
  // --server wins over $DEMCTL_SERVER; a bad address is a usage error.
  const std::string good = address_;
  address_ = "127.0.0.1:" + std::to_string(closed_port());
  EXPECT_EQ(demctl({"jobs", "--server", good}).code, 0);
  const Result bad_address = demctl({"jobs", "--server", "localhost"});
  EXPECT_EQ(bad_address.code, 2);
  EXPECT_NE(bad_address.err.find("--server = localhost: allowed HOST:PORT"), std::string::npos) << bad_address.err;
  address_ = good;
  for (const std::vector<std::string>& args : std::vector<std::vector<std::string>>{
           {"show", "42"}, {"watch", "42"}, {"cancel", "42"}, {"results", "42", "--format", "json"}}) {
    const Result r = demctl(args);
    EXPECT_EQ(r.code, 4) << args[0] << ": " << r.err;
    EXPECT_EQ(r.err, "demctl: job 42 not found\n") << args[0];
  }
  const Result sweep404 = demctl({"sweep", "show", "nothing-here"});
  EXPECT_EQ(sweep404.code, 4) << sweep404.err;
}

TEST_F(ServiceTest, BadInputIsRefusedBeforeAnythingIsSent) {
  start_server();
  // As `run` validates: one line naming the flag and value, exit 2.
  const Result bad = demctl({"submit", "triaxial", "--rd", "120", "--sigma3", "100"});
  EXPECT_EQ(bad.code, 2);
  EXPECT_EQ(bad.err, "demctl: --rd = 120: allowed 0..100 (%)\n");
  EXPECT_TRUE(bad.out.empty()) << bad.out;
  const Result threads = demctl({"submit", "triaxial", "--rd", "50", "--sigma3", "100", "--threads", "2"});
  EXPECT_EQ(threads.code, 2);
  EXPECT_NE(threads.err.find("--threads"), std::string::npos) << threads.err;
  // A sweep checks every combination first.
  const Result sweep = demctl({"sweep", "triaxial", "--rd", "40,120", "--sigma3", "20,30"});
  EXPECT_EQ(sweep.code, 2);
  EXPECT_EQ(sweep.err, "demctl: --rd = 120: allowed 0..100 (%)\n");
  const Result cycles = demctl({"sweep", "triaxial", "--rd", "40", "--sigma3", "20", "--cycles", "1;2"});
  EXPECT_EQ(cycles.code, 2);
  EXPECT_NE(cycles.err.find("cannot be swept"), std::string::npos) << cycles.err;
  EXPECT_TRUE(jobs().empty());
  // The server's INVALID_ARGUMENT: its message, exit 2.
  const Result name = demctl({"submit", "triaxial", "--rd", "50", "--sigma3", "100", "--sweep", "no spaces"});
  EXPECT_EQ(name.code, 2);
  EXPECT_NE(name.err.find("sweep = \"no spaces\""), std::string::npos) << name.err;
  EXPECT_TRUE(jobs().empty());
  const Result format = demctl({"jobs", "--format", "yaml"});
  EXPECT_EQ(format.code, 2);
  EXPECT_EQ(format.err, "demctl: --format = yaml: allowed table, json\n");
}
