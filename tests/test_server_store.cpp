// The server's store and services, in-process: schema and migrations, submit validation, the
// porosity-bounds and prepared-sample dependencies, leases, reports, cancel, expiry, paging, watching.
#include <gtest/gtest.h>
#include <sqlite3.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <limits>
#include <string>
#include <thread>
#include <vector>

#include "bounds_key.hpp"
#include "convert.hpp"
#include "job_service.hpp"
#include "job_views.hpp"
#include "sample_hub.hpp"
#include "request_error_support.hpp"
#include "store.hpp"
#include "temp_dir.hpp"
#include "worker_service.hpp"

namespace dem::server {
namespace {

namespace fs = std::filesystem;
using Code = RequestError::Code;

/// A fresh directory, removed with everything in it.
using test_support::TempDir;
using test::request_error_code;
using test::request_error_message;

v1::JobSpec triaxial_spec(double rd = 0.5, double sigma3 = 100e3, std::uint64_t seed = 1) {
  JobSpec s;
  s.kind = JobKind::Triaxial;
  s.rd = rd;
  s.sigma3 = sigma3;
  s.sample.seed = seed;
  return wire::to_proto(s);
}

v1::JobSpec with_given_bounds(v1::JobSpec spec) {
  spec.mutable_bounds()->set_n_min(0.40);
  spec.mutable_bounds()->set_n_max(0.50);
  spec.set_bounds_given(true);
  return spec;
}

v1::JobSpec bounds_spec(std::uint64_t seed = 1) {
  JobSpec s;
  s.kind = JobKind::PorosityBounds;
  s.sample.seed = seed;
  return wire::to_proto(s);
}

v1::PorosityBounds found_bounds() {
  v1::PorosityBounds b;
  b.set_n_min(0.427);
  b.set_n_max(0.504);
  b.set_steps(12345);
  for (int i = 0; i < 3; ++i) {
    v1::RefdPoint* p = b.add_path();
    p->set_friction_deg(19.0 - 9.5 * i);
    p->set_porosity(0.504 - 0.03 * i);
    p->set_step(1000 * (i + 1));
  }
  return b;
}

v1::Sample sample(std::int64_t seq) {
  v1::Sample s;
  s.set_seq(seq);
  s.set_step(seq * 100);
  s.set_eps1(0.001 * static_cast<double>(seq));
  return s;
}

v1::ReportRequest report_of(const LeaseGrant& g, std::vector<std::int64_t> seqs) {
  v1::ReportRequest r;
  r.set_lease_id(g.lease_id);
  r.set_job_id(g.job.id());
  for (std::int64_t s : seqs) *r.add_samples() = sample(s);
  return r;
}

v1::CompleteRequest complete_of(const LeaseGrant& g) {
  v1::CompleteRequest c;
  c.set_lease_id(g.lease_id);
  c.set_job_id(g.job.id());
  c.set_result_json("{\"ok\": true}");
  if (g.job.spec().kind() == v1::JOB_KIND_POROSITY_BOUNDS) *c.mutable_bounds() = found_bounds();
  return c;
}

v1::FailRequest fail_of(const LeaseGrant& g, const std::string& error, bool cancelled = false) {
  v1::FailRequest f;
  f.set_lease_id(g.lease_id);
  f.set_job_id(g.job.id());
  f.set_error(error);
  f.set_cancelled(cancelled);
  return f;
}

class StoreTest : public ::testing::Test {
 protected:
  StoreOptions options(std::int64_t lease_timeout_ms = 30000) {
    StoreOptions o;
    o.lease_timeout_ms = lease_timeout_ms;
    o.log = [this](const std::string& line) { log.push_back(line); };
    o.on_change = [this](const Change& c) {
      hub.notify(c.jobs);
      if (c.queued) hub.notify_queue();
    };
    return o;
  }
  Store& open(std::int64_t lease_timeout_ms = 30000) {
    store.reset();
    store = std::make_unique<Store>(dir.file("jobs.db"), options(lease_timeout_ms));
    return *store;
  }
  /// Closes the store and runs `sql` on its file, as an older server left it (migration tests).
  void rewrite_file(const char* sql) {
    store.reset();
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open(dir.file("jobs.db").c_str(), &db), SQLITE_OK);
    ASSERT_EQ(sqlite3_exec(db, sql, nullptr, nullptr, nullptr), SQLITE_OK) << sqlite3_errmsg(db);
    sqlite3_close(db);
  }

  TempDir dir;
  SampleHub hub;
  std::vector<std::string> log;
  std::unique_ptr<Store> store;
};

// --- Schema --------------------------------------------------------------------------------------

TEST_F(StoreTest, FreshDatabaseGetsLatestSchemaInWalMode) {
  Store& s = open();
  EXPECT_EQ(s.schema_version(), Store::kSchemaVersion);
  EXPECT_EQ(s.job_count(), 0);
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(dir.file("jobs.db").c_str(), &db), SQLITE_OK);
  sqlite3_stmt* st = nullptr;
  ASSERT_EQ(sqlite3_prepare_v2(db, "PRAGMA journal_mode", -1, &st, nullptr), SQLITE_OK);
  ASSERT_EQ(sqlite3_step(st), SQLITE_ROW);
  EXPECT_STREQ(reinterpret_cast<const char*>(sqlite3_column_text(st, 0)), "wal");
  sqlite3_finalize(st);
  sqlite3_close(db);
}

TEST_F(StoreTest, ReopenKeepsJobsAndSamples) {
  std::int64_t id = 0;
  std::string lease_id;
  {
    Store& s = open();
    id = s.submit(with_given_bounds(triaxial_spec()), "reopen").id();
    auto g = s.lease("w1");
    ASSERT_TRUE(g);
    lease_id = g->lease_id;
    s.report(report_of(*g, {1, 2, 3}));
  }
  store.reset();
  Store& s = open();
  EXPECT_EQ(s.schema_version(), Store::kSchemaVersion);
  const v1::Job job = s.get_job(id);
  EXPECT_EQ(job.state(), v1::JOB_STATE_RUNNING);  // keeps its lease until it expires
  EXPECT_EQ(job.sample_count(), 3);
  EXPECT_EQ(job.sweep(), "reopen");
  EXPECT_EQ(job.worker(), "w1");
  EXPECT_EQ(s.samples_after(id, 0).size(), 3u);
  v1::ReportRequest r;
  r.set_lease_id(lease_id);
  r.set_job_id(id);
  *r.add_samples() = sample(4);
  EXPECT_NO_THROW(s.report(r));  // the worker reconnects with its lease
  EXPECT_EQ(s.get_job(id).sample_count(), 4);
}

TEST_F(StoreTest, NewerSchemaIsRefused) {
  open();
  rewrite_file("PRAGMA user_version = 99");
  try {
    open();
    FAIL() << "a newer schema was accepted";
  } catch (const StoreError& e) {
    EXPECT_NE(std::string(e.what()).find("newer"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("99"), std::string::npos) << e.what();
  }
}

// --- Submit ----------------------------------------------------------------------------------------

TEST_F(StoreTest, BadSubmissionsChangeNothing) {
  Store& s = open();
  s.submit(with_given_bounds(triaxial_spec()));
  ASSERT_EQ(s.job_count(), 1);

  const std::string rd = request_error_message([&] { s.submit(triaxial_spec(1.5)); });
  EXPECT_NE(rd.find("rd"), std::string::npos) << rd;
  EXPECT_NE(rd.find("1.5"), std::string::npos) << rd;

  v1::JobSpec unspecified = triaxial_spec();
  unspecified.set_kind(v1::JOB_KIND_UNSPECIFIED);
  EXPECT_EQ(request_error_code([&] { s.submit(unspecified); }), Code::InvalidArgument);

  v1::JobSpec bad_material = triaxial_spec();
  bad_material.mutable_material()->set_contact_modulus_pa(-1.0);
  EXPECT_EQ(request_error_code([&] { s.submit(bad_material); }), Code::InvalidArgument);

  EXPECT_EQ(request_error_code([&] { s.submit(triaxial_spec(), "bad name!"); }), Code::InvalidArgument);
  EXPECT_EQ(request_error_code([&] { s.submit(triaxial_spec(), std::string(65, 'a')); }), Code::InvalidArgument);

  EXPECT_EQ(s.job_count(), 1);
  EXPECT_TRUE(s.list_sweeps().empty());

  JobService service(s, hub);
  v1::SubmitJobRequest req;
  *req.mutable_spec() = triaxial_spec(-0.1);
  v1::SubmitJobResponse resp;
  grpc::ServerContext ctx;
  const grpc::Status status = service.SubmitJob(&ctx, &req, &resp);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(status.error_message().find("rd"), std::string::npos) << status.error_message();
  EXPECT_EQ(s.job_count(), 1);
}

TEST(BoundsKey, CoversMaterialSampleRefdOnly) {
  const std::string k = bounds_key(triaxial_spec(0.5, 100e3, 7));
  EXPECT_EQ(k, bounds_key(triaxial_spec(0.9, 300e3, 7)));   // rd, sigma3 do not matter
  EXPECT_EQ(k, bounds_key(bounds_spec(7)));                 // nor the kind
  EXPECT_NE(k, bounds_key(triaxial_spec(0.5, 100e3, 8)));   // the seed does
  v1::JobSpec f = triaxial_spec(0.5, 100e3, 7);
  f.mutable_material()->set_friction_deg(f.material().friction_deg() + 1e-12);
  EXPECT_NE(k, bounds_key(f));  // %.17g: every bit
  v1::JobSpec r = triaxial_spec(0.5, 100e3, 7);
  r.mutable_refd()->set_friction_steps(11);
  EXPECT_NE(k, bounds_key(r));
  // The preparation material (set by default): each of its fields, and absent (the material's
  // damping, damping's at phi_mu = 0, no cap) differs from any value.
  const v1::JobSpec base = triaxial_spec(0.5, 100e3, 7);
  v1::JobSpec off = base, d = base, d0 = base, fr = base, c = base;
  off.mutable_refd()->clear_damping();
  off.mutable_refd()->clear_frictionless_damping();
  off.mutable_refd()->set_max_stiffness_ratio(0.0);
  d.mutable_refd()->set_damping(0.07);
  d0.mutable_refd()->set_damping(0.0);
  fr.mutable_refd()->set_frictionless_damping(0.07);
  c.mutable_refd()->set_max_stiffness_ratio(2e4);
  v1::JobSpec fire_off = base, fire3 = base;  // FIRE: off is the key before it; another factor differs
  fire_off.mutable_refd()->set_fire_time_step_factor(0.0);
  fire3.mutable_refd()->set_fire_time_step_factor(3.0);
  for (const v1::JobSpec* x : {&off, &d, &d0, &fr, &c, &fire_off, &fire3}) EXPECT_NE(k, bounds_key(*x));
  EXPECT_EQ(bounds_key(fire_off).find("fire"), std::string::npos);
  EXPECT_NE(bounds_key(fire3), bounds_key(base));
  EXPECT_NE(bounds_key(d), bounds_key(d0));
  EXPECT_NE(bounds_key(d), bounds_key(fr));
  v1::JobSpec t = triaxial_spec(0.5, 100e3, 7);
  t.mutable_triaxial()->set_final_strain(0.1);
  EXPECT_EQ(k, bounds_key(t));
  EXPECT_TRUE(needs_bounds(triaxial_spec()));
  EXPECT_FALSE(needs_bounds(with_given_bounds(triaxial_spec())));
  EXPECT_FALSE(needs_bounds(bounds_spec()));
}

// --- The porosity-bounds dependency ----------------------------------------------------------------

// A worker's result is checked like user input (issue 23): a refused Complete fails the attempt with
// the reason, its waiting dependents with it, and nothing of it is stored or cached.
TEST_F(StoreTest, AWorkersBadBoundsAreRefusedFailTheJobAndAreNotCached) {
  Store& s = open();
  const v1::Job a = s.submit(triaxial_spec(0.3, 100e3), "");
  const v1::Job prep = s.get_job(a.depends_on());
  const std::int64_t bounds_id = prep.depends_on();
  auto g = s.lease("w1");
  ASSERT_TRUE(g);
  ASSERT_EQ(g->job.id(), bounds_id);
  v1::CompleteRequest bad = complete_of(*g);
  bad.mutable_bounds()->set_n_min(std::nan(""));
  bad.mutable_bounds()->set_n_max(-5.0);
  try {
    s.complete(bad);
    ADD_FAILURE() << "bounds n_min = NaN accepted";
  } catch (const RequestError& e) {
    EXPECT_EQ(e.code(), Code::InvalidArgument);
    EXPECT_NE(std::string(e.what()).find("bounds.n_min = nan: allowed [0, 1)"), std::string::npos) << e.what();
  }
  const v1::Job failed = s.get_job(bounds_id);
  EXPECT_EQ(failed.state(), v1::JOB_STATE_FAILED);
  EXPECT_NE(failed.error().find("the worker's result was refused: bounds.n_min = nan"), std::string::npos)
      << failed.error();
  EXPECT_EQ(s.get_job(prep.id()).state(), v1::JOB_STATE_FAILED);
  EXPECT_EQ(s.get_job(a.id()).state(), v1::JOB_STATE_FAILED);
  // Not cached: the next job of the same material waits for a new bounds job, which can succeed.
  const v1::Job b = s.submit(triaxial_spec(0.3, 200e3), "");
  ASSERT_EQ(b.state(), v1::JOB_STATE_WAITING);
  const std::int64_t again = s.get_job(b.depends_on()).depends_on();
  EXPECT_NE(again, bounds_id);
  auto g2 = s.lease("w1");
  ASSERT_TRUE(g2);
  EXPECT_EQ(g2->job.id(), again);
  s.complete(complete_of(*g2));
  EXPECT_EQ(s.get_job(again).state(), v1::JOB_STATE_SUCCEEDED);
  EXPECT_EQ(s.get_job(b.depends_on()).state(), v1::JOB_STATE_QUEUED);
}

TEST_F(StoreTest, AWorkersResultThatIsNotJsonOrNotFiniteIsRefused) {
  Store& s = open();
  struct Case {
    const char* what;
    std::function<void(v1::CompleteRequest&)> spoil;
    const char* message;
  };
  const std::vector<Case> cases = {
      {"result_json", [](v1::CompleteRequest& c) { c.set_result_json("not json {"); }, "result_json: not JSON"},
      {"a JSON array", [](v1::CompleteRequest& c) { c.set_result_json("[1, 2]"); }, "allowed one JSON object"},
      {"an infinite number", [](v1::CompleteRequest& c) { c.set_result_json("{\"q\": {\"e0\": 1e999}}"); },
       "result_json: a number beyond the range of a double"},
      {"porosity", [](v1::CompleteRequest& c) { c.set_porosity(-3.0); }, "porosity = -3: allowed [0, 1)"},
      {"rd_reached", [](v1::CompleteRequest& c) { c.set_rd_reached(std::nan("")); }, "rd_reached = nan"},
      {"macro", [](v1::CompleteRequest& c) { c.mutable_macro()->set_e0_pa(std::nan("")); }, "macro.e0_pa = nan"},
      {"a warning with ESC", [](v1::CompleteRequest& c) { c.add_warnings("ok\x1b[2J"); },
       "warnings[0] = 6 bytes with control characters: allowed at most 1000 bytes without control characters"},
      {"a warning of 2 kB", [](v1::CompleteRequest& c) { c.add_warnings("fine"), c.add_warnings(std::string(2000, 'w')); },
       "warnings[1] = 2000 bytes: allowed at most 1000"},
      {"21 warnings",
       [](v1::CompleteRequest& c) {
         for (int k = 0; k < 21; ++k) c.add_warnings("w");
       },
       "warnings: 21: allowed at most 20"},
  };
  std::uint64_t seed = 100;  // one bounds job each, none shared
  for (const Case& c : cases) {
    const v1::Job j = s.submit(bounds_spec(++seed), "");
    auto g = s.lease("w1");
    ASSERT_TRUE(g);
    ASSERT_EQ(g->job.id(), j.id());
    v1::CompleteRequest req = complete_of(*g);
    c.spoil(req);
    try {
      s.complete(req);
      ADD_FAILURE() << c.what << ": accepted";
    } catch (const RequestError& e) {
      EXPECT_EQ(e.code(), Code::InvalidArgument) << c.what;
      EXPECT_NE(std::string(e.what()).find(c.message), std::string::npos) << c.what << ": " << e.what();
    }
    const v1::Job after = s.get_job(j.id());
    EXPECT_EQ(after.state(), v1::JOB_STATE_FAILED) << c.what;
    EXPECT_NE(after.error().find(c.message), std::string::npos) << c.what << ": " << after.error();
  }
}

// A result's warnings (core's JobOutcome::warnings: a sample far from its target RD) are kept on the
// job: the job succeeded, and `demctl show` and the dashboard say what to read its results with.
TEST_F(StoreTest, AResultsWarningsAreKeptOnTheSucceededJob) {
  Store& s = open();
  const v1::Job j = s.submit(with_given_bounds(triaxial_spec()), "");
  auto g = s.lease("w1");
  ASSERT_TRUE(g);
  v1::CompleteRequest req = complete_of(*g);
  req.add_warnings("the sample reached RD 63.0 % against the target 50.0 %");
  s.complete(req);
  const v1::Job done = s.get_job(j.id());
  EXPECT_EQ(done.state(), v1::JOB_STATE_SUCCEEDED);
  ASSERT_EQ(done.warnings_size(), 1);
  EXPECT_EQ(done.warnings(0), "the sample reached RD 63.0 % against the target 50.0 %");
  open();  // durable
  EXPECT_EQ(store->get_job(j.id()).warnings_size(), 1);
}

// A worker's samples and progress are checked like user input (issue 23): a refused report fails the
// attempt with the reason, and nothing of it is stored (the two good samples before it stay).
TEST_F(StoreTest, AWorkersBadSamplesOrProgressAreRefusedAndFailTheJob) {
  Store& s = open();
  struct Case {
    const char* what;
    std::function<void(v1::ReportRequest&)> spoil;  // of a report of samples 3 and 4
    const char* message;
  };
  const std::string ten_kb(10'000, 'x');
  const std::vector<Case> cases = {
      {"seq 0", [](v1::ReportRequest& r) { r.mutable_samples(0)->set_seq(0); }, "samples.seq = 0"},
      {"NaN eps1", [](v1::ReportRequest& r) { r.mutable_samples(0)->set_eps1(std::nan("")); },
       "samples[0].eps1 = nan: allowed a finite number"},
      {"infinite q", [](v1::ReportRequest& r) { r.mutable_samples(1)->set_q_pa(HUGE_VAL); }, "samples[1].q_pa = inf"},
      {"negative step", [](v1::ReportRequest& r) { r.mutable_samples(0)->set_step(-5); },
       "samples[0].step = -5: allowed >= 0 and after the sample before it (step 200)"},
      {"step before the stored one", [](v1::ReportRequest& r) { r.mutable_samples(0)->set_step(150); },
       "samples[0].step = 150: allowed >= 0 and after the sample before it (step 200)"},
      {"step repeated", [](v1::ReportRequest& r) { r.mutable_samples(1)->set_step(300); },
       "samples[1].step = 300: allowed >= 0 and after the sample before it (step 300)"},
      {"porosity", [](v1::ReportRequest& r) { r.mutable_samples(0)->set_porosity(1.5); },
       "samples[0].porosity = 1.5: allowed [0, 1)"},
      {"negative coordination", [](v1::ReportRequest& r) { r.mutable_samples(0)->set_coordination(-1.0); },
       "samples[0].coordination = -1"},
      {"stage with ESC", [](v1::ReportRequest& r) { r.mutable_progress()->set_stage("a\x1b[2Jb"); },
       "progress.stage = 6 bytes with control characters: allowed at most 200 bytes without control characters"},
      {"phase with a newline", [](v1::ReportRequest& r) { r.mutable_progress()->set_phase("shear\nfake line"); },
       "progress.phase = 15 bytes with control characters"},
      {"10 kB stage", [&](v1::ReportRequest& r) { r.mutable_progress()->set_stage(ten_kb); },
       "progress.stage = 10000 bytes: allowed at most 200 bytes"},
      {"NaN fraction", [](v1::ReportRequest& r) { r.mutable_progress()->set_fraction(std::nan("")); },
       "progress.fraction = nan: allowed [0, 1]"},
      {"negative unbalanced", [](v1::ReportRequest& r) { r.mutable_progress()->set_unbalanced_ratio(-1.0); },
       "progress.unbalanced_ratio = -1"},
  };
  double sigma3 = 100e3;  // one job each
  for (const Case& c : cases) {
    const v1::Job j = s.submit(with_given_bounds(triaxial_spec(0.5, sigma3 += 1e3)), "");
    auto g = s.lease("w1");
    ASSERT_TRUE(g);
    ASSERT_EQ(g->job.id(), j.id());
    s.report(report_of(*g, {1, 2}));
    v1::ReportRequest r = report_of(*g, {3, 4});
    r.mutable_progress()->set_stage("triaxial");
    c.spoil(r);
    try {
      s.report(r);
      ADD_FAILURE() << c.what << ": accepted";
    } catch (const RequestError& e) {
      EXPECT_EQ(e.code(), Code::InvalidArgument) << c.what;
      EXPECT_NE(std::string(e.what()).find("Report of job " + std::to_string(j.id()) + " refused: "), std::string::npos)
          << e.what();
      EXPECT_NE(std::string(e.what()).find(c.message), std::string::npos) << c.what << ": " << e.what();
      EXPECT_LT(std::string(e.what()).size(), 400u) << c.what << ": the input is not echoed";
    }
    const v1::Job after = s.get_job(j.id());
    EXPECT_EQ(after.state(), v1::JOB_STATE_FAILED) << c.what;
    EXPECT_NE(after.error().find(c.message), std::string::npos) << c.what << ": " << after.error();
    EXPECT_EQ(after.sample_count(), 2) << c.what << ": nothing of the refused report is stored";
    EXPECT_NE(after.progress().stage(), "triaxial") << c.what;
  }
}

TEST_F(StoreTest, TwoTriaxialJobsShareOneBoundsJobThenTheCache) {
  // Two RDs: two preparation jobs (triaxial -> preparation -> porosity bounds), one bounds job.
  Store& s = open();
  const v1::Job a = s.submit(triaxial_spec(0.3, 100e3), "grid");
  const v1::Job b = s.submit(triaxial_spec(0.7, 200e3), "grid");
  ASSERT_EQ(s.job_count(), 5);
  EXPECT_EQ(a.state(), v1::JOB_STATE_WAITING);
  EXPECT_EQ(b.state(), v1::JOB_STATE_WAITING);
  const v1::Job pa = s.get_job(a.depends_on()), pb = s.get_job(b.depends_on());
  EXPECT_NE(pa.id(), pb.id());
  for (const v1::Job& p : {pa, pb}) {
    EXPECT_EQ(p.spec().kind(), v1::JOB_KIND_PREPARATION);
    EXPECT_EQ(p.state(), v1::JOB_STATE_WAITING);
  }
  ASSERT_GT(pa.depends_on(), 0);
  EXPECT_EQ(pa.depends_on(), pb.depends_on());
  const v1::Job bounds_job = s.get_job(pa.depends_on());
  EXPECT_EQ(bounds_job.spec().kind(), v1::JOB_KIND_POROSITY_BOUNDS);
  EXPECT_EQ(bounds_job.state(), v1::JOB_STATE_QUEUED);
  EXPECT_EQ(bounds_job.sweep(), "");
  EXPECT_EQ(bounds_key(bounds_job.spec()), bounds_key(a.spec()));

  // Only the bounds job can be leased.
  auto g = s.lease("w1");
  ASSERT_TRUE(g);
  EXPECT_EQ(g->job.id(), bounds_job.id());
  EXPECT_FALSE(s.lease("w2"));
  s.complete(complete_of(*g));

  for (const v1::Job& p : {pa, pb}) {
    const v1::Job now = s.get_job(p.id());
    EXPECT_EQ(now.state(), v1::JOB_STATE_QUEUED);
    ASSERT_TRUE(now.spec().has_bounds());
    EXPECT_EQ(now.spec().bounds().n_min(), 0.427);
    EXPECT_EQ(now.spec().bounds().n_max(), 0.504);
    EXPECT_EQ(now.spec().bounds().path_size(), 3);
    EXPECT_FALSE(now.spec().bounds_given());
    EXPECT_EQ(now.spec().rd(), p.spec().rd());  // the rest of the spec as submitted
  }
  EXPECT_EQ(s.get_job(a.id()).state(), v1::JOB_STATE_WAITING);  // for its prepared sample
  const v1::Job done = s.get_job(bounds_job.id());
  EXPECT_EQ(done.state(), v1::JOB_STATE_SUCCEEDED);
  EXPECT_EQ(done.bounds().path_size(), 3);

  // The leased preparation job carries the bounds.
  auto gp = s.lease("w1");
  ASSERT_TRUE(gp);
  EXPECT_EQ(gp->job.id(), pa.id());
  EXPECT_EQ(gp->job.spec().bounds().path_size(), 3);

  // The bounds cache: another RD's preparation job is queued at once, no new bounds job.
  const v1::Job c = s.submit(triaxial_spec(0.5, 50e3));
  EXPECT_EQ(c.state(), v1::JOB_STATE_WAITING);
  const v1::Job pc = s.get_job(c.depends_on());
  EXPECT_EQ(pc.state(), v1::JOB_STATE_QUEUED);
  EXPECT_EQ(pc.depends_on(), 0);
  EXPECT_EQ(pc.spec().bounds().path_size(), 3);
  EXPECT_EQ(s.job_count(), 7);

  // Another seed is another material sample: a new bounds job.
  const v1::Job d = s.submit(triaxial_spec(0.5, 50e3, 2));
  EXPECT_EQ(d.state(), v1::JOB_STATE_WAITING);
  EXPECT_NE(s.get_job(d.depends_on()).depends_on(), bounds_job.id());
  EXPECT_EQ(s.job_count(), 10);

  const std::vector<v1::Sweep> sweeps = s.list_sweeps();
  ASSERT_EQ(sweeps.size(), 1u);
  EXPECT_EQ(sweeps[0].name(), "grid");
  EXPECT_EQ(sweeps[0].jobs(), 2);
}

TEST_F(StoreTest, UserBoundsJobIsSharedAndFillsTheCache) {
  Store& s = open();
  const v1::Job pb = s.submit(bounds_spec());
  const v1::Job t = s.submit(triaxial_spec());
  EXPECT_EQ(t.state(), v1::JOB_STATE_WAITING);
  EXPECT_EQ(s.get_job(t.depends_on()).depends_on(), pb.id());  // through its preparation job
  EXPECT_EQ(s.job_count(), 3);
  auto g = s.lease("w");
  ASSERT_TRUE(g);
  s.complete(complete_of(*g));
  EXPECT_EQ(s.get_job(t.depends_on()).state(), v1::JOB_STATE_QUEUED);
  EXPECT_EQ(s.get_job(s.submit(triaxial_spec(0.9)).depends_on()).state(), v1::JOB_STATE_QUEUED);
  // A sample job needs the same bounds; one with given bounds needs none (and no preparation job).
  JobSpec sample_job;
  sample_job.kind = JobKind::Sample;
  sample_job.rd = 0.4;
  sample_job.sigma3 = 100e3;
  EXPECT_EQ(s.get_job(s.submit(wire::to_proto(sample_job)).depends_on()).state(), v1::JOB_STATE_QUEUED);
  EXPECT_EQ(s.job_count(), 7);
  EXPECT_EQ(s.submit(with_given_bounds(triaxial_spec())).state(), v1::JOB_STATE_QUEUED);
  EXPECT_EQ(s.job_count(), 8);
}

TEST_F(StoreTest, FailedOrCancelledBoundsJobFailsItsDependents) {
  Store& s = open();
  const v1::Job a = s.submit(triaxial_spec(0.3));
  const v1::Job b = s.submit(triaxial_spec(0.6));
  auto g = s.lease("w");
  ASSERT_TRUE(g);
  s.fail(fail_of(*g, "REFD did not converge"));
  EXPECT_EQ(s.get_job(g->job.id()).state(), v1::JOB_STATE_FAILED);
  EXPECT_EQ(s.get_job(g->job.id()).error(), "REFD did not converge");
  const std::string bounds_failed = "porosity-bounds job " + std::to_string(g->job.id()) + " failed: REFD did not converge";
  for (const v1::Job& j : {a, b}) {
    // Down the chain: the preparation job fails, then the triaxial job waiting for it.
    const v1::Job p = s.get_job(j.depends_on());
    EXPECT_EQ(p.state(), v1::JOB_STATE_FAILED);
    EXPECT_EQ(p.error(), bounds_failed);
    const v1::Job now = s.get_job(j.id());
    EXPECT_EQ(now.state(), v1::JOB_STATE_FAILED);
    EXPECT_EQ(now.error(), "preparation job " + std::to_string(p.id()) + " failed: " + bounds_failed);
    EXPECT_GT(now.end_time_ms(), 0);
  }
  EXPECT_FALSE(s.lease("w"));

  // A new submit after the failure starts a new bounds job (no cache from a failure).
  const v1::Job c = s.submit(triaxial_spec(0.3));
  EXPECT_EQ(c.state(), v1::JOB_STATE_WAITING);
  const std::int64_t c_bounds = s.get_job(c.depends_on()).depends_on();
  EXPECT_NE(c_bounds, g->job.id());
  s.cancel(c_bounds);
  const v1::Job cn = s.get_job(c.id());
  EXPECT_EQ(cn.state(), v1::JOB_STATE_FAILED);
  EXPECT_EQ(cn.error(), "preparation job " + std::to_string(c.depends_on()) + " failed: porosity-bounds job " +
                            std::to_string(c_bounds) + " was cancelled");
}

// --- Prepared samples (schema 5) -------------------------------------------------------------------

/// A preparation job's end: its prepared sample stored, then Complete.
void finish_preparation(Store& s, const LeaseGrant& g, const std::string& state) {
  ASSERT_EQ(g.job.spec().kind(), v1::JOB_KIND_PREPARATION);
  s.put_prepared_sample(g.job.id(), g.lease_id, state);
  s.complete(complete_of(g));
}

TEST(PreparedKey, AddsRdToTheBoundsKeyOnly) {
  const v1::JobSpec a = triaxial_spec(0.5, 100e3);
  EXPECT_EQ(prepared_key(a), prepared_key(triaxial_spec(0.5, 300e3)));  // not sigma3
  v1::JobSpec other_shear = a;
  other_shear.mutable_triaxial()->set_final_strain(0.05);
  other_shear.mutable_isotropic()->set_tolerance(0.02);
  EXPECT_EQ(prepared_key(a), prepared_key(other_shear));
  EXPECT_NE(prepared_key(a), prepared_key(triaxial_spec(0.6, 100e3)));
  EXPECT_NE(prepared_key(a), prepared_key(triaxial_spec(0.5, 100e3, 2)));
  EXPECT_EQ(prepared_key(a).rfind(bounds_key(a), 0), 0u);
  EXPECT_EQ(prepared_key(preparation_job_spec(a)), prepared_key(a));
  EXPECT_TRUE(shares_prepared_sample(a));
  EXPECT_FALSE(shares_prepared_sample(with_given_bounds(a)));
  v1::JobSpec packing = a;
  packing.set_packing("0 0 0 0.1 -1\n");
  EXPECT_FALSE(shares_prepared_sample(packing));
  EXPECT_FALSE(shares_prepared_sample(bounds_spec()));
}

// Issue 20: a job whose rd is meant at sigma3 prepares its own sample (the preparation's target
// depends on sigma3): never a preparation job's, of any key; it waits for the same bounds job.
TEST(PreparedKey, AnRdAtSigma3JobSharesTheBoundsOnly) {
  const v1::JobSpec a = triaxial_spec(0.5, 100e3);
  v1::JobSpec at3 = a;
  at3.set_rd_at(v1::RD_AT_SIGMA3);
  EXPECT_FALSE(shares_prepared_sample(at3));
  EXPECT_EQ(bounds_key(at3), bounds_key(a));
  EXPECT_NE(prepared_key(at3), prepared_key(a));
  EXPECT_NE(prepared_key(at3).find(";rd_at=sigma3"), std::string::npos) << prepared_key(at3);
  EXPECT_EQ(prepared_key(a).find("rd_at"), std::string::npos) << "the keys of other jobs as they were";
}

TEST_F(StoreTest, AnRdAtSigma3JobWaitsForTheBoundsAndPreparesItsOwnSample) {
  Store& s = open();
  const v1::Job shared = s.submit(triaxial_spec(0.5, 100e3), "");
  const v1::Job prep = s.get_job(shared.depends_on());
  ASSERT_EQ(prep.spec().kind(), v1::JOB_KIND_PREPARATION);
  v1::JobSpec spec = triaxial_spec(0.5, 100e3);
  spec.set_rd_at(v1::RD_AT_SIGMA3);
  const v1::Job own = s.submit(spec, "");
  EXPECT_EQ(own.state(), v1::JOB_STATE_WAITING);
  EXPECT_EQ(own.depends_on(), prep.depends_on()) << "the bounds job of the preparation, not the preparation";
  EXPECT_EQ(s.get_job(own.depends_on()).spec().kind(), v1::JOB_KIND_POROSITY_BOUNDS);
  EXPECT_EQ(own.spec().prepared_sample_job(), 0);
  EXPECT_EQ(own.spec().rd_at(), v1::RD_AT_SIGMA3);
}

// Issue 18 part 3: a sweep over sigma3 at one RD prepares its sample once.
TEST_F(StoreTest, SweepOverSigma3SharesOnePreparationJobAndItsStateSurvivesARestart) {
  std::int64_t prep = 0, a_id = 0, b_id = 0;
  {
    Store& s = open();
    const v1::Job a = s.submit(triaxial_spec(0.5, 100e3), "sweep");
    const v1::Job b = s.submit(triaxial_spec(0.5, 200e3), "sweep");
    a_id = a.id();
    b_id = b.id();
    EXPECT_EQ(s.job_count(), 4);  // bounds, preparation, a, b
    prep = a.depends_on();
    EXPECT_EQ(b.depends_on(), prep);
    EXPECT_EQ(b.state(), v1::JOB_STATE_WAITING);
    const v1::Job p = s.get_job(prep);
    EXPECT_EQ(p.spec().kind(), v1::JOB_KIND_PREPARATION);
    EXPECT_EQ(p.spec().rd(), 0.5);
    EXPECT_EQ(p.sweep(), "");
    EXPECT_EQ(prepared_key(p.spec()), prepared_key(a.spec()));
    EXPECT_EQ(s.list_jobs({v1::JOB_STATE_UNSPECIFIED, v1::JOB_KIND_PREPARATION, ""}).jobs.size(), 1u);

    auto gb = s.lease("w");
    ASSERT_TRUE(gb);
    s.complete(complete_of(*gb));
    auto gp = s.lease("w", 1000);
    ASSERT_TRUE(gp);
    ASSERT_EQ(gp->job.id(), prep);
    // Complete before the prepared sample is stored: refused, the job still running.
    EXPECT_EQ(request_error_code([&] { s.complete(complete_of(*gp)); }), Code::FailedPrecondition);
    EXPECT_EQ(request_error_code([&] { s.put_prepared_sample(prep, "not-the-lease", "x"); }),
              Code::FailedPrecondition);
    EXPECT_EQ(request_error_code([&] { s.put_prepared_sample(prep, gp->lease_id, ""); }), Code::InvalidArgument);
    EXPECT_EQ(s.put_prepared_sample(prep, gp->lease_id, "old", 1100), 1100 + 30000);  // extends the lease
    finish_preparation(s, *gp, "prepared-state");
    EXPECT_EQ(s.get_job(prep).state(), v1::JOB_STATE_SUCCEEDED);

    for (std::int64_t id : {a_id, b_id}) {
      const v1::Job now = s.get_job(id);
      EXPECT_EQ(now.state(), v1::JOB_STATE_QUEUED);
      EXPECT_EQ(now.spec().prepared_sample_job(), prep);
      EXPECT_EQ(now.spec().bounds().path_size(), 3);  // the bounds it was prepared with
      EXPECT_FALSE(now.spec().bounds_given());
    }
    EXPECT_EQ(s.get_job(b_id).spec().sigma3_pa(), 200e3);  // each its own sigma3
    auto ga = s.lease("w");
    ASSERT_TRUE(ga);
    EXPECT_EQ(ga->job.id(), a_id);
    EXPECT_EQ(s.prepared_sample(a_id, ga->lease_id), "prepared-state");
    EXPECT_EQ(request_error_code([&] { s.prepared_sample(a_id, "not-the-lease"); }), Code::FailedPrecondition);
    // Only a preparation job stores one.
    EXPECT_EQ(request_error_code([&] { s.put_prepared_sample(a_id, ga->lease_id, "x"); }), Code::InvalidArgument);
    s.complete(complete_of(*ga));
  }
  // A restart: the cache is in SQLite.
  store.reset();
  Store& s = open();
  const v1::Job c = s.submit(triaxial_spec(0.5, 300e3), "sweep");
  EXPECT_EQ(c.state(), v1::JOB_STATE_QUEUED);
  EXPECT_EQ(c.depends_on(), 0);
  EXPECT_EQ(c.spec().prepared_sample_job(), prep);
  EXPECT_EQ(s.job_count(), 5);  // no new bounds or preparation job
  auto gb = s.lease("w");
  ASSERT_TRUE(gb);
  EXPECT_EQ(gb->job.id(), b_id);
  EXPECT_EQ(s.prepared_sample(b_id, gb->lease_id), "prepared-state");
  auto gc = s.lease("w");
  ASSERT_TRUE(gc);
  EXPECT_EQ(s.prepared_sample(c.id(), gc->lease_id), "prepared-state");
  // Another RD is another sample: a new preparation job (the bounds cached).
  const v1::Job d = s.submit(triaxial_spec(0.6, 100e3));
  EXPECT_NE(d.depends_on(), prep);
  EXPECT_EQ(s.get_job(d.depends_on()).state(), v1::JOB_STATE_QUEUED);
  // A job that prepares its own sample has none to fetch.
  const v1::Job e = s.submit(with_given_bounds(triaxial_spec(0.5)));
  EXPECT_EQ(e.spec().prepared_sample_job(), 0);
  // Submitters may not set the server's links.
  v1::JobSpec forged = triaxial_spec(0.5);
  forged.set_prepared_sample_job(prep);
  EXPECT_NE(request_error_message([&] { s.submit(forged); }).find("prepared_sample_job = "), std::string::npos);
  v1::JobSpec own_prep = preparation_job_spec(triaxial_spec(0.5));
  EXPECT_NE(request_error_message([&] { s.submit(own_prep); }).find("kind = JOB_KIND_PREPARATION"), std::string::npos);
}

TEST_F(StoreTest, FailedOrCancelledPreparationJobFailsItsDependents) {
  Store& s = open();
  const v1::Job a = s.submit(triaxial_spec(0.5, 100e3));
  const v1::Job b = s.submit(triaxial_spec(0.5, 200e3));
  auto gb = s.lease("w");
  ASSERT_TRUE(gb);
  s.complete(complete_of(*gb));
  auto gp = s.lease("w");
  ASSERT_TRUE(gp);
  s.put_prepared_sample(gp->job.id(), gp->lease_id, "half-done");  // then it fails: never shared
  s.fail(fail_of(*gp, "did not reach the RD"));
  for (const v1::Job& j : {a, b}) {
    const v1::Job now = s.get_job(j.id());
    EXPECT_EQ(now.state(), v1::JOB_STATE_FAILED);
    EXPECT_EQ(now.error(), "preparation job " + std::to_string(gp->job.id()) + " failed: did not reach the RD");
  }
  // No cache from a failure: a new preparation job, then cancelled while queued.
  const v1::Job c = s.submit(triaxial_spec(0.5, 300e3));
  EXPECT_EQ(c.state(), v1::JOB_STATE_WAITING);
  EXPECT_NE(c.depends_on(), gp->job.id());
  s.cancel(c.depends_on());
  EXPECT_EQ(s.get_job(c.id()).error(), "preparation job " + std::to_string(c.depends_on()) + " was cancelled");
  // Cancelling a waiting dependent leaves the preparation job to the others.
  const v1::Job d = s.submit(triaxial_spec(0.5, 100e3));
  const v1::Job e = s.submit(triaxial_spec(0.5, 200e3));
  s.cancel(d.id());
  EXPECT_EQ(s.get_job(e.depends_on()).state(), v1::JOB_STATE_QUEUED);
  auto g = s.lease("w");
  ASSERT_TRUE(g);
  finish_preparation(s, *g, "state");
  EXPECT_EQ(s.get_job(e.id()).state(), v1::JOB_STATE_QUEUED);
  EXPECT_EQ(s.get_job(d.id()).state(), v1::JOB_STATE_CANCELLED);
}

// Migration 4 -> 5: a version-4 file (prepared_samples removed, user_version 4) keeps its jobs, gets
// the table, and a job submitted after the upgrade shares a preparation job waiting on the old bounds job.
TEST_F(StoreTest, SchemaFourMigratesToFiveWithPreparedSamples) {
  std::int64_t old_bounds = 0, old_job = 0;
  {
    Store& s = open();
    old_bounds = s.submit(bounds_spec()).id();
    old_job = s.submit(with_given_bounds(triaxial_spec(0.5))).id();
  }
  rewrite_file("DROP TABLE prepared_samples; DROP TABLE campaign_early_stops; DROP TABLE campaign_replicates; ALTER TABLE jobs DROP COLUMN server_made; ALTER TABLE jobs DROP COLUMN cancel_reason; PRAGMA user_version = 4");
  Store& s = open();
  EXPECT_EQ(s.schema_version(), Store::kSchemaVersion);  // 5, then 6, 7, 8
  EXPECT_EQ(s.get_job(old_job).state(), v1::JOB_STATE_QUEUED);
  const v1::Job t = s.submit(triaxial_spec(0.5, 100e3));
  EXPECT_EQ(s.get_job(t.depends_on()).depends_on(), old_bounds);
  auto g = s.lease("w");
  ASSERT_TRUE(g);
  s.complete(complete_of(*g));  // the bounds
  s.lease("w");                 // the job with given bounds
  auto gp = s.lease("w");
  ASSERT_TRUE(gp);
  finish_preparation(s, *gp, "state");
  EXPECT_EQ(s.get_job(t.id()).spec().prepared_sample_job(), gp->job.id());
}

// Migration 10 -> 11: a running job whose cancel a version-10 server requested (no reason stored) ends
// "cancelled by user" once its worker stops it, as before; a job leased again after the upgrade and
// cancelled by a user says the same.
TEST_F(StoreTest, SchemaTenMigratesToElevenAndARequestedCancelKeepsItsMessage) {
  std::int64_t running = 0;
  {
    Store& s = open();
    running = s.submit(with_given_bounds(triaxial_spec())).id();
    ASSERT_TRUE(s.lease("w"));
    EXPECT_TRUE(s.cancel(running).cancel_requested());
  }
  rewrite_file("ALTER TABLE jobs DROP COLUMN cancel_reason; PRAGMA user_version = 10");
  Store& s = open();
  EXPECT_EQ(s.schema_version(), Store::kSchemaVersion);
  const v1::Job j = s.get_job(running);
  ASSERT_EQ(j.state(), v1::JOB_STATE_RUNNING);
  EXPECT_TRUE(j.cancel_requested());
  // Its lease expires (the worker is gone): cancelled with the user's message.
  s.expire_leases(std::numeric_limits<std::int64_t>::max());
  EXPECT_EQ(s.get_job(running).state(), v1::JOB_STATE_CANCELLED);
  EXPECT_EQ(s.get_job(running).error(), "cancelled by user");
}

/// The cache key of a porosity-bounds run as dem-server wrote it up to schema 5 (key_version=1),
/// written out here on purpose: what migration 6 finds in older files.
std::string bounds_key_version_1(const v1::JobSpec& spec) {
  std::string k = "key_version=1";
  const auto real = [&k](const char* name, double v) {
    char buf[40];
    std::snprintf(buf, sizeof buf, "%.17g", v == 0.0 ? 0.0 : v);
    k += std::string(";") + name + "=" + buf;
  };
  const auto integer = [&k](const char* name, long long v) { k += std::string(";") + name + "=" + std::to_string(v); };
  const v1::Material& m = spec.material();
  real("material.contact_modulus_pa", m.contact_modulus_pa());
  real("material.stiffness_ratio", m.stiffness_ratio());
  real("material.friction_deg", m.friction_deg());
  real("material.density_kg_per_m3", m.density_kg_per_m3());
  real("material.local_damping", m.local_damping());
  const v1::SampleSpec& sa = spec.sample();
  integer("sample.spheres_per_element", sa.spheres_per_element());
  real("sample.angularity", sa.angularity());
  integer("sample.elements", sa.elements());
  real("sample.rmax_over_rmin", sa.rmax_over_rmin());
  real("sample.box_volume_m3", sa.box_volume_m3());
  k += ";sample.seed=" + std::to_string(sa.seed());
  const v1::RefdParams& r = spec.refd();
  real("refd.sigma0_pa", r.sigma0_pa());
  real("refd.growth_rate", r.growth_rate());
  if (r.growth_inertial_number() != 0.0) real("refd.growth_inertial_number", r.growth_inertial_number());
  if (r.has_damping()) real("refd.damping", r.damping());
  if (r.has_frictionless_damping()) real("refd.frictionless_damping", r.frictionless_damping());
  if (r.max_stiffness_ratio() != 0.0) real("refd.max_stiffness_ratio", r.max_stiffness_ratio());
  if (r.fire_time_step_factor() != 0.0) real("refd.fire_time_step_factor", r.fire_time_step_factor());
  real("refd.unbalanced_max", r.unbalanced_max());
  real("refd.stress_tolerance", r.stress_tolerance());
  integer("refd.friction_steps", r.friction_steps());
  integer("refd.max_steps", r.max_steps());
  return k;
}

std::string prepared_key_version_1(const v1::JobSpec& spec) {
  char rd[40];
  std::snprintf(rd, sizeof rd, "%.17g", spec.rd());
  return bounds_key_version_1(spec) + ";prepared_key_version=1;rd=" + rd;
}

// Migration 5 -> 6: the cache keys are written from core's one list of result inputs. A file of
// schema 5 (keys of version 1) finds every cached result again: cached bounds, a stored prepared
// sample, and an unfinished porosity-bounds job that a new job waits on instead of starting another.
TEST_F(StoreTest, SchemaFiveMigratesToSixWithEveryCacheKeyRewritten) {
  std::int64_t prep = 0, running_bounds = 0;
  {
    Store& s = open();
    const v1::Job a = s.submit(triaxial_spec(0.5, 100e3));
    prep = a.depends_on();
    auto gb = s.lease("w");
    ASSERT_TRUE(gb);
    s.complete(complete_of(*gb));
    auto gp = s.lease("w");
    ASSERT_TRUE(gp);
    finish_preparation(s, *gp, "prepared-state");
    running_bounds = s.submit(bounds_spec(7)).id();  // another seed, left unfinished
    ASSERT_TRUE(s.lease("w"));                      // the triaxial job a
  }
  store.reset();
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(dir.file("jobs.db").c_str(), &db), SQLITE_OK);
  const auto exec = [db](const std::string& sql) {
    char* err = nullptr;
    const int rc = sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &err);
    EXPECT_EQ(rc, SQLITE_OK) << sql << ": " << (err ? err : "");
    sqlite3_free(err);
  };
  const std::string k1 = bounds_key_version_1(triaxial_spec(0.5, 100e3));
  const std::string p1 = prepared_key_version_1(triaxial_spec(0.5, 100e3));
  ASSERT_NE(k1, bounds_key(triaxial_spec(0.5, 100e3)));
  exec("UPDATE bounds_cache SET key = '" + k1 + "'");
  exec("UPDATE prepared_samples SET key = '" + p1 + "'");
  exec("UPDATE jobs SET bounds_key = '" + bounds_key_version_1(bounds_spec(7)) + "' WHERE id = " +
       std::to_string(running_bounds));
  exec("UPDATE jobs SET bounds_key = '" + p1 + "' WHERE kind = " + std::to_string(v1::JOB_KIND_PREPARATION));
  exec("DROP TABLE campaign_early_stops; DROP TABLE campaign_replicates; ALTER TABLE jobs DROP COLUMN server_made; ALTER TABLE jobs DROP COLUMN cancel_reason; PRAGMA user_version = 5");
  sqlite3_close(db);

  Store& s = open();
  EXPECT_EQ(s.schema_version(), Store::kSchemaVersion);  // 6, then 7, 8
  const std::int64_t jobs = s.job_count();
  const v1::Job b = s.submit(triaxial_spec(0.5, 200e3));  // the prepared sample, found under its new key
  EXPECT_EQ(b.state(), v1::JOB_STATE_QUEUED);
  EXPECT_EQ(b.spec().prepared_sample_job(), prep);
  const v1::Job c = s.submit(triaxial_spec(0.7, 100e3));  // the cached bounds: only a preparation job is new
  EXPECT_EQ(s.get_job(c.depends_on()).spec().kind(), v1::JOB_KIND_PREPARATION);
  EXPECT_EQ(s.get_job(c.depends_on()).state(), v1::JOB_STATE_QUEUED);
  const v1::Job d = s.submit(triaxial_spec(0.5, 100e3, 7));  // waits on the unfinished bounds job
  EXPECT_EQ(s.get_job(d.depends_on()).depends_on(), running_bounds);
  EXPECT_EQ(s.job_count(), jobs + 5);  // b, c and its preparation, d and its preparation: no bounds job
}

// --- Leases and reports ----------------------------------------------------------------------------

TEST_F(StoreTest, LeasesLowestIdFirstAndCountsAttempts) {
  Store& s = open(1000);
  for (int i = 0; i < 3; ++i) s.submit(with_given_bounds(triaxial_spec(0.1 * (i + 1))));
  const std::int64_t t0 = 1'000'000;
  std::vector<LeaseGrant> grants;
  for (int i = 0; i < 3; ++i) {
    auto g = s.lease("w" + std::to_string(i), t0);
    ASSERT_TRUE(g);
    EXPECT_EQ(g->job.id(), i + 1);
    EXPECT_EQ(g->job.attempt(), 1);
    EXPECT_EQ(g->job.state(), v1::JOB_STATE_RUNNING);
    EXPECT_EQ(g->job.start_time_ms(), t0);
    EXPECT_EQ(g->deadline_ms, t0 + 1000);
    EXPECT_EQ(g->lease_id.size(), 32u);
    grants.push_back(*g);
  }
  EXPECT_NE(grants[0].lease_id, grants[1].lease_id);
  EXPECT_FALSE(s.lease("w", t0));

  // A heartbeat keeps job 2 alive; 1 and 3 expire.
  EXPECT_EQ(s.report(report_of(grants[1], {}), t0 + 800).deadline_ms, t0 + 1800);
  EXPECT_TRUE(s.expire_leases(t0 + 999).empty());
  EXPECT_EQ(s.expire_leases(t0 + 1500), (std::vector<std::int64_t>{1, 3}));
  EXPECT_EQ(s.get_job(1).state(), v1::JOB_STATE_QUEUED);
  EXPECT_EQ(s.get_job(2).state(), v1::JOB_STATE_RUNNING);

  auto again = s.lease("w9", t0 + 2000);
  ASSERT_TRUE(again);
  EXPECT_EQ(again->job.id(), 1);
  EXPECT_EQ(again->job.attempt(), 2);
  EXPECT_EQ(again->job.start_time_ms(), t0);  // the first start
  EXPECT_EQ(again->job.worker(), "w9");
  EXPECT_NE(again->lease_id, grants[0].lease_id);
  // The old lease is dead.
  EXPECT_EQ(request_error_code([&] { s.report(report_of(grants[0], {1})); }), Code::FailedPrecondition);
  EXPECT_EQ(request_error_code([&] { s.complete(complete_of(grants[0])); }), Code::FailedPrecondition);
  EXPECT_EQ(request_error_code([&] { s.report(report_of(grants[2], {})); }), Code::FailedPrecondition);
  EXPECT_NE(request_error_message([&] { s.report(report_of(grants[0], {})); }).find("is not current for job 1"),
            std::string::npos);
  auto third = s.lease("w9", t0 + 2000);
  ASSERT_TRUE(third);
  EXPECT_EQ(third->job.id(), 3);
  EXPECT_EQ(third->job.attempt(), 2);
}

TEST_F(StoreTest, DuplicateSamplesAreANoOpAndAGapIsRefused) {
  Store& s = open();
  s.submit(with_given_bounds(triaxial_spec()));
  auto g = s.lease("w");
  ASSERT_TRUE(g);
  s.report(report_of(*g, {1, 2, 3}));
  v1::ReportRequest dup = report_of(*g, {2, 3, 4});
  dup.mutable_samples(0)->set_eps1(99.0);  // ignored: the stored sample stays
  s.report(dup);
  std::vector<v1::Sample> stored = s.samples_after(g->job.id(), 0);
  ASSERT_EQ(stored.size(), 4u);
  for (int i = 0; i < 4; ++i) EXPECT_EQ(stored[static_cast<std::size_t>(i)].seq(), i + 1);
  EXPECT_EQ(stored[1].eps1(), sample(2).eps1());

  // A gap: refused as a whole (5 is not stored either).
  EXPECT_EQ(request_error_code([&] { s.report(report_of(*g, {5, 7})); }), Code::FailedPrecondition);
  EXPECT_EQ(s.get_job(g->job.id()).sample_count(), 4);

  // A re-run after expiry re-sends from 1: the duplicates are ignored, new ones appended.
  s.expire_leases(unix_ms() + 60'000'000);
  auto g2 = s.lease("w2");
  ASSERT_TRUE(g2);
  s.report(report_of(*g2, {1, 2}));
  s.report(report_of(*g2, {3, 4, 5}));
  EXPECT_EQ(s.get_job(g2->job.id()).sample_count(), 5);

  v1::ReportRequest p = report_of(*g2, {});
  p.mutable_progress()->set_stage("triaxial");
  p.mutable_progress()->set_fraction(0.25);
  s.report(p);
  EXPECT_EQ(s.get_job(g2->job.id()).progress().fraction(), 0.25);

  s.complete(complete_of(*g2));
  s.complete(complete_of(*g2));  // repeated: a no-op
  const JobResults r = s.results(g2->job.id());
  EXPECT_EQ(r.job.state(), v1::JOB_STATE_SUCCEEDED);
  EXPECT_EQ(r.result_json, "{\"ok\": true}");
  ASSERT_EQ(r.samples.size(), 5u);
  EXPECT_EQ(r.samples[4].seq(), 5);
  EXPECT_EQ(request_error_code([&] { s.report(report_of(*g2, {6})); }), Code::FailedPrecondition);
  EXPECT_EQ(request_error_code([&] { s.results(12345); }), Code::NotFound);
}

// --- Cancel ------------------------------------------------------------------------------------------

TEST_F(StoreTest, CancelQueuedRunningAndFinishedJobs) {
  Store& s = open();
  const v1::Job q = s.submit(with_given_bounds(triaxial_spec()));
  const v1::Job r = s.submit(with_given_bounds(triaxial_spec()));
  const v1::Job f = s.submit(with_given_bounds(triaxial_spec()));

  const v1::Job qc = s.cancel(q.id());
  EXPECT_EQ(qc.state(), v1::JOB_STATE_CANCELLED);
  EXPECT_EQ(qc.error(), "cancelled by user");

  auto gr = s.lease("w");
  ASSERT_TRUE(gr);
  ASSERT_EQ(gr->job.id(), r.id());
  EXPECT_FALSE(s.report(report_of(*gr, {1})).cancel);
  const v1::Job rc = s.cancel(r.id());
  EXPECT_EQ(rc.state(), v1::JOB_STATE_RUNNING);
  EXPECT_TRUE(rc.cancel_requested());
  EXPECT_TRUE(s.report(report_of(*gr, {2})).cancel);
  s.fail(fail_of(*gr, "stopped on request", true));
  const v1::Job rd = s.get_job(r.id());
  EXPECT_EQ(rd.state(), v1::JOB_STATE_CANCELLED);
  EXPECT_EQ(rd.error(), "cancelled by user");
  EXPECT_EQ(rd.sample_count(), 2);
  s.fail(fail_of(*gr, "stopped on request", true));  // repeated: a no-op

  auto gf = s.lease("w");
  ASSERT_TRUE(gf);
  s.complete(complete_of(*gf));
  EXPECT_EQ(request_error_message([&] { s.cancel(f.id()); }), "job 3 has already succeeded");
  EXPECT_EQ(request_error_code([&] { s.cancel(q.id()); }), Code::FailedPrecondition);
  EXPECT_EQ(request_error_code([&] { s.cancel(42); }), Code::NotFound);
  EXPECT_EQ(request_error_message([&] { s.get_job(42); }), "job 42 not found");
}

TEST_F(StoreTest, ExpiredLeaseOfACancelledJobCancelsIt) {
  Store& s = open(50);
  s.submit(with_given_bounds(triaxial_spec()));
  auto g = s.lease("w", 1000);
  ASSERT_TRUE(g);
  s.cancel(g->job.id());
  EXPECT_EQ(s.expire_leases(2000), std::vector<std::int64_t>{g->job.id()});
  EXPECT_EQ(s.get_job(g->job.id()).state(), v1::JOB_STATE_CANCELLED);
  EXPECT_FALSE(s.lease("w"));
}

// --- Listing -----------------------------------------------------------------------------------------

// Issue 22: newest first (descending id), its page token going on to older jobs, with the filters;
// the default order stays ascending. The view (ListJobs, the dashboard's /api/jobs) passes it on.
TEST_F(StoreTest, ListJobsNewestFirstPagesDownwardsWithTheFilters) {
  Store& s = open();
  for (int i = 0; i < 5; ++i) s.submit(with_given_bounds(triaxial_spec()), i % 2 ? "odd" : "");
  std::vector<std::int64_t> seen;
  std::string token;
  int pages = 0;
  do {
    JobPage p = s.list_jobs({}, 2, token, true);
    EXPECT_LE(p.jobs.size(), 2u);
    for (const v1::Job& j : p.jobs) seen.push_back(j.id());
    token = p.next_page_token;
    ++pages;
  } while (!token.empty());
  EXPECT_EQ(seen, (std::vector<std::int64_t>{5, 4, 3, 2, 1}));
  EXPECT_EQ(pages, 3);
  const JobPage odd = s.list_jobs({v1::JOB_STATE_UNSPECIFIED, v1::JOB_KIND_UNSPECIFIED, "odd"}, 0, {}, true);
  ASSERT_EQ(odd.jobs.size(), 2u);
  EXPECT_EQ(odd.jobs[0].id(), 4);
  EXPECT_EQ(odd.jobs[1].id(), 2);
  EXPECT_EQ(s.list_jobs({}, 1, {}, false).jobs.at(0).id(), 1);  // the default order: oldest first
  EXPECT_EQ(request_error_code([&] { s.list_jobs({}, 10, "abc", true); }), Code::InvalidArgument);

  v1::ListJobsRequest request;
  request.set_newest_first(true);
  request.set_page_size(3);
  const v1::ListJobsResponse view = list_jobs_view(s, request);
  ASSERT_EQ(view.jobs_size(), 3);
  EXPECT_EQ(view.jobs(0).id(), 5);
  EXPECT_EQ(view.jobs(2).id(), 3);
  EXPECT_EQ(view.next_page_token(), "3");
  request.set_page_token(view.next_page_token());
  const v1::ListJobsResponse older = list_jobs_view(s, request);
  ASSERT_EQ(older.jobs_size(), 2);
  EXPECT_EQ(older.jobs(0).id(), 2);
  EXPECT_TRUE(older.next_page_token().empty());
}

TEST_F(StoreTest, ListJobsPagesAndFilters) {
  Store& s = open();
  for (int i = 0; i < 5; ++i) s.submit(with_given_bounds(triaxial_spec()), i % 2 ? "odd" : "");
  s.submit(bounds_spec());
  s.cancel(2);

  std::vector<std::int64_t> seen;
  std::string token;
  int pages = 0;
  do {
    JobPage p = s.list_jobs({}, 2, token);
    EXPECT_LE(p.jobs.size(), 2u);
    for (const v1::Job& j : p.jobs) seen.push_back(j.id());
    token = p.next_page_token;
    ++pages;
  } while (!token.empty());
  EXPECT_EQ(seen, (std::vector<std::int64_t>{1, 2, 3, 4, 5, 6}));
  EXPECT_EQ(pages, 3);

  EXPECT_EQ(s.list_jobs({}).jobs.size(), 6u);
  EXPECT_EQ(s.list_jobs({v1::JOB_STATE_CANCELLED, v1::JOB_KIND_UNSPECIFIED, ""}).jobs.size(), 1u);
  EXPECT_EQ(s.list_jobs({v1::JOB_STATE_UNSPECIFIED, v1::JOB_KIND_POROSITY_BOUNDS, ""}).jobs.size(), 1u);
  const JobPage odd = s.list_jobs({v1::JOB_STATE_UNSPECIFIED, v1::JOB_KIND_UNSPECIFIED, "odd"});
  ASSERT_EQ(odd.jobs.size(), 2u);
  EXPECT_EQ(odd.jobs[0].id(), 2);
  EXPECT_EQ(odd.jobs[0].name(), "jobs/2");
  EXPECT_TRUE(odd.next_page_token.empty());

  EXPECT_EQ(request_error_code([&] { s.list_jobs({}, 1001); }), Code::InvalidArgument);
  EXPECT_EQ(request_error_code([&] { s.list_jobs({}, -1); }), Code::InvalidArgument);
  EXPECT_EQ(request_error_code([&] { s.list_jobs({}, 10, "abc"); }), Code::InvalidArgument);
  EXPECT_EQ(request_error_code([&] { s.list_jobs({}, 10, "-3"); }), Code::InvalidArgument);
  EXPECT_EQ(s.list_jobs({}, 1000).jobs.size(), 6u);

  // Issue 23: an unknown state or kind is refused (it would match nothing), and a huge or hostile
  // page token is echoed bounded, without its control characters.
  EXPECT_EQ(request_error_message([&] { s.list_jobs({static_cast<v1::JobState>(99), v1::JOB_KIND_UNSPECIFIED, ""}); }),
            "state = 99: allowed 0 (every state) or a JobState");
  EXPECT_EQ(request_error_message([&] { s.list_jobs({v1::JOB_STATE_UNSPECIFIED, static_cast<v1::JobKind>(99), ""}); }),
            "kind = 99: allowed 0 (every kind) or a JobKind");
  const std::string token_7k = "\x1b[31m" + std::string(7000, 'a');
  const std::string refused = request_error_message([&] { s.list_jobs({}, 10, token_7k); });
  EXPECT_LT(refused.size(), 160u) << refused;
  EXPECT_NE(refused.find("page_token = \"?[31maaa"), std::string::npos) << refused;
  EXPECT_NE(refused.find("\"... (7005 bytes): not a token from ListJobs"), std::string::npos) << refused;
  EXPECT_EQ(refused.find('\x1b'), std::string::npos);
}

// --- Services ----------------------------------------------------------------------------------------

TEST_F(StoreTest, WatchSendsEverySampleOnceThenTheFinalJob) {
  Store& s = open();
  JobService jobs(s, hub);
  WorkerService workers(s, hub);
  const v1::Job job = s.submit(with_given_bounds(triaxial_spec()));
  auto g = s.lease("w");
  ASSERT_TRUE(g);
  s.report(report_of(*g, {1, 2}));

  std::vector<v1::WatchJobResponse> events;
  std::atomic<int> samples_seen{0};
  std::thread watcher([&] {
    v1::WatchJobRequest req;
    req.set_id(job.id());
    const grpc::Status st = jobs.watch(
        req,
        [&](const v1::WatchJobResponse& e) {
          events.push_back(e);
          if (e.has_sample()) ++samples_seen;
          return true;
        },
        [] { return false; });
    EXPECT_TRUE(st.ok()) << st.error_message();
  });
  // The worker streams more, in several reports, then completes.
  for (std::int64_t seq = 3; seq <= 40; seq += 2) {
    v1::ReportResponse resp;
    ASSERT_TRUE(workers.report(report_of(*g, {seq, seq + 1}), resp).ok());
  }
  v1::CompleteResponse cr;
  grpc::ServerContext ctx;
  const v1::CompleteRequest complete = complete_of(*g);
  ASSERT_TRUE(workers.Complete(&ctx, &complete, &cr).ok());
  watcher.join();

  ASSERT_GE(events.size(), 2u);
  ASSERT_TRUE(events.front().has_job());
  ASSERT_TRUE(events.back().has_job());
  EXPECT_EQ(events.back().job().state(), v1::JOB_STATE_SUCCEEDED);
  std::vector<std::int64_t> seqs;
  for (const auto& e : events)
    if (e.has_sample()) seqs.push_back(e.sample().seq());
  ASSERT_EQ(seqs.size(), 40u);
  for (std::size_t i = 0; i < seqs.size(); ++i) EXPECT_EQ(seqs[i], static_cast<std::int64_t>(i + 1));

  // Re-attaching after seq 35 replays 36..40 and the final job.
  std::vector<v1::WatchJobResponse> again;
  v1::WatchJobRequest req;
  req.set_id(job.id());
  req.set_after_seq(35);
  ASSERT_TRUE(jobs.watch(req, [&](const v1::WatchJobResponse& e) { again.push_back(e); return true; },
                         [] { return false; }).ok());
  ASSERT_EQ(again.size(), 7u);
  EXPECT_EQ(again[1].sample().seq(), 36);
  EXPECT_EQ(again[5].sample().seq(), 40);

  req.set_id(999);
  EXPECT_EQ(jobs.watch(req, [](const v1::WatchJobResponse&) { return true; }, [] { return false; }).error_code(),
            grpc::StatusCode::NOT_FOUND);
}

TEST_F(StoreTest, WatchEndsWhenTheClientGoesAway) {
  Store& s = open();
  JobService jobs(s, hub);
  const v1::Job job = s.submit(with_given_bounds(triaxial_spec()));
  v1::WatchJobRequest req;
  req.set_id(job.id());
  int writes = 0;
  const grpc::Status st = jobs.watch(req, [&](const v1::WatchJobResponse&) { return ++writes < 2; },
                                     [&] { return writes >= 1; });
  EXPECT_EQ(st.error_code(), grpc::StatusCode::CANCELLED);
}

TEST_F(StoreTest, LeaseLongPollWakesOnSubmit) {
  Store& s = open();
  WorkerService workers(s, hub);
  v1::LeaseRequest req;
  req.set_worker("w");
  req.set_wait_ms(0);
  v1::LeaseResponse empty;
  ASSERT_TRUE(workers.lease(req, empty, [] { return false; }).ok());
  EXPECT_FALSE(empty.has_job());

  req.set_wait_ms(30000);
  v1::LeaseResponse resp;
  std::thread submitter([&] { s.submit(with_given_bounds(triaxial_spec())); });
  ASSERT_TRUE(workers.lease(req, resp, [] { return false; }).ok());
  submitter.join();
  ASSERT_TRUE(resp.has_job());
  EXPECT_EQ(resp.job().state(), v1::JOB_STATE_RUNNING);
  EXPECT_FALSE(resp.lease_id().empty());
  EXPECT_GT(resp.deadline_ms(), 0);

  req.set_worker("");
  v1::LeaseResponse bad;
  EXPECT_EQ(workers.lease(req, bad, [] { return false; }).error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  // A worker's name reaches the log, `demctl jobs` and the dashboard (issue 23): 10 kB, an ESC or a
  // newline is refused, naming its size only.
  for (const std::string& name : {std::string(10'000, 'w'), std::string("w\x1b[2J"), std::string("w1\nforged")}) {
    req.set_worker(name);
    const grpc::Status st = workers.lease(req, bad, [] { return false; });
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_EQ(st.error_message().rfind("worker = " + std::to_string(name.size()) + " bytes", 0), 0u) << st.error_message();
    EXPECT_LT(st.error_message().size(), 160u);
  }
}

TEST_F(StoreTest, ReaperRequeuesExpiredLeases) {
  Store& s = open(1);  // 1 ms leases
  s.submit(with_given_bounds(triaxial_spec()));
  auto g = s.lease("w");
  ASSERT_TRUE(g);
  const std::uint64_t seen = hub.queue_version();
  LeaseReaper reaper(s, std::chrono::milliseconds(5));
  // The reaper's requeue wakes the queue; wait for it (the deadline only bounds a broken test).
  const auto give_up = SampleHub::Clock::now() + std::chrono::seconds(60);
  while (s.get_job(g->job.id()).state() != v1::JOB_STATE_QUEUED && SampleHub::Clock::now() < give_up)
    hub.wait_queue(seen, give_up);
  reaper.stop();
  EXPECT_EQ(s.get_job(g->job.id()).state(), v1::JOB_STATE_QUEUED);
  EXPECT_NE(std::find(log.begin(), log.end(), "lease of job 1 expired (1 time)"), log.end());
}

TEST_F(StoreTest, ServiceStatusCodes) {
  Store& s = open();
  JobService jobs(s, hub);
  grpc::ServerContext ctx;
  v1::GetJobRequest get;
  get.set_id(7);
  v1::Job out;
  const grpc::Status st = jobs.GetJob(&ctx, &get, &out);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_EQ(st.error_message(), "job 7 not found");
  v1::ListJobsRequest list;
  list.set_page_size(5000);
  v1::ListJobsResponse lr;
  EXPECT_EQ(jobs.ListJobs(&ctx, &list, &lr).error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  v1::CancelJobRequest cancel;
  cancel.set_id(7);
  EXPECT_EQ(jobs.CancelJob(&ctx, &cancel, &out).error_code(), grpc::StatusCode::NOT_FOUND);
}

// --- Checkpoints, hand-back, expiry limit, quotas (issue 6) -------------------------------------

v1::Checkpoint checkpoint_meta(std::int64_t samples, std::int64_t step = 1000) {
  v1::Checkpoint c;
  c.set_stage("4/4 triaxial");
  c.set_step(step);
  c.set_samples(samples);
  return c;
}

TEST_F(StoreTest, CheckpointsAreStoredForTheCurrentLeaseOnlyAfterTheirSamples) {
  Store& s = open();
  s.submit(with_given_bounds(triaxial_spec()));
  auto g = s.lease("w", 1000);
  ASSERT_TRUE(g);
  const std::int64_t id = g->job.id();
  EXPECT_FALSE(s.checkpoint(id, g->lease_id));
  // Counting samples the server does not hold: refused, nothing stored.
  EXPECT_NE(request_error_message([&] { s.put_checkpoint(id, g->lease_id, checkpoint_meta(2), "blob", 1100); })
                .find("report the samples first"),
            std::string::npos);
  EXPECT_FALSE(s.checkpoint(id, g->lease_id));
  s.report(report_of(*g, {1, 2}), 1200);
  EXPECT_EQ(s.put_checkpoint(id, g->lease_id, checkpoint_meta(2), "first", 1300), 1300 + 30000);  // extends the lease
  EXPECT_EQ(s.put_checkpoint(id, g->lease_id, checkpoint_meta(2, 2000), "second", 1400), 1400 + 30000);
  auto c = s.checkpoint(id, g->lease_id);
  ASSERT_TRUE(c);
  EXPECT_EQ(c->data, "second");
  EXPECT_EQ(c->meta.step(), 2000);
  EXPECT_EQ(c->meta.samples(), 2);
  EXPECT_EQ(c->meta.size_bytes(), 6);
  EXPECT_EQ(c->meta.attempt(), 1);
  EXPECT_EQ(s.get_job(id).checkpoint().step(), 2000);  // listed with the job, without the data
  EXPECT_EQ(request_error_code([&] { s.put_checkpoint(id, g->lease_id, checkpoint_meta(2), "", 1500); }),
            Code::InvalidArgument);
  EXPECT_EQ(request_error_code([&] { s.put_checkpoint(id, "stale", checkpoint_meta(2), "x", 1500); }),
            Code::FailedPrecondition);

  // The next lease (after an expiry) gets it; the old lease may neither read nor write it.
  EXPECT_EQ(s.expire_leases(1400 + 30001), (std::vector<std::int64_t>{id}));
  auto again = s.lease("w2", 40000);
  ASSERT_TRUE(again);
  ASSERT_TRUE(again->job.has_checkpoint());
  EXPECT_EQ(again->job.checkpoint().samples(), 2);
  EXPECT_EQ(request_error_code([&] { s.checkpoint(id, g->lease_id); }), Code::FailedPrecondition);
  EXPECT_EQ(s.checkpoint(id, again->lease_id)->data, "second");
  // A finished job keeps no checkpoint.
  s.complete(complete_of(*again), 41000);
  EXPECT_FALSE(s.get_job(id).has_checkpoint());

  // It survives a reopen (a server restart) while the job runs.
  s.submit(with_given_bounds(triaxial_spec()));
  auto h = s.lease("w", 50000);
  ASSERT_TRUE(h);
  s.report(report_of(*h, {1}), 50001);
  s.put_checkpoint(h->job.id(), h->lease_id, checkpoint_meta(1), std::string(3 << 20, 'c'), 50002);
  Store& reopened = open();
  auto kept = reopened.checkpoint(h->job.id(), h->lease_id);
  ASSERT_TRUE(kept);
  EXPECT_EQ(kept->data.size(), 3u << 20);
}

TEST_F(StoreTest, ReleaseQueuesTheJobAgainAtOnceWithItsCheckpoint) {
  Store& s = open();
  s.submit(with_given_bounds(triaxial_spec()));
  auto g = s.lease("w", 1000);
  ASSERT_TRUE(g);
  s.report(report_of(*g, {1}), 1001);
  s.put_checkpoint(g->job.id(), g->lease_id, checkpoint_meta(1), "blob", 1002);
  v1::ReleaseJobRequest r;
  r.set_lease_id(g->lease_id);
  r.set_job_id(g->job.id());
  r.set_reason("worker stopped");
  s.release(r, 1003);
  const v1::Job j = s.get_job(g->job.id());
  EXPECT_EQ(j.state(), v1::JOB_STATE_QUEUED);
  EXPECT_TRUE(j.has_checkpoint());
  s.release(r, 1004);  // repeated: a no-op
  EXPECT_EQ(request_error_code([&] { s.report(report_of(*g, {})); }), Code::FailedPrecondition);
  auto again = s.lease("w2", 1005);
  ASSERT_TRUE(again);
  EXPECT_EQ(again->job.attempt(), 2);
  // Releasing a job whose cancel was requested cancels it.
  s.cancel(again->job.id(), {}, 1006);
  r.set_lease_id(again->lease_id);
  s.release(r, 1007);
  EXPECT_EQ(s.get_job(again->job.id()).state(), v1::JOB_STATE_CANCELLED);
}

TEST_F(StoreTest, AJobWhoseLeaseExpiresTooOftenFails) {
  StoreOptions o = options(1000);
  o.max_lease_expiries = 3;
  store = std::make_unique<Store>(dir.file("jobs.db"), o);
  Store& s = *store;
  s.submit(with_given_bounds(triaxial_spec()));
  std::int64_t t = 1'000'000;
  for (int i = 1; i <= 3; ++i) {
    auto g = s.lease("w" + std::to_string(i), t);
    ASSERT_TRUE(g) << i;
    t += 2000;
    EXPECT_EQ(s.expire_leases(t).size(), 1u);
  }
  const v1::Job j = s.get_job(1);
  EXPECT_EQ(j.state(), v1::JOB_STATE_FAILED);
  EXPECT_NE(j.error().find("lease expired 3 times"), std::string::npos) << j.error();
  EXPECT_FALSE(s.lease("w", t));
}

// Owners (issue 23): a submit token cancels only its own jobs, adds only to its own sweeps, and may
// not cancel a job that another token's jobs wait on; an admin (acts_on_all) may; a refusal writes
// nothing.
TEST_F(StoreTest, ASubmitTokenCancelsAndAddsToOnlyWhatItOwns) {
  Store& s = open();
  const Caller alice = Caller::owner_only("alice"), bob = Caller::owner_only("bob"), root{"root", true};
  const v1::Job a = s.submit(with_given_bounds(triaxial_spec()), "alices", alice);
  const v1::Job b = s.submit(with_given_bounds(triaxial_spec()), "", bob);
  EXPECT_EQ(request_error_message([&] { s.cancel(a.id(), bob); }),
            "job 1 belongs to token 'alice': token 'bob' may act only on what it owns (an admin token acts on "
            "everything)");
  EXPECT_EQ(request_error_message([&] { s.submit(with_given_bounds(triaxial_spec()), "alices", bob); }),
            "sweep \"alices\" belongs to token 'alice': token 'bob' may act only on what it owns (an admin token "
            "acts on everything)");
  EXPECT_EQ(request_error_code([&] { s.cancel(a.id(), bob); }), Code::PermissionDenied);
  EXPECT_EQ(s.job_count(), 2);
  EXPECT_EQ(s.get_job(a.id()).state(), v1::JOB_STATE_QUEUED);
  EXPECT_EQ(s.submit(with_given_bounds(triaxial_spec()), "alices", alice).sweep(), "alices");  // her own sweep
  EXPECT_EQ(s.submit(with_given_bounds(triaxial_spec()), "alices", root).owner(), "root");     // admin: any sweep
  EXPECT_EQ(s.cancel(b.id(), root).state(), v1::JOB_STATE_CANCELLED);
  EXPECT_EQ(s.cancel(a.id(), alice).state(), v1::JOB_STATE_CANCELLED);

  // A shared dependency: alice's job made the preparation job, bob's (same sample) waits on it too.
  const v1::Job c = s.submit(triaxial_spec(0.5, 100e3), "", alice);
  const v1::Job d = s.submit(triaxial_spec(0.5, 200e3), "", bob);
  ASSERT_NE(c.depends_on(), 0);
  ASSERT_EQ(d.depends_on(), c.depends_on());
  const std::int64_t shared = c.depends_on();
  EXPECT_EQ(s.get_job(shared).owner(), "alice");
  const std::string why = request_error_message([&] { s.cancel(shared, alice); });
  EXPECT_NE(why.find("job " + std::to_string(shared) + " is shared: 1 waiting job(s) of other tokens depend on it"),
            std::string::npos)
      << why;
  EXPECT_EQ(s.get_job(d.id()).state(), v1::JOB_STATE_WAITING);
  // Once bob's job no longer waits on it, it is alice's alone to cancel; her waiting job ends with it.
  s.cancel(d.id(), bob);
  EXPECT_NE(s.cancel(shared, alice).state(), v1::JOB_STATE_QUEUED);
  EXPECT_TRUE(is_terminal(s.get_job(c.id()).state()));
}

TEST_F(StoreTest, QuotasPerOwnerAndPerSweepRefuseWithoutWriting) {
  StoreOptions o = options();
  o.limits.max_unfinished_per_owner = 2;
  o.limits.max_sweep_jobs = 3;
  o.limits.max_elements = 9000;
  store = std::make_unique<Store>(dir.file("jobs.db"), o);
  Store& s = *store;
  s.submit(with_given_bounds(triaxial_spec()), "", Caller::owner_only("alice"));
  s.submit(with_given_bounds(triaxial_spec()), "", Caller::owner_only("alice"));
  const std::string why = request_error_message([&] { s.submit(with_given_bounds(triaxial_spec()), "", Caller::owner_only("alice")); });
  EXPECT_NE(why.find("token alice"), std::string::npos) << why;
  EXPECT_NE(why.find("allowed at most 2"), std::string::npos) << why;
  EXPECT_EQ(request_error_code([&] { s.submit(with_given_bounds(triaxial_spec()), "", Caller::owner_only("alice")); }),
            Code::ResourceExhausted);
  EXPECT_EQ(s.job_count(), 2);
  s.submit(with_given_bounds(triaxial_spec()), "", Caller::owner_only("bob"));  // another token's quota
  EXPECT_EQ(s.get_job(3).owner(), "bob");
  // A finished job no longer counts.
  auto g = s.lease("w", 1000);
  ASSERT_TRUE(g);
  s.complete(complete_of(*g), 1001);
  s.submit(with_given_bounds(triaxial_spec()), "", Caller::owner_only("alice"));
  EXPECT_EQ(s.job_count(), 4);

  // Admins (one sweep, several owners): the sweep limit counts every owner's jobs.
  for (int i = 0; i < 3; ++i) s.submit(with_given_bounds(triaxial_spec()), "grid", Caller{"carol" + std::to_string(i), true});
  EXPECT_EQ(request_error_code([&] { s.submit(with_given_bounds(triaxial_spec()), "grid", (Caller{"dave", true})); }),
            Code::ResourceExhausted);
  EXPECT_EQ(s.job_count(), 7);

  v1::JobSpec big = with_given_bounds(triaxial_spec());
  big.mutable_sample()->set_elements(9001);
  const std::string too_big = request_error_message([&] { s.submit(big, "", Caller::owner_only("erin")); });
  EXPECT_NE(too_big.find("sample.elements = 9001"), std::string::npos) << too_big;
  EXPECT_EQ(s.job_count(), 7);
}

}  // namespace
}  // namespace dem::server

namespace dem::server {
namespace {

// --- Snapshots (schema 4) ------------------------------------------------------------------------

v1::Snapshot snapshot_of(std::int64_t id, int index, double target, const std::string& text = "<VTKFile/>") {
  v1::Snapshot s;
  s.set_job_id(id);
  s.set_index(index);
  s.set_eps1_target(target);
  s.set_eps1(target + 1e-5);
  s.set_step(100 * index);
  s.set_time_s(0.5 * index);
  s.set_particles_vtp(text);
  s.set_walls_vtp("<walls/>");
  return s;
}

TEST_F(StoreTest, SnapshotsAreStoredOncePerIndexForTheCurrentLease) {
  Store& s = open();
  v1::JobSpec spec = with_given_bounds(triaxial_spec());
  spec.mutable_triaxial()->add_snapshot_strains(0.0);
  spec.mutable_triaxial()->add_snapshot_strains(0.01);
  const std::int64_t id = s.submit(spec).id();
  auto g = s.lease("w", 1000);
  ASSERT_TRUE(g);
  EXPECT_TRUE(s.snapshot_indexes(id).empty());
  EXPECT_TRUE(s.put_snapshot(g->lease_id, snapshot_of(id, 1, 0.01, "first"), 1100));
  EXPECT_FALSE(s.put_snapshot(g->lease_id, snapshot_of(id, 1, 0.01, "again"), 1200)) << "idempotent";
  EXPECT_TRUE(s.put_snapshot(g->lease_id, snapshot_of(id, 0, 0.0), 1300));
  EXPECT_EQ(s.get_job(id).state(), v1::JOB_STATE_RUNNING);
  EXPECT_EQ(s.snapshot_indexes(id), (std::vector<int>{0, 1}));
  const auto one = s.snapshot(id, 1);
  ASSERT_TRUE(one);
  EXPECT_EQ(one->particles_vtp(), "first");  // the first one is kept
  EXPECT_EQ(one->walls_vtp(), "<walls/>");
  EXPECT_EQ(one->eps1(), 0.01 + 1e-5);
  EXPECT_EQ(one->step(), 100);
  EXPECT_EQ(one->time_s(), 0.5);
  EXPECT_FALSE(s.snapshot(id, 7));
  // Not the spec's index or strain, empty texts, a stale lease: refused, nothing stored.
  EXPECT_NE(request_error_message([&] { s.put_snapshot(g->lease_id, snapshot_of(id, 2, 0.02), 1400); })
                .find("snapshot.index = 2: allowed 0..1"),
            std::string::npos);
  EXPECT_NE(request_error_message([&] { s.put_snapshot(g->lease_id, snapshot_of(id, 1, 0.02), 1400); })
                .find("snapshot.eps1_target = 0.02"),
            std::string::npos);
  EXPECT_EQ(request_error_code([&] { s.put_snapshot(g->lease_id, snapshot_of(id, 0, 0.0, ""), 1400); }),
            Code::InvalidArgument);
  EXPECT_EQ(request_error_code([&] { s.put_snapshot("stale", snapshot_of(id, 0, 0.0), 1400); }),
            Code::FailedPrecondition);
  // After an expiry the old lease is stale; the new one may store (and repeats are acknowledged).
  EXPECT_EQ(s.expire_leases(1300 + 30001), (std::vector<std::int64_t>{id}));
  EXPECT_EQ(request_error_code([&] { s.put_snapshot(g->lease_id, snapshot_of(id, 0, 0.0), 40000); }),
            Code::FailedPrecondition);
  auto again = s.lease("w2", 40000);
  ASSERT_TRUE(again);
  EXPECT_FALSE(s.put_snapshot(again->lease_id, snapshot_of(id, 0, 0.0), 40001));
  // Kept after the job ends, like its samples; an unknown job is NotFound.
  s.complete(complete_of(*again), 41000);
  EXPECT_EQ(s.snapshot_indexes(id), (std::vector<int>{0, 1}));
  EXPECT_EQ(request_error_code([&] { s.put_snapshot(again->lease_id, snapshot_of(id, 0, 0.0), 42000); }),
            Code::FailedPrecondition);
  EXPECT_EQ(request_error_code([&] { s.snapshot_indexes(id + 100); }), Code::NotFound);
}

// Migration 3 -> 4: a version-3 file (the snapshots table removed, user_version 3) gets the table.
TEST_F(StoreTest, SchemaThreeMigratesToFourWithSnapshots) {
  std::int64_t id = 0;
  {
    Store& s = open();
    v1::JobSpec spec = with_given_bounds(triaxial_spec());
    spec.mutable_triaxial()->add_snapshot_strains(0.0);
    id = s.submit(spec).id();
  }
  // A version-3 file has neither the snapshots (4) nor the prepared samples (5).
  rewrite_file("DROP TABLE snapshots; DROP TABLE prepared_samples; DROP TABLE campaign_early_stops; DROP TABLE campaign_replicates; ALTER TABLE jobs DROP COLUMN server_made; ALTER TABLE jobs DROP COLUMN cancel_reason; PRAGMA user_version = 3");
  Store& s = open();
  EXPECT_EQ(s.schema_version(), Store::kSchemaVersion);
  EXPECT_EQ(s.get_job(id).state(), v1::JOB_STATE_QUEUED);
  auto g = s.lease("w", 1000);
  ASSERT_TRUE(g);
  EXPECT_TRUE(s.put_snapshot(g->lease_id, snapshot_of(id, 0, 0.0), 1100));
  EXPECT_EQ(s.snapshot_indexes(id), (std::vector<int>{0}));
}

}  // namespace
}  // namespace dem::server
