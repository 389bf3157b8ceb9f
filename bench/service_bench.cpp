// dem-service-bench: figures of the job service on loopback (issue 5). Not a test.
//
//   dem-service-bench --server-bin build/server/dem-server [--submits 2000 --clients 8 --watchers 50
//                     --samples 500 --batch 1]
//
// Starts its own dem-server on 127.0.0.1 (ephemeral port, a temporary database), then
// 1. submit throughput: `clients` threads, each with its own channel, submit `submits` small
//    porosity-bounds jobs in all (nobody leases them) -> jobs/s, p50/p99 submit latency;
// 2. watch fan-out: one more job; `watchers` WatchJob streams on it; this program leases the job as a
//    worker would and reports `samples` samples (in batches of `batch`), each carrying its send time
//    in time_s; every watcher records receive - send -> p50/p99/max fan-out latency, and checks that
//    it got every sample exactly once, in order.
// Prints one JSON line. The server is stopped (SIGTERM) and the database removed at the end.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <grpcpp/grpcpp.h>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "bench_support.hpp"
#include "dem/v1/dem.grpc.pb.h"

namespace {

using dem::bench::channel;
using dem::bench::Clock;
using dem::bench::now_s;
using dem::bench::percentile;

/// A small, valid porosity-bounds spec (the server validates it; nobody runs it here).
dem::v1::JobSpec small_spec(std::uint64_t seed) {
  dem::v1::JobSpec s;
  s.set_kind(dem::v1::JOB_KIND_POROSITY_BOUNDS);
  auto* m = s.mutable_material();
  m->set_contact_modulus_pa(800e6);
  m->set_stiffness_ratio(0.1);
  m->set_friction_deg(19);
  m->set_density_kg_per_m3(2650);
  m->set_local_damping(0.2);
  auto* a = s.mutable_sample();
  a->set_spheres_per_element(1);
  a->set_angularity(0);
  a->set_elements(100);
  a->set_rmax_over_rmin(2);
  a->set_box_volume_m3(1);
  a->set_seed(seed);
  auto* r = s.mutable_refd();
  r->set_sigma0_pa(1e3);
  r->set_growth_rate(2e-5);
  r->set_unbalanced_max(1e-2);
  r->set_stress_tolerance(0.05);
  r->set_friction_steps(10);
  r->set_max_steps(20'000'000);
  return s;
}

struct SubmitFigures {
  double jobs_per_s = 0, p50_ms = 0, p99_ms = 0;
  int accepted = 0, rejected = 0;
};

SubmitFigures bench_submits(const std::string& address, int submits, int clients) {
  std::vector<std::vector<double>> latencies(clients);
  std::atomic<int> next{0}, accepted{0}, rejected{0};
  const Clock::time_point t0 = Clock::now();
  std::vector<std::thread> threads;
  for (int c = 0; c < clients; ++c) {
    threads.emplace_back([&, c] {
      auto stub = dem::v1::JobService::NewStub(channel(address));
      for (int k; (k = next++) < submits;) {
        dem::v1::SubmitJobRequest req;
        *req.mutable_spec() = small_spec(1000 + k);
        req.set_sweep("bench-submits");
        dem::v1::SubmitJobResponse resp;
        grpc::ClientContext ctx;
        ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
        const Clock::time_point s = Clock::now();
        const grpc::Status st = stub->SubmitJob(&ctx, req, &resp);
        latencies[c].push_back(std::chrono::duration<double, std::milli>(Clock::now() - s).count());
        (st.ok() ? accepted : rejected)++;
      }
    });
  }
  for (std::thread& t : threads) t.join();
  const double wall = std::chrono::duration<double>(Clock::now() - t0).count();
  std::vector<double> all;
  for (const auto& v : latencies) all.insert(all.end(), v.begin(), v.end());
  SubmitFigures f;
  f.jobs_per_s = submits / wall;
  f.p50_ms = percentile(all, 0.50);
  f.p99_ms = percentile(all, 0.99);
  f.accepted = accepted;
  f.rejected = rejected;
  return f;
}

struct FanoutFigures {
  double p50_ms = 0, p99_ms = 0, max_ms = 0;
  int watchers_complete = 0;  // watchers that saw every sample exactly once, in order
  long samples_sent = 0;
};

FanoutFigures bench_fanout(const std::string& address, int watchers, int samples, int batch) {
  auto jobs = dem::v1::JobService::NewStub(channel(address));
  auto workers = dem::v1::WorkerService::NewStub(channel(address));
  dem::v1::SubmitJobRequest sreq;
  *sreq.mutable_spec() = small_spec(7);
  dem::v1::SubmitJobResponse sresp;
  {
    grpc::ClientContext ctx;
    if (!jobs->SubmitJob(&ctx, sreq, &sresp).ok()) throw std::runtime_error("submit of the fan-out job failed");
  }
  const std::int64_t id = sresp.job().id();

  std::mutex mu;
  std::vector<double> latencies;
  std::atomic<int> complete{0}, attached{0}, refused{0};
  std::string refusal;  // the first watcher error, under mu
  std::vector<std::thread> threads;
  std::vector<grpc::ClientContext> contexts(watchers);
  // Whatever happens below, the watchers end (their streams cancelled) before the threads are joined.
  struct JoinAll {
    std::vector<std::thread>& t;
    std::vector<grpc::ClientContext>& c;
    ~JoinAll() {
      for (auto& ctx : c) ctx.TryCancel();
      for (auto& th : t)
        if (th.joinable()) th.join();
    }
  } join_all{threads, contexts};
  for (int w = 0; w < watchers; ++w) {
    threads.emplace_back([&, w] {
      auto stub = dem::v1::JobService::NewStub(channel(address));
      grpc::ClientContext& ctx = contexts[w];
      ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(300));
      // 50 channels connecting at once: one attempt in a few hundred runs failed ("No such file or
      // directory") and a fail-fast call failed with it. The server is up: wait for the channel.
      dem::wire::wait_for_server(ctx);
      dem::v1::WatchJobRequest req;
      req.set_id(id);
      auto reader = stub->WatchJob(&ctx, req);
      dem::v1::WatchJobResponse ev;
      std::vector<double> mine;
      long expect = 1;
      bool in_order = true, counted = false;
      while (reader->Read(&ev)) {
        if (!counted) {
          counted = true;
          ++attached;
        }
        if (ev.has_sample()) {
          mine.push_back(1e3 * (now_s() - ev.sample().time_s()));
          in_order = in_order && ev.sample().seq() == expect;
          ++expect;
        }
      }
      const grpc::Status st = reader->Finish();
      if (!counted) {
        ++refused;
        std::lock_guard<std::mutex> lock(mu);
        if (refusal.empty()) refusal = st.error_message();
      }
      if (in_order && expect == samples + 1) ++complete;
      std::lock_guard<std::mutex> lock(mu);
      latencies.insert(latencies.end(), mine.begin(), mine.end());
    });
  }
  const Clock::time_point attach_deadline = Clock::now() + std::chrono::seconds(60);
  while (attached + refused < watchers) {
    if (Clock::now() > attach_deadline) throw std::runtime_error("watchers did not attach within 60 s");
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  if (refused > 0) {
    std::lock_guard<std::mutex> lock(mu);
    throw std::runtime_error(std::to_string(refused.load()) + " of " + std::to_string(watchers) +
                             " watchers were refused: " + refusal);
  }

  // Lease the job (the oldest queued is a submit-bench job unless this runs on a fresh server: take
  // jobs until ours comes up; the others are simply left running until their leases expire).
  dem::v1::LeaseResponse lease;
  for (;;) {
    grpc::ClientContext ctx;
    dem::v1::LeaseRequest req;
    req.set_worker("bench");
    req.set_wait_ms(1000);
    const grpc::Status st = workers->Lease(&ctx, req, &lease);
    if (!st.ok()) throw std::runtime_error("lease failed: " + st.error_message());
    if (lease.has_job() && lease.job().id() == id) break;
  }
  FanoutFigures f;
  {
    grpc::ClientContext ctx;
    auto stream = workers->Report(&ctx);
    dem::v1::ReportResponse reply;
    for (int seq = 1; seq <= samples;) {
      dem::v1::ReportRequest req;
      req.set_lease_id(lease.lease_id());
      req.set_job_id(id);
      for (int b = 0; b < batch && seq <= samples; ++b, ++seq) {
        dem::v1::Sample* s = req.add_samples();
        s->set_seq(seq);
        s->set_step(100 * seq);  // a sample's step follows the one before it (the server checks)
        s->set_eps1(1e-4 * seq);
        s->set_time_s(now_s());
      }
      if (!stream->Write(req) || !stream->Read(&reply)) {
        const grpc::Status st = stream->Finish();
        throw std::runtime_error("report stream broke: " + st.error_message());
      }
      f.samples_sent = seq - 1;
    }
    stream->WritesDone();
    stream->Finish();
  }
  {
    grpc::ClientContext ctx;
    dem::v1::CompleteRequest req;
    req.set_lease_id(lease.lease_id());
    req.set_job_id(id);
    req.set_result_json("{}");
    req.mutable_bounds()->set_n_min(0.4);  // a porosity-bounds job completes with its bounds
    req.mutable_bounds()->set_n_max(0.5);
    dem::v1::CompleteResponse resp;
    const grpc::Status st = workers->Complete(&ctx, req, &resp);
    if (!st.ok()) throw std::runtime_error("complete failed: " + st.error_message());
  }
  for (std::thread& t : threads) t.join();
  std::lock_guard<std::mutex> lock(mu);
  f.p50_ms = percentile(latencies, 0.50);
  f.p99_ms = percentile(latencies, 0.99);
  f.max_ms = latencies.empty() ? 0.0 : *std::max_element(latencies.begin(), latencies.end());
  f.watchers_complete = complete;
  return f;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"dem-service-bench: submit throughput and watch fan-out latency of dem-server on loopback"};
  std::string server_bin = "build/server/dem-server";
  int submits = 2000, clients = 8, watchers = 50, samples = 500, batch = 1;
  app.add_option("--server-bin", server_bin, "dem-server executable")->check(CLI::ExistingFile);
  app.add_option("--submits", submits, "jobs to submit")->check(CLI::Range(1, 1'000'000));
  app.add_option("--clients", clients, "concurrent submitting clients")->check(CLI::Range(1, 256));
  app.add_option("--watchers", watchers, "concurrent watchers of one job")->check(CLI::Range(1, 1000));
  app.add_option("--samples", samples, "samples reported to the watched job")->check(CLI::Range(1, 100'000));
  app.add_option("--batch", batch, "samples per report")->check(CLI::Range(1, 500));
  CLI11_PARSE(app, argc, argv);

  try {
    FanoutFigures fan;
    SubmitFigures sub;
    {
      const dem::bench::TempDir tmp("dem-service-bench");  // removed after the server has stopped
      const std::filesystem::path& dir = tmp.path();
      dem::bench::ServerProcess server(server_bin, "127.0.0.1:0", dir / "bench.db", dir / "server.out");
      // Fan-out first, on an empty queue, so the lease finds the watched job at once.
      fan = bench_fanout(server.address(), watchers, samples, batch);
      sub = bench_submits(server.address(), submits, clients);
    }
    std::printf(
        "{\"submits\": %d, \"clients\": %d, \"accepted\": %d, \"rejected\": %d, \"submit_jobs_per_s\": %.1f, "
        "\"submit_p50_ms\": %.2f, \"submit_p99_ms\": %.2f, \"watchers\": %d, \"samples\": %ld, \"batch\": %d, "
        "\"watchers_complete\": %d, \"fanout_p50_ms\": %.2f, \"fanout_p99_ms\": %.2f, \"fanout_max_ms\": %.2f}\n",
        submits, clients, sub.accepted, sub.rejected, sub.jobs_per_s, sub.p50_ms, sub.p99_ms, watchers,
        fan.samples_sent, batch, fan.watchers_complete, fan.p50_ms, fan.p99_ms, fan.max_ms);
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "dem-service-bench: %s\n", e.what());
    return 1;
  }
}
