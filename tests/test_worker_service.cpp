// dem-worker's lease loop and job runner against an in-process fake WorkerService: Fail for a bad
// spec, Fail(cancelled) on a cancel reply, a dropped job on a broken stream, a prompt stop while
// idle, and a triaxial job whose samples arrive in order, complete, before Complete, bit for bit
// those of the same job run in-process.
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <deque>
#include <mutex>
#include <optional>
#include <thread>
#include <vector>

#include "convert.hpp"
#include "dem/job.hpp"
#include "dem/v1/dem.grpc.pb.h"
#include "lease_loop.hpp"
#include "log.hpp"

namespace {

using namespace std::chrono_literals;
namespace v1 = dem::v1;

class FakeWorkerService final : public v1::WorkerService::Service {
 public:
  // Set up before the worker runs.
  std::deque<v1::Job> jobs;
  int cancel_from_report = 0;      ///< reply cancel = true from this report on (0: never)
  bool break_stream = false;       ///< end every Report stream with an error after its first request
  int complete_unavailable = 0;    ///< answer UNAVAILABLE to this many Complete calls first
  bool lease_blocks = false;       ///< Lease waits its full wait_ms when there is no job

  // What the worker did.
  std::mutex mutex;
  std::vector<v1::LeaseRequest> leases;
  std::vector<v1::Sample> samples;
  std::vector<v1::Progress> progress;
  int reports = 0;
  int complete_calls = 0;
  std::optional<v1::CompleteRequest> complete;
  std::size_t samples_at_complete = 0;
  std::optional<v1::FailRequest> fail;
  std::vector<std::string> bad_lease_ids;

  grpc::Status Lease(grpc::ServerContext* ctx, const v1::LeaseRequest* req, v1::LeaseResponse* resp) override {
    {
      std::lock_guard<std::mutex> lock(mutex);
      leases.push_back(*req);
      if (!jobs.empty()) {
        *resp->mutable_job() = jobs.front();
        jobs.pop_front();
        resp->set_lease_id("lease-" + std::to_string(resp->job().id()));
        resp->set_deadline_ms(now_ms() + 30000);
        return grpc::Status::OK;
      }
    }
    const auto until = std::chrono::steady_clock::now() + std::chrono::milliseconds(lease_blocks ? req->wait_ms() : 20);
    while (std::chrono::steady_clock::now() < until && !ctx->IsCancelled()) std::this_thread::sleep_for(10ms);
    return grpc::Status::OK;
  }

  grpc::Status Report(grpc::ServerContext*,
                      grpc::ServerReaderWriter<v1::ReportResponse, v1::ReportRequest>* stream) override {
    v1::ReportRequest req;
    while (stream->Read(&req)) {
      v1::ReportResponse resp;
      {
        std::lock_guard<std::mutex> lock(mutex);
        ++reports;
        if (req.lease_id() != "lease-" + std::to_string(req.job_id())) bad_lease_ids.push_back(req.lease_id());
        for (const v1::Sample& s : req.samples()) samples.push_back(s);
        if (req.has_progress()) progress.push_back(req.progress());
        if (break_stream) return grpc::Status(grpc::StatusCode::FAILED_PRECONDITION, "lease expired");
        resp.set_deadline_ms(now_ms() + 30000);
        resp.set_cancel(cancel_from_report > 0 && reports >= cancel_from_report);
      }
      if (!stream->Write(resp)) break;
    }
    return grpc::Status::OK;
  }

  grpc::Status Complete(grpc::ServerContext*, const v1::CompleteRequest* req, v1::CompleteResponse*) override {
    std::lock_guard<std::mutex> lock(mutex);
    if (++complete_calls <= complete_unavailable) return grpc::Status(grpc::StatusCode::UNAVAILABLE, "busy");
    complete = *req;
    samples_at_complete = samples.size();
    return grpc::Status::OK;
  }

  grpc::Status Fail(grpc::ServerContext*, const v1::FailRequest* req, v1::FailResponse*) override {
    std::lock_guard<std::mutex> lock(mutex);
    fail = *req;
    return grpc::Status::OK;
  }

  static std::int64_t now_ms() {
    return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch())
        .count();
  }
};

class WorkerServiceTest : public ::testing::Test {
 protected:
  void start_server() {
    grpc::ServerBuilder b;
    b.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port_);
    b.RegisterService(&fake_);
    server_ = b.BuildAndStart();
    ASSERT_TRUE(server_);
    ASSERT_GT(port_, 0);
  }
  void TearDown() override {
    if (server_) server_->Shutdown(std::chrono::system_clock::now() + 2s);
  }
  dem::worker::WorkerOptions options(long max_jobs) const {
    dem::worker::WorkerOptions o;
    o.server = "127.0.0.1:" + std::to_string(port_);
    o.threads = 1;
    o.name = "test-worker";
    o.lease_wait_ms = 200;
    o.max_jobs = max_jobs;
    return o;
  }
  /// Polls `done` (called under the fake's mutex) every 10 ms, for at most 120 s.
  template <class Done>
  void poll_fake(Done done) {
    const auto until = std::chrono::steady_clock::now() + 120s;
    while (std::chrono::steady_clock::now() < until) {
      {
        std::lock_guard<std::mutex> lock(fake_.mutex);
        if (done()) return;
      }
      std::this_thread::sleep_for(10ms);
    }
    ADD_FAILURE() << "the worker did not get there within 120 s";
  }
  int run_worker(long max_jobs) {
    auto stub = v1::WorkerService::NewStub(dem::worker::make_channel(options(max_jobs).server));
    dem::worker::LeaseLoop loop(std::move(stub), options(max_jobs), stop_);
    return loop.run();
  }

  FakeWorkerService fake_;
  std::unique_ptr<grpc::Server> server_;
  int port_ = 0;
  dem::worker::StopSource stop_;
};

/// A small porosity-bounds job (150 frictional 1R elements, fast growth: some 20 s to the end).
dem::JobSpec small_bounds_spec() {
  dem::JobSpec s;
  s.kind = dem::JobKind::PorosityBounds;
  s.sample.spheres_per_element = 1;
  s.sample.angularity = 0.0;
  s.sample.elements = 150;
  s.sample.seed = 3;
  s.refd.growth_rate = 2e-4;
  return s;
}

v1::Job job_of(std::int64_t id, const dem::JobSpec& spec) {
  v1::Job j;
  j.set_id(id);
  j.set_name("jobs/" + std::to_string(id));
  *j.mutable_spec() = dem::wire::to_proto(spec);
  j.set_attempt(1);
  return j;
}

TEST_F(WorkerServiceTest, BadSpecIsFailedWithTheCoreMessage) {
  start_server();
  v1::Job job = job_of(5, small_bounds_spec());
  job.mutable_spec()->mutable_sample()->set_elements(0);
  fake_.jobs.push_back(job);
  EXPECT_EQ(run_worker(1), 0);
  std::lock_guard<std::mutex> lock(fake_.mutex);
  ASSERT_TRUE(fake_.fail);
  EXPECT_EQ(fake_.fail->job_id(), 5);
  EXPECT_EQ(fake_.fail->lease_id(), "lease-5");
  EXPECT_FALSE(fake_.fail->cancelled());
  EXPECT_NE(fake_.fail->error().find("elements"), std::string::npos) << fake_.fail->error();
  EXPECT_FALSE(fake_.complete);
  ASSERT_FALSE(fake_.leases.empty());
  EXPECT_EQ(fake_.leases[0].worker(), "test-worker");
  EXPECT_EQ(fake_.leases[0].threads(), 1);
  EXPECT_EQ(fake_.leases[0].wait_ms(), 200);
}

TEST_F(WorkerServiceTest, UnspecifiedKindIsFailed) {
  start_server();
  v1::Job job = job_of(6, small_bounds_spec());
  job.mutable_spec()->set_kind(v1::JOB_KIND_UNSPECIFIED);
  fake_.jobs.push_back(job);
  EXPECT_EQ(run_worker(1), 0);
  std::lock_guard<std::mutex> lock(fake_.mutex);
  ASSERT_TRUE(fake_.fail);
  EXPECT_FALSE(fake_.fail->error().empty());
}

TEST_F(WorkerServiceTest, CancelReplyStopsTheJobAndFailsItAsCancelled) {
  start_server();
  fake_.cancel_from_report = 2;
  fake_.jobs.push_back(job_of(7, small_bounds_spec()));
  EXPECT_EQ(run_worker(1), 0);
  std::lock_guard<std::mutex> lock(fake_.mutex);
  ASSERT_TRUE(fake_.fail);
  EXPECT_TRUE(fake_.fail->cancelled());
  EXPECT_EQ(fake_.fail->error(), "cancelled");
  EXPECT_FALSE(fake_.complete);
  EXPECT_TRUE(fake_.bad_lease_ids.empty());
}

TEST_F(WorkerServiceTest, BrokenReportStreamDropsTheJob) {
  start_server();
  fake_.break_stream = true;
  fake_.jobs.push_back(job_of(8, small_bounds_spec()));
  // A dropped job does not count for --max-jobs: stop the worker once it leases again.
  std::thread stopper([this] {
    poll_fake([this] { return fake_.leases.size() >= 2; });
    stop_.request_stop();
  });
  EXPECT_EQ(run_worker(1), 0);
  stopper.join();
  std::lock_guard<std::mutex> lock(fake_.mutex);
  EXPECT_FALSE(fake_.fail);
  EXPECT_FALSE(fake_.complete);
  EXPECT_GE(fake_.reports, 1);
}

TEST_F(WorkerServiceTest, StopDuringAJobDropsItWithoutFailOrComplete) {
  start_server();
  fake_.jobs.push_back(job_of(10, small_bounds_spec()));
  std::thread stopper([this] {
    // Stop once the job is running (its first heartbeat is in), whatever the machine's speed.
    poll_fake([this] { return fake_.reports >= 1; });
    stop_.request_stop();
  });
  EXPECT_EQ(run_worker(0), 0);
  stopper.join();
  std::lock_guard<std::mutex> lock(fake_.mutex);
  EXPECT_FALSE(fake_.fail);
  EXPECT_FALSE(fake_.complete);
  EXPECT_GE(fake_.reports, 1);  // it was running: the first heartbeat goes at once
}

TEST_F(WorkerServiceTest, StopDuringALongPollReturnsBeforeThePollEnds) {
  start_server();
  fake_.lease_blocks = true;
  dem::worker::WorkerOptions o = options(0);
  o.lease_wait_ms = 30000;
  auto stub = v1::WorkerService::NewStub(dem::worker::make_channel(o.server));
  dem::worker::LeaseLoop loop(std::move(stub), o, stop_);
  std::thread stopper([this] {
    poll_fake([this] { return !fake_.leases.empty(); });  // the long poll has begun
    stop_.request_stop();
  });
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_EQ(loop.run(), 0);
  stopper.join();
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 20s);  // the poll alone would take 30 s
}

TEST_F(WorkerServiceTest, NoServerKeepsRetryingUntilStopped) {
  // A port nobody listens on (bound, then closed by the server going away).
  start_server();
  server_->Shutdown();
  server_.reset();
  auto stub = v1::WorkerService::NewStub(dem::worker::make_channel(options(0).server));
  dem::worker::LeaseLoop loop(std::move(stub), options(0), stop_);
  std::thread stopper([this] {
    std::this_thread::sleep_for(1500ms);
    stop_.request_stop();
  });
  EXPECT_EQ(loop.run(), 0);
  stopper.join();
  EXPECT_EQ(loop.jobs_done(), 0);
}

// A small drained triaxial test: bounds (with their REFD path) from an in-process run, as the server
// passes them to a dependent job; the worker's samples must equal the in-process ones bit for bit.
TEST_F(WorkerServiceTest, TriaxialSamplesArriveInOrderBeforeCompleteAndBitIdentical) {
  dem::JobSpec spec = small_bounds_spec();
  spec.kind = dem::JobKind::Triaxial;
  spec.rd = 0.5;
  spec.sigma3 = 100e3;
  spec.triaxial.final_strain = 0.01;
  spec.triaxial.inertial_number = 5e-3;  // ~2,000 steps to 1 %: past kShearProgressEvery (500)
  spec.triaxial.sample_interval = 1e-3;
  spec.triaxial.initial_sample_interval = 2e-4;
  dem::JobSpec bounds_spec = small_bounds_spec();
  const dem::JobOutcome bounds = dem::run_job(bounds_spec);
  spec.bounds = bounds.bounds;
  const dem::JobOutcome reference = dem::run_job(spec);
  ASSERT_TRUE(reference.triaxial);
  const auto& want = reference.triaxial->samples;
  ASSERT_GE(want.size(), 3u);

  start_server();
  fake_.complete_unavailable = 2;  // Complete is retried
  fake_.jobs.push_back(job_of(9, spec));
  EXPECT_EQ(run_worker(1), 0);

  std::lock_guard<std::mutex> lock(fake_.mutex);
  ASSERT_FALSE(fake_.fail) << fake_.fail->error();
  ASSERT_TRUE(fake_.complete);
  EXPECT_EQ(fake_.complete_calls, 3);
  EXPECT_EQ(fake_.samples_at_complete, want.size());
  ASSERT_EQ(fake_.samples.size(), want.size());
  for (std::size_t i = 0; i < want.size(); ++i) {
    const v1::Sample& got = fake_.samples[i];
    EXPECT_EQ(got.seq(), static_cast<long>(i) + 1);
    const dem::TriaxialSample g = dem::wire::from_proto(got);
    EXPECT_EQ(g.step, want[i].step) << i;
    EXPECT_EQ(g.time, want[i].time) << i;
    EXPECT_EQ(g.eps1, want[i].eps1) << i;
    EXPECT_EQ(g.eps3, want[i].eps3) << i;
    EXPECT_EQ(g.eps_v, want[i].eps_v) << i;
    EXPECT_EQ(g.sigma1, want[i].sigma1) << i;
    EXPECT_EQ(g.sigma3, want[i].sigma3) << i;
    EXPECT_EQ(g.q, want[i].q) << i;
    EXPECT_EQ(g.p, want[i].p) << i;
    EXPECT_EQ(g.porosity, want[i].porosity) << i;
    EXPECT_EQ(g.coordination, want[i].coordination) << i;
    EXPECT_EQ(g.rotation, want[i].rotation) << i;
    EXPECT_EQ(g.unbalanced, want[i].unbalanced) << i;
    EXPECT_EQ(g.rotation_path, want[i].rotation_path) << i;
  }
  const v1::CompleteRequest& c = *fake_.complete;
  EXPECT_EQ(c.job_id(), 9);
  EXPECT_EQ(c.macro().e0_pa(), reference.triaxial->macro.E0);
  EXPECT_EQ(c.macro().phi_peak_deg(), reference.triaxial->macro.phi_peak_deg);
  EXPECT_EQ(c.macro().mean_rotation_rad(), want.back().rotation);
  EXPECT_EQ(c.macro().mean_rotation_path_rad(), want.back().rotation_path);
  EXPECT_EQ(c.porosity(), reference.porosity());
  EXPECT_EQ(c.rd_reached(), *reference.rd());
  EXPECT_EQ(c.bounds().n_min(), bounds.bounds.n_min);
  EXPECT_EQ(c.bounds().n_max(), bounds.bounds.n_max);
  EXPECT_NE(c.result_json().find("\"dem-worker\""), std::string::npos);
  EXPECT_FALSE(fake_.progress.empty());
  bool shear = false, waits_for_stability = false;
  for (const v1::Progress& p : fake_.progress) {
    shear = shear || p.phase() == "shear";
    // Preparation and isotropic compression say what their stabilisation waits on.
    if (p.phase() != "shear" && p.unbalanced_max() > 0.0) {
      waits_for_stability = true;
      EXPECT_TRUE(std::isfinite(p.unbalanced_ratio()) && p.unbalanced_ratio() >= 0.0) << p.phase();
    }
  }
  EXPECT_TRUE(shear);
  EXPECT_TRUE(waits_for_stability);
  EXPECT_TRUE(fake_.bad_lease_ids.empty());
}

}  // namespace
