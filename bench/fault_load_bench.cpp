// dem-fault-load-bench: a bounded load-and-faults run of the job service on loopback (issue 6,
// "Figures to report"). Not a test.
//
//   dem-fault-load-bench [--server-bin B --worker-bin B] [--submits 2000 --clients 8 --watchers 50
//                        --workers 2 --seed 1 --timeout 1800 --lease-timeout-ms 5000 --down-ms 1000]
//
// 1. References: each of `variants` distinct tiny triaxial specs (1R, bounds given, different RD) is
//    run once in-process with dem::run_job (the code a worker runs), which gives its samples.
// 2. A dem-server on 127.0.0.1:PORT (a fixed free port, so that it can be restarted on it) with a
//    temporary database, and `workers` dem-worker processes (--threads 1 --checkpoint-interval 1).
// 3. `clients` threads (each its own channel) submit `submits` jobs in all (spec k % variants) with
//    SubmitJob; a submit failing with UNAVAILABLE / DEADLINE_EXCEEDED is retried with backoff
//    (counted). Latency is that of each accepted SubmitJob call.
//    `watchers` threads each watch one job spread over the submits (WatchJob; after a broken stream
//    they reconnect with after_seq = the last seq seen) and check every sample exactly once, in order,
//    equal to the reference, and the stream ending with the job's final state.
// 4. Faults: at 1/3 of the submits worker w1 is SIGKILLed (and restarted 1 s later as w1r); at 2/3
//    the server is SIGKILLed and restarted on the same port and database after --down-ms;
//    server_kill.workers_reporting_after_ms is the time from its listening until every job running
//    then has heard from its worker (a report of samples or progress, or its completion).
// 5. Once every job is terminal (bounded): ListJobs and GetResults of every job -> one JSON line:
//    accepted, stored, finished, samples expected / stored / lost, duplicated or gapped seqs,
//    samples that differ from the reference, watchers complete, submit latency, down time, wall time.
// Exit 0 only if nothing was lost, duplicated, gapped or different, every job succeeded and every
// watcher is complete; 1 if a check failed (also when --timeout passed: "timed_out": true); 2 on bad
// flags; 3 on an error, a signal, or a run overrunning --timeout by 60 s (the watchdog SIGKILLs and
// reaps every child and removes the temp folder).
#include <signal.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <map>
#include <mutex>
#include <optional>
#include <random>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "bench_support.hpp"
#include "convert.hpp"
#include "dem/job.hpp"
#include "dem/v1/dem.grpc.pb.h"

namespace {

namespace fs = std::filesystem;
namespace v1 = dem::v1;
using dem::bench::Clock;
using dem::bench::ms_since;
using dem::bench::percentile;
using std::chrono::milliseconds;

struct Options {
  std::string server_bin = dem::bench::build_tree_binary("server/dem-server");
  std::string worker_bin = dem::bench::build_tree_binary("worker/dem-worker");
  int submits = 2000, clients = 8, watchers = 50, workers = 2, variants = 4;
  std::uint64_t seed = 1;
  double timeout_s = 1800;
  long lease_timeout_ms = 5000;
  long down_ms = 1000;
  long worker_restart_ms = 1000;  // < 0: the killed worker is not restarted
  int elements = 40;
  double final_strain = 0.3;  // [%]
  double rate = 0;            // submits per second in all; 0: as fast as the clients go
  // Porosity bounds given to every job: REFD of the default 40-element sample (demctl run
  // porosity-bounds --model 1R --ang 0 --elements 40 --ec 10 --phi 30 --growth-rate 1e-3
  // --preparation-damping 0.2).
  double n_min = 0.5168, n_max = 0.5176;
  bool keep = false;
};

/// Everything the run must end by; every wait below is bounded by it.
Clock::time_point g_deadline;
std::atomic<bool> g_abort{false};  // the deadline passed or a signal came: every loop ends

bool past_deadline() { return g_abort || Clock::now() >= g_deadline; }

std::chrono::system_clock::time_point rpc_deadline(milliseconds d) {
  return std::chrono::system_clock::now() + d;
}

/// Tiny triaxial spec number `variant`: 1R, E_c 10 MPa, phi 30, sigma3 20 kPa, bounds given.
dem::JobSpec make_spec(const Options& o, int variant) {
  dem::JobSpec s;
  s.kind = dem::JobKind::Triaxial;
  s.material.contact_modulus = 10e6;
  s.material.friction_deg = 30;
  s.sample.spheres_per_element = 1;
  s.sample.angularity = 0;
  s.sample.elements = o.elements;
  s.sample.rmax_over_rmin = 2;
  s.sample.seed = o.seed;
  s.sample.threads = 1;
  s.refd.growth_rate = 1e-3;
  // The default preparation damping, 0.05, leaves 40 elements of seeds 1 and 3 with an
  // unbalanced-force ratio of 0.05-0.07 for ever (REFD's stall watch then fails them); 0.2 settles
  // every seed tried (1-5) in about 10,000 steps.
  s.refd.damping = 0.2;
  s.rd = 0.20 + 0.60 * variant / std::max(1, o.variants - 1);  // 20 % .. 80 %
  s.sigma3 = 20e3;
  dem::PorosityBounds b;
  b.n_min = o.n_min;
  b.n_max = o.n_max;
  s.bounds = b;
  s.bounds_given = true;
  s.triaxial.inertial_number = 5e-3;
  s.triaxial.final_strain = o.final_strain / 100.0;
  return s;
}

/// The samples of an uninterrupted run of each variant, as they go over the wire.
struct Reference {
  v1::JobSpec wire;
  std::vector<v1::Sample> samples;
  double wall_s = 0;
};

bool same_sample(const v1::Sample& a, const v1::Sample& b) {
  return a.seq() == b.seq() && a.step() == b.step() && a.time_s() == b.time_s() && a.eps1() == b.eps1() &&
         a.eps3() == b.eps3() && a.eps_v() == b.eps_v() && a.sigma1_pa() == b.sigma1_pa() &&
         a.sigma3_pa() == b.sigma3_pa() && a.q_pa() == b.q_pa() && a.p_pa() == b.p_pa() &&
         a.porosity() == b.porosity() && a.coordination() == b.coordination() &&
         a.rotation_rad() == b.rotation_rad() && a.unbalanced() == b.unbalanced();
}

/// Which reference a stored job is (by its rd; every variant has its own).
int variant_of(const std::vector<Reference>& refs, const v1::JobSpec& spec) {
  for (std::size_t i = 0; i < refs.size(); ++i)
    if (refs[i].wire.rd() == spec.rd()) return static_cast<int>(i);
  return -1;
}

bool terminal(v1::JobState s) {
  return s == v1::JOB_STATE_SUCCEEDED || s == v1::JOB_STATE_FAILED || s == v1::JOB_STATE_CANCELLED;
}

bool retryable(const grpc::Status& st) {
  return st.error_code() == grpc::StatusCode::UNAVAILABLE || st.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED;
}

/// The server address, which stays the same across restarts.
std::string g_address;

/// Jobs accepted so far, in the order of the replies (watchers pick theirs from it).
struct Accepted {
  std::mutex mu;
  std::condition_variable cv;
  std::vector<std::int64_t> ids;  // by submit index k; 0 until accepted
  int count = 0;
};

struct SubmitStats {
  std::vector<double> latency_ms;      // accepted calls
  std::vector<double> with_retry_ms;   // from the first attempt to the accepted reply
  long retries = 0;                    // attempts that failed with UNAVAILABLE / DEADLINE_EXCEEDED
  long retried_submits = 0;            // submits that needed at least one retry
  long rejected = 0;                   // other errors (not retried)
  long gave_up = 0;                    // still failing at the deadline
  std::map<int, long> retry_codes;     // gRPC status code -> failed attempts
  double first_retry_s = -1, last_retry_s = -1;  // since the start of the load
  std::string last_retry_error;
  std::string first_error;
};

void submit_client(int c, const Options& o, const std::vector<Reference>& refs, Clock::time_point t0,
                   std::atomic<int>& next, std::atomic<int>& done, Accepted& acc, SubmitStats& st) {
  auto stub = v1::JobService::NewStub(dem::bench::channel(g_address));
  std::mt19937_64 rng(o.seed * 1000 + c);
  for (int k; (k = next++) < o.submits;) {
    if (o.rate > 0) {
      const auto due = t0 + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(k / o.rate));
      while (Clock::now() < due && !past_deadline()) std::this_thread::sleep_for(milliseconds(10));
    }
    v1::SubmitJobRequest req;
    *req.mutable_spec() = refs[k % refs.size()].wire;
    req.set_sweep("fault-load");
    const Clock::time_point first = Clock::now();
    int backoff_ms = 50;
    bool retried = false;
    for (;;) {
      if (past_deadline()) {
        ++st.gave_up;
        break;
      }
      v1::SubmitJobResponse resp;
      grpc::ClientContext ctx;
      ctx.set_deadline(rpc_deadline(milliseconds(5000)));
      const Clock::time_point t = Clock::now();
      const grpc::Status s = stub->SubmitJob(&ctx, req, &resp);
      const double ms = ms_since(t);
      if (s.ok()) {
        st.latency_ms.push_back(ms);
        st.with_retry_ms.push_back(ms_since(first));
        std::lock_guard<std::mutex> lock(acc.mu);
        acc.ids[k] = resp.job().id();
        ++acc.count;
        acc.cv.notify_all();
        break;
      }
      if (!retryable(s)) {
        ++st.rejected;
        if (st.first_error.empty()) st.first_error = std::to_string(s.error_code()) + " " + s.error_message();
        break;
      }
      ++st.retries;
      ++st.retry_codes[s.error_code()];
      {
        const double at = std::chrono::duration<double>(Clock::now() - t0).count();
        if (st.first_retry_s < 0) st.first_retry_s = at;
        if (at > st.last_retry_s) {
          st.last_retry_s = at;
          st.last_retry_error = s.error_message();
        }
      }
      retried = true;
      std::uniform_int_distribution<int> jitter(0, backoff_ms / 2);
      std::this_thread::sleep_for(milliseconds(backoff_ms + jitter(rng)));
      backoff_ms = std::min(1000, backoff_ms * 2);
    }
    if (retried) ++st.retried_submits;
    ++done;
  }
}

struct WatchResult {
  std::int64_t job = 0;
  int variant = -1;
  long samples = 0, duplicates = 0, gaps = 0, mismatches = 0;
  int streams = 0;                 // WatchJob calls that got at least one event
  int failed_calls = 0;            // calls that broke or could not connect
  int broken_streams = 0;          // calls that got events, then broke
  v1::JobState final_state = v1::JOB_STATE_UNSPECIFIED;
  bool ended = false;              // a stream ended OK after a terminal job event
  std::string last_error;
  std::atomic<bool> finished{false};  // the watcher thread is done with this
  bool complete(const std::vector<Reference>& refs) const {
    return ended && final_state == v1::JOB_STATE_SUCCEEDED && duplicates == 0 && gaps == 0 && mismatches == 0 &&
           variant >= 0 && samples == static_cast<long>(refs[variant].samples.size());
  }
};

/// Contexts of the open WatchJob calls, so that the main thread can cancel them at the deadline.
struct OpenStreams {
  std::mutex mu;
  std::set<grpc::ClientContext*> open;
  bool cancelled = false;
  bool add(grpc::ClientContext* c) {
    std::lock_guard<std::mutex> lock(mu);
    if (cancelled) return false;
    open.insert(c);
    return true;
  }
  void remove(grpc::ClientContext* c) {
    std::lock_guard<std::mutex> lock(mu);
    open.erase(c);
  }
  void cancel_all() {
    std::lock_guard<std::mutex> lock(mu);
    cancelled = true;
    for (grpc::ClientContext* c : open) c->TryCancel();
  }
};

void watch_job(int index, const Options& o, const std::vector<Reference>& refs, Accepted& acc,
               OpenStreams& streams, WatchResult& r);

void watcher(int index, const Options& o, const std::vector<Reference>& refs, Accepted& acc, OpenStreams& streams,
             WatchResult& r) {
  watch_job(index, o, refs, acc, streams, r);
  r.finished = true;
}

void watch_job(int index, const Options& o, const std::vector<Reference>& refs, Accepted& acc,
               OpenStreams& streams, WatchResult& r) {
  // Watcher i takes submit k = i * submits / watchers (spread over the run), once it is accepted.
  const int k = static_cast<int>(static_cast<long>(index) * o.submits / std::max(1, o.watchers));
  {
    std::unique_lock<std::mutex> lock(acc.mu);
    while (acc.ids[k] == 0 && !past_deadline()) acc.cv.wait_for(lock, milliseconds(200));
    if (acc.ids[k] == 0) {
      r.last_error = "its job was never accepted";
      return;
    }
    r.job = acc.ids[k];
  }
  r.variant = static_cast<int>(k % refs.size());
  const std::vector<v1::Sample>& expect = refs[r.variant].samples;
  auto stub = v1::JobService::NewStub(dem::bench::channel(g_address));
  std::int64_t last = 0;
  int backoff_ms = 50;
  while (!r.ended && !past_deadline()) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() +
                     std::chrono::duration_cast<std::chrono::system_clock::duration>(g_deadline - Clock::now()));
    if (!streams.add(&ctx)) break;
    v1::WatchJobRequest req;
    req.set_id(r.job);
    req.set_after_seq(last);
    auto reader = stub->WatchJob(&ctx, req);
    v1::WatchJobResponse ev;
    bool got = false;
    bool last_terminal = false;
    while (reader->Read(&ev)) {
      got = true;
      if (ev.has_sample()) {
        last_terminal = false;
        const v1::Sample& s = ev.sample();
        if (s.seq() <= last) {
          ++r.duplicates;
        } else {
          if (s.seq() != last + 1) r.gaps += s.seq() - last - 1;
          last = s.seq();
          ++r.samples;
          const std::size_t i = static_cast<std::size_t>(s.seq() - 1);
          if (i >= expect.size() || !same_sample(s, expect[i])) ++r.mismatches;
        }
      } else if (ev.has_job()) {
        r.final_state = ev.job().state();
        last_terminal = terminal(ev.job().state());
      }
    }
    const grpc::Status st = reader->Finish();
    streams.remove(&ctx);
    if (got) ++r.streams;
    if (st.ok() && last_terminal) {
      r.ended = true;
      break;
    }
    ++r.failed_calls;
    if (got) ++r.broken_streams;
    r.last_error = st.ok() ? "stream ended OK without a terminal job event"
                           : std::to_string(st.error_code()) + " " + st.error_message();
    if (got) backoff_ms = 50;
    std::this_thread::sleep_for(milliseconds(backoff_ms));
    backoff_ms = std::min(1000, backoff_ms * 2);
  }
}

/// Every job of the sweep (paged ListJobs). Throws on an RPC error.
std::vector<v1::Job> list_jobs(v1::JobService::Stub& stub) {
  std::vector<v1::Job> all;
  std::string token;
  do {
    v1::ListJobsRequest req;
    req.set_sweep("fault-load");
    req.set_page_size(1000);
    req.set_page_token(token);
    v1::ListJobsResponse resp;
    grpc::ClientContext ctx;
    ctx.set_deadline(rpc_deadline(milliseconds(30000)));
    const grpc::Status st = stub.ListJobs(&ctx, req, &resp);
    if (!st.ok()) throw std::runtime_error("ListJobs: " + st.error_message());
    for (const v1::Job& j : resp.jobs()) all.push_back(j);
    token = resp.next_page_token();
  } while (!token.empty());
  return all;
}

std::string json_escape(const std::string& s) {
  std::string r;
  for (char c : s) {
    if (c == '"' || c == '\\') {
      r += '\\';
      r += c;
    } else if (static_cast<unsigned char>(c) < 0x20) {
      r += ' ';
    } else {
      r += c;
    }
  }
  return r;
}

/// The watchdog: on a signal or past the deadline (plus a grace for the orderly end), every child is
/// SIGKILLed and reaped, the temp folder removed and the program exits 3. SIGINT/SIGTERM are blocked
/// in every thread (started after this) and taken here.
class Watchdog {
 public:
  Watchdog(fs::path dir, bool keep) : dir_(std::move(dir)), keep_(keep) {
    thread_ = std::thread([this] { run(); });
  }
  ~Watchdog() {
    {
      std::lock_guard<std::mutex> lock(mu_);
      stop_ = true;
    }
    cv_.notify_all();
    thread_.join();
  }

 private:
  void run() {
    sigset_t set;
    sigemptyset(&set);
    sigaddset(&set, SIGINT);
    sigaddset(&set, SIGTERM);
    const timespec tick{0, 200'000'000};
    for (;;) {
      {
        std::lock_guard<std::mutex> lock(mu_);
        if (stop_) return;
      }
      const int sig = sigtimedwait(&set, nullptr, &tick);
      const bool late = Clock::now() > g_deadline + std::chrono::seconds(60);
      if (sig > 0 || late) {
        g_abort = true;
        std::fprintf(stderr, "dem-fault-load-bench: %s: killing every child\n",
                     sig > 0 ? "signal" : "the run did not end within --timeout + 60 s");
        dem::bench::ChildRegistry::instance().kill_all();
        if (!keep_) {
          std::error_code ec;
          fs::remove_all(dir_, ec);
        }
        std::fflush(nullptr);
        ::_exit(3);
      }
    }
  }
  fs::path dir_;
  bool keep_;
  std::mutex mu_;
  std::condition_variable cv_;
  bool stop_ = false;
  std::thread thread_;
};

std::vector<std::string> worker_argv(const Options& o, const std::string& name) {
  return {o.worker_bin, "--server", g_address, "--threads", "1", "--name", name, "--checkpoint-interval", "1"};
}

int run(const Options& o) {
  const Clock::time_point t_start = Clock::now();
  g_deadline = t_start + std::chrono::milliseconds(static_cast<long>(o.timeout_s * 1000));

  // 1. References, in-process.
  std::vector<Reference> refs(o.variants);
  for (int v = 0; v < o.variants; ++v) {
    const dem::JobSpec spec = make_spec(o, v);
    refs[v].wire = dem::wire::to_proto(spec);
    dem::JobEvents ev;
    long seq = 0;
    ev.on_sample = [&](const dem::TriaxialSample& s) { refs[v].samples.push_back(dem::wire::to_proto(s, ++seq)); };
    const Clock::time_point t = Clock::now();
    const dem::JobOutcome out = dem::run_job(spec, ev);
    refs[v].wall_s = ms_since(t) / 1000.0;
    if (!out.triaxial || out.triaxial->samples.size() != refs[v].samples.size())
      throw std::runtime_error("reference " + std::to_string(v) + ": on_sample and the result disagree");
    std::fprintf(stderr, "reference %d: rd %.2f, %zu samples, %.2f s on 1 thread\n", v, spec.rd,
                 refs[v].samples.size(), refs[v].wall_s);
  }
  if (past_deadline()) throw std::runtime_error("--timeout passed during the references");

  // 2. Server and workers.
  dem::bench::TempDir tmp("dem-fault-load-bench");
  if (o.keep) tmp.keep();
  const fs::path dir = tmp.path();
  // SIGINT/SIGTERM go to the watchdog from now on (every thread started below inherits the mask).
  sigset_t block;
  sigemptyset(&block);
  sigaddset(&block, SIGINT);
  sigaddset(&block, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &block, nullptr);
  Watchdog watchdog(dir, o.keep);

  const int port = dem::bench::free_loopback_port();
  const std::string listen = "127.0.0.1:" + std::to_string(port);
  const std::vector<std::string> server_extra{"--lease-timeout-ms", std::to_string(o.lease_timeout_ms)};
  const fs::path db = dir / "jobs.db";
  int server_starts = 0;
  auto start_server = [&]() {
    ++server_starts;
    return std::make_unique<dem::bench::ServerProcess>(
        o.server_bin, listen, db, dir / ("server" + std::to_string(server_starts) + ".out"), server_extra);
  };
  std::unique_ptr<dem::bench::ServerProcess> server = start_server();
  g_address = server->address();
  std::vector<std::unique_ptr<dem::bench::ChildProcess>> workers;
  std::vector<std::string> worker_names;
  for (int w = 1; w <= o.workers; ++w) {
    const std::string name = "w" + std::to_string(w);
    workers.push_back(std::make_unique<dem::bench::ChildProcess>(worker_argv(o, name), dir / (name + ".out"),
                                                                 dir / (name + ".log")));
    worker_names.push_back(name);
  }

  // 3. Load: submitters and watchers.
  Accepted acc;
  acc.ids.assign(o.submits, 0);
  std::vector<SubmitStats> sstats(o.clients);
  std::vector<WatchResult> wres(o.watchers);
  OpenStreams streams;
  std::atomic<int> next{0}, done{0};
  std::vector<std::thread> submitters, watchers;
  struct JoinAll {
    std::vector<std::thread>& a;
    std::vector<std::thread>& b;
    OpenStreams& s;
    JoinAll(std::vector<std::thread>& a_, std::vector<std::thread>& b_, OpenStreams& s_) : a(a_), b(b_), s(s_) {}
    ~JoinAll() {
      g_abort = true;  // only reached here on an exception: every loop ends
      s.cancel_all();
      for (auto* v : {&a, &b})
        for (std::thread& t : *v)
          if (t.joinable()) t.join();
    }
  };
  std::optional<JoinAll> join_on_error(std::in_place, submitters, watchers, streams);
  for (int i = 0; i < o.watchers; ++i)
    watchers.emplace_back([&, i] { watcher(i, o, refs, acc, streams, wres[i]); });
  const Clock::time_point t_load = Clock::now();
  for (int c = 0; c < o.clients; ++c)
    submitters.emplace_back([&, c] { submit_client(c, o, refs, t_load, next, done, acc, sstats[c]); });

  // 4. Faults, driven by the submit count.
  std::string killed_worker_job = "none";
  double worker_kill_at_s = -1, server_kill_at_s = -1, down_ms = 0, server_back_at_s = -1;
  int submits_at_worker_kill = -1, submits_at_server_kill = -1;
  bool worker_killed = false, server_killed = false;
  std::string restart_error;
  auto jobs_stub = [&]() { return v1::JobService::NewStub(dem::bench::channel(g_address)); };
  // How long after the restarted server listens the workers report again: the running jobs' stored
  // samples first grow (polled every 20 ms for at most 30 s; -1: not seen).
  std::atomic<double> workers_back_ms{-1};
  std::thread reporting_probe;
  struct JoinProbe {  // also when the load throws: a joinable thread must not be destroyed
    std::thread& t;
    ~JoinProbe() {
      if (t.joinable()) t.join();
    }
  } join_probe{reporting_probe};
  // The running jobs (one page of up to 1,000), or nullopt when the call fails.
  const auto running_jobs = [&](v1::JobService::Stub& stub,
                                milliseconds timeout) -> std::optional<v1::ListJobsResponse> {
    v1::ListJobsRequest req;
    req.set_state(v1::JOB_STATE_RUNNING);
    req.set_page_size(1000);
    v1::ListJobsResponse resp;
    grpc::ClientContext ctx;
    ctx.set_deadline(rpc_deadline(timeout));
    if (!stub.ListJobs(&ctx, req, &resp).ok()) return std::nullopt;
    return resp;
  };
  // What the workers have told the server about the running jobs: each one's id, samples and progress
  // step. It changes when a worker reports, completes or leases (a job in a preparation stage has no
  // samples yet, only progress); empty when the server does not answer.
  using Signature = std::vector<std::array<std::int64_t, 3>>;
  const auto running_signature = [&](v1::JobService::Stub& stub) -> std::optional<Signature> {
    const std::optional<v1::ListJobsResponse> running = running_jobs(stub, milliseconds(2000));
    if (!running) return std::nullopt;
    Signature sig;
    for (const v1::Job& j : running->jobs())
      if (!(worker_killed && j.worker() == "w1"))  // SIGKILLed: its job waits for its lease to expire
        sig.push_back({j.id(), j.sample_count(), j.progress().step()});
    return sig;
  };
  while (done < o.submits && !past_deadline()) {
    if (!worker_killed && done >= o.submits / 3) {
      worker_killed = true;
      submits_at_worker_kill = done;
      // Which job w1 holds, for the record.
      try {
        auto stub = jobs_stub();
        if (const std::optional<v1::ListJobsResponse> running = running_jobs(*stub, milliseconds(5000))) {
          for (const v1::Job& j : running->jobs())
            if (j.worker() == "w1")
              killed_worker_job = std::to_string(j.id()) + " (" + j.progress().stage() + ", " +
                                  std::to_string(j.sample_count()) + " samples)";
        }
      } catch (...) {
      }
      workers[0]->kill_now();
      worker_kill_at_s = ms_since(t_load) / 1000;
      std::fprintf(stderr, "t=%.2f s: SIGKILL w1 after %d submits (it held job %s)\n", worker_kill_at_s,
                   submits_at_worker_kill, killed_worker_job.c_str());
    }
    if (!server_killed && done >= 2 * o.submits / 3) {
      server_killed = true;
      submits_at_server_kill = done;
      const Clock::time_point t_kill = Clock::now();
      server->process().kill_now();
      server_kill_at_s = ms_since(t_load) / 1000;
      server.reset();
      std::fprintf(stderr, "t=%.2f s: SIGKILL dem-server after %d submits\n", server_kill_at_s, submits_at_server_kill);
      std::this_thread::sleep_for(milliseconds(o.down_ms));
      for (int attempt = 0; !server && !past_deadline(); ++attempt) {
        try {
          server = start_server();
        } catch (const std::exception& e) {
          restart_error = e.what();
          std::fprintf(stderr, "restart %d failed: %s\n", attempt + 1, e.what());
          if (attempt >= 20) throw;
          std::this_thread::sleep_for(milliseconds(250));
        }
      }
      if (!server) throw std::runtime_error("the server could not be restarted: " + restart_error);
      down_ms = ms_since(t_kill);
      server_back_at_s = ms_since(t_load) / 1000;
      reporting_probe = std::thread([&, t_back = Clock::now()] {
        auto stub = jobs_stub();
        std::optional<Signature> before;
        while (!before && ms_since(t_back) < 30000) before = running_signature(*stub);
        if (!before) return;
        // Every job running at the restart has heard from its worker: its entry changed or it ended.
        std::set<std::int64_t> waiting;
        for (const auto& e : *before) waiting.insert(e[0]);
        // None running (the workers between jobs): the first lease is the first worker talking.
        while (waiting.empty() && ms_since(t_back) < 30000) {
          if (const std::optional<Signature> now = running_signature(*stub); now && !now->empty()) {
            workers_back_ms = ms_since(t_back);
            return;
          }
          std::this_thread::sleep_for(milliseconds(20));
        }
        while (!waiting.empty() && ms_since(t_back) < 30000) {
          if (const std::optional<Signature> now = running_signature(*stub)) {
            std::set<std::int64_t> still;
            for (const auto& e : *now)
              if (waiting.count(e[0]) && std::find(before->begin(), before->end(), e) != before->end()) still.insert(e[0]);
            for (const std::int64_t id : waiting)
              if (!still.count(id))
                std::fprintf(stderr, "t=%.2f s: job %lld heard from its worker %.0f ms after the restart\n",
                             ms_since(t_load) / 1000, static_cast<long long>(id), ms_since(t_back));
            waiting = std::move(still);
          }
          if (waiting.empty()) workers_back_ms = ms_since(t_back);
          std::this_thread::sleep_for(milliseconds(20));
        }
      });
      std::fprintf(stderr, "t=%.2f s: dem-server back on %s after %.0f ms\n", ms_since(t_load) / 1000,
                   server->address().c_str(), down_ms);
    }
    if (worker_killed && o.worker_restart_ms >= 0 && workers[0]->pid() < 0 && worker_names.size() == (size_t)o.workers &&
        ms_since(t_load) / 1000 >= worker_kill_at_s + o.worker_restart_ms / 1000.0) {
      workers[0] = std::make_unique<dem::bench::ChildProcess>(worker_argv(o, "w1r"), dir / "w1r.out", dir / "w1r.log");
      worker_names.push_back("w1r");
      std::fprintf(stderr, "t=%.2f s: worker w1r started\n", ms_since(t_load) / 1000);
    }
    std::this_thread::sleep_for(milliseconds(5));
  }
  for (std::thread& t : submitters) t.join();
  if (reporting_probe.joinable()) reporting_probe.join();
  const double submit_wall_s = ms_since(t_load) / 1000;
  std::fprintf(stderr, "t=%.2f s: %d submits done, %d accepted\n", submit_wall_s, done.load(), acc.count);
  if (worker_killed && o.worker_restart_ms >= 0 && workers[0]->pid() < 0 &&
      worker_names.size() == static_cast<std::size_t>(o.workers)) {
    // The submits ended before the restart was due.
    const double wait = worker_kill_at_s + o.worker_restart_ms / 1000.0 - ms_since(t_load) / 1000;
    if (wait > 0) std::this_thread::sleep_for(milliseconds(static_cast<long>(wait * 1000)));
    workers[0] = std::make_unique<dem::bench::ChildProcess>(worker_argv(o, "w1r"), dir / "w1r.out", dir / "w1r.log");
    worker_names.push_back("w1r");
  }

  // 5. Wait (bounded) until every job is terminal.
  auto stub = jobs_stub();
  std::vector<v1::Job> jobs;
  Clock::time_point t_last_report = Clock::now();
  std::string list_error;
  for (;;) {
    // Cheap: is any job of the sweep still waiting, queued or running?
    bool any_open = false;
    list_error.clear();
    for (v1::JobState state : {v1::JOB_STATE_RUNNING, v1::JOB_STATE_QUEUED, v1::JOB_STATE_WAITING}) {
      v1::ListJobsRequest req;
      req.set_sweep("fault-load");
      req.set_state(state);
      req.set_page_size(1);
      v1::ListJobsResponse resp;
      grpc::ClientContext ctx;
      ctx.set_deadline(rpc_deadline(milliseconds(10000)));
      const grpc::Status st = stub->ListJobs(&ctx, req, &resp);
      if (!st.ok()) list_error = "ListJobs: " + st.error_message();
      any_open = any_open || !st.ok() || resp.jobs_size() > 0;
      if (any_open) break;
    }
    if (!any_open) break;
    if (past_deadline()) break;
    if (ms_since(t_last_report) > 15000) {
      t_last_report = Clock::now();
      long open = 0, running = 0;
      try {
        jobs = list_jobs(*stub);
      } catch (const std::exception& e) {
        list_error = e.what();
      }
      for (const v1::Job& j : jobs) {
        open += !terminal(j.state());
        running += j.state() == v1::JOB_STATE_RUNNING;
      }
      std::fprintf(stderr, "t=%.0f s: %zu jobs, %ld not finished (%ld running)%s\n", ms_since(t_load) / 1000,
                   jobs.size(), open, running, list_error.empty() ? "" : (" " + list_error).c_str());
    }
    for (std::size_t i = 0; i < o.workers + 1u; ++i) {
      if (i < workers.size() && workers[i]->pid() > 0 && !workers[i]->running())
        std::fprintf(stderr, "worker %zu exited (status %d)\n", i + 1, workers[i]->status());
    }
    std::this_thread::sleep_for(milliseconds(1000));
  }
  const double jobs_wall_s = ms_since(t_load) / 1000;
  const bool timed_out = past_deadline();
  for (int attempt = 0;; ++attempt) {
    try {
      jobs = list_jobs(*stub);
      break;
    } catch (const std::exception& e) {
      if (attempt >= 10) throw;
      std::this_thread::sleep_for(milliseconds(500));
    }
  }
  // Watchers end with their jobs; give them a few seconds, then cancel what is left.
  const Clock::time_point watch_end = Clock::now() + std::chrono::seconds(timed_out ? 0 : 20);
  for (;;) {
    bool all = true;
    for (const WatchResult& r : wres) all = all && r.finished;
    if (all || Clock::now() > watch_end) break;
    std::this_thread::sleep_for(milliseconds(100));
  }
  streams.cancel_all();
  g_abort = true;  // watchers still reconnecting stop now
  for (std::thread& t : watchers) t.join();
  g_abort = false;
  join_on_error.reset();  // (joins nothing now)
  g_abort = false;

  // 6. Accounting over the database: every job, every sample.
  long succeeded = 0, failed = 0, cancelled = 0, unfinished = 0, attempts_over_1 = 0;
  long expected = 0, stored = 0, lost = 0, dup_or_gap = 0, mismatched = 0, count_field_wrong = 0;
  long results_errors = 0;
  std::vector<std::string> problems;
  std::map<std::string, long> by_worker;
  std::string leased_again;  // their ids, to compare with the job the SIGKILLed worker held
  for (const v1::Job& j : jobs) {
    by_worker[j.worker()]++;
    if (j.attempt() > 1) {
      ++attempts_over_1;
      leased_again += (leased_again.empty() ? "" : ", ") + std::to_string(j.id());
    }
    switch (j.state()) {
      case v1::JOB_STATE_SUCCEEDED: ++succeeded; break;
      case v1::JOB_STATE_FAILED:
        ++failed;
        if (problems.size() < 10) problems.push_back("job " + std::to_string(j.id()) + " failed: " + j.error());
        break;
      case v1::JOB_STATE_CANCELLED: ++cancelled; break;
      default:
        ++unfinished;
        if (problems.size() < 10)
          problems.push_back("job " + std::to_string(j.id()) + " not finished: state " + std::to_string(j.state()) +
                             ", attempt " + std::to_string(j.attempt()) + ", worker " + j.worker());
    }
    if (j.state() != v1::JOB_STATE_SUCCEEDED) continue;
    const int v = variant_of(refs, j.spec());
    if (v < 0) {
      problems.push_back("job " + std::to_string(j.id()) + ": spec of no reference");
      continue;
    }
    const std::vector<v1::Sample>& ref = refs[v].samples;
    expected += static_cast<long>(ref.size());
    v1::GetResultsRequest req;
    req.set_id(j.id());
    v1::GetResultsResponse resp;
    grpc::Status st;
    for (int attempt = 0; attempt < 5; ++attempt) {
      grpc::ClientContext ctx;
      ctx.set_deadline(rpc_deadline(milliseconds(30000)));
      st = stub->GetResults(&ctx, req, &resp);
      if (st.ok() || !retryable(st)) break;
      std::this_thread::sleep_for(milliseconds(200));
    }
    if (!st.ok()) {
      ++results_errors;
      lost += static_cast<long>(ref.size());
      if (problems.size() < 10)
        problems.push_back("GetResults " + std::to_string(j.id()) + ": " + st.error_message());
      continue;
    }
    std::int64_t last = 0;
    long distinct = 0, dg = 0, mm = 0;
    for (const v1::Sample& s : resp.samples()) {
      if (s.seq() != last + 1) ++dg;
      if (s.seq() > last) {
        ++distinct;
        last = s.seq();
      }
      const std::size_t i = static_cast<std::size_t>(s.seq() - 1);
      if (s.seq() < 1 || i >= ref.size() || !same_sample(s, ref[i])) ++mm;
    }
    stored += resp.samples_size();
    if (distinct < static_cast<long>(ref.size())) lost += static_cast<long>(ref.size()) - distinct;
    dup_or_gap += dg;
    mismatched += mm;
    if (resp.job().sample_count() != resp.samples_size()) ++count_field_wrong;
    if ((dg || mm || distinct != static_cast<long>(ref.size())) && problems.size() < 10)
      problems.push_back("job " + std::to_string(j.id()) + " (attempt " + std::to_string(j.attempt()) + ", worker " +
                         j.worker() + "): " + std::to_string(resp.samples_size()) + " samples stored, " +
                         std::to_string(ref.size()) + " expected, " + std::to_string(dg) + " dup/gap, " +
                         std::to_string(mm) + " differ from the reference");
  }

  // Watchers.
  int watchers_complete = 0;
  long watch_dup = 0, watch_gaps = 0, watch_mismatch = 0, watch_failed_calls = 0, watch_broken = 0;
  for (const WatchResult& r : wres) {
    if (r.complete(refs)) {
      ++watchers_complete;
    } else if (problems.size() < 20) {
      problems.push_back("watcher of job " + std::to_string(r.job) + ": " + std::to_string(r.samples) + " samples, " +
                         std::to_string(r.duplicates) + " dup, " + std::to_string(r.gaps) + " gaps, " +
                         std::to_string(r.mismatches) + " differ, final state " + std::to_string(r.final_state) +
                         (r.ended ? "" : ", did not end") + ", last error: " + r.last_error);
    }
    watch_dup += r.duplicates;
    watch_gaps += r.gaps;
    watch_mismatch += r.mismatches;
    watch_failed_calls += r.failed_calls;
    watch_broken += r.broken_streams;
  }

  // Submits.
  SubmitStats all;
  for (const SubmitStats& s : sstats) {
    all.latency_ms.insert(all.latency_ms.end(), s.latency_ms.begin(), s.latency_ms.end());
    all.with_retry_ms.insert(all.with_retry_ms.end(), s.with_retry_ms.begin(), s.with_retry_ms.end());
    all.retries += s.retries;
    all.retried_submits += s.retried_submits;
    all.rejected += s.rejected;
    all.gave_up += s.gave_up;
    for (const auto& [code, n] : s.retry_codes) all.retry_codes[code] += n;
    if (s.first_retry_s >= 0 && (all.first_retry_s < 0 || s.first_retry_s < all.first_retry_s))
      all.first_retry_s = s.first_retry_s;
    if (s.last_retry_s > all.last_retry_s) {
      all.last_retry_s = s.last_retry_s;
      all.last_retry_error = s.last_retry_error;
    }
    if (all.first_error.empty()) all.first_error = s.first_error;
  }
  if (all.rejected && problems.size() < 20) problems.push_back("submit rejected: " + all.first_error);
  const long accepted = static_cast<long>(all.latency_ms.size());
  const long in_db = static_cast<long>(jobs.size());
  const double max_lat = all.latency_ms.empty() ? 0 : *std::max_element(all.latency_ms.begin(), all.latency_ms.end());
  const double max_retry =
      all.with_retry_ms.empty() ? 0 : *std::max_element(all.with_retry_ms.begin(), all.with_retry_ms.end());

  // 7. Stop everything (SIGTERM, bounded), then report.
  int worker_exit_not_clean = 0;
  for (auto& w : workers)
    if (w->pid() > 0 && !w->stop(std::chrono::seconds(15))) ++worker_exit_not_clean;
  const bool server_clean = server->process().stop(std::chrono::seconds(15));
  std::string workers_json;
  for (const auto& [name, n] : by_worker)
    workers_json += (workers_json.empty() ? "" : ", ") + std::string("\"") + json_escape(name) + "\": " + std::to_string(n);
  std::string codes_json;
  for (const auto& [code, n] : all.retry_codes)
    codes_json += (codes_json.empty() ? "\"" : ", \"") + std::to_string(code) + "\": " + std::to_string(n);
  std::string problems_json;
  for (const std::string& p : problems) problems_json += (problems_json.empty() ? "\"" : ", \"") + json_escape(p) + "\"";
  std::string refs_json;
  std::string ref_wall_json;
  for (const Reference& r : refs) {
    refs_json += (refs_json.empty() ? "" : ", ") + std::to_string(r.samples.size());
    char b[32];
    std::snprintf(b, sizeof b, "%.2f", r.wall_s);
    ref_wall_json += (ref_wall_json.empty() ? "" : ", ") + std::string(b);
  }

  const bool ok = !timed_out && lost == 0 && dup_or_gap == 0 && mismatched == 0 && unfinished == 0 && failed == 0 &&
                  cancelled == 0 && results_errors == 0 && count_field_wrong == 0 && all.rejected == 0 &&
                  all.gave_up == 0 && watchers_complete == o.watchers && accepted + all.gave_up + all.rejected == o.submits &&
                  in_db >= accepted;
  std::printf(
      "{\"ok\": %s, \"submits\": %d, \"rate\": %.1f, \"clients\": %d, \"watchers\": %d, \"workers\": %d, \"elements\": %d, "
      "\"variants\": %d, \"reference_samples\": [%s], \"reference_wall_s\": [%s], \"accepted\": %ld, \"submit_retries\": %ld, \"submit_retry_codes\": {%s}, \"submit_retries_from_s\": %.2f, \"submit_retries_to_s\": %.2f, \"submit_last_retry_error\": \"%s\", "
      "\"retried_submits\": %ld, \"rejected\": %ld, \"gave_up\": %ld, \"jobs_in_db\": %ld, "
      "\"stored_without_reply\": %ld, \"succeeded\": %ld, \"failed\": %ld, \"cancelled\": %ld, \"unfinished\": %ld, "
      "\"jobs_leased_more_than_once\": %ld, \"jobs_leased_more_than_once_ids\": [%s], \"jobs_by_worker\": {%s}, \"samples_expected\": %ld, "
      "\"samples_stored\": %ld, \"samples_lost\": %ld, \"seq_dup_or_gap\": %ld, \"samples_differing\": %ld, "
      "\"sample_count_wrong\": %ld, \"watchers_complete\": %d, \"watch_broken_streams\": %ld, \"watch_failed_calls\": %ld, \"watch_dup\": %ld, "
      "\"watch_gaps\": %ld, \"watch_differing\": %ld, \"submit_p50_ms\": %.2f, \"submit_p99_ms\": %.2f, "
      "\"submit_max_ms\": %.2f, \"submit_with_retries_max_ms\": %.1f, \"submit_jobs_per_s\": %.1f, "
      "\"finished_jobs_per_s\": %.2f, \"worker_kill\": {\"at_s\": %.2f, \"after_submits\": %d, \"job\": \"%s\", "
      "\"restarted_as\": \"%s\"}, \"server_kill\": {\"at_s\": %.2f, \"after_submits\": %d, \"down_ms\": %.0f, \"back_at_s\": %.2f, \"workers_reporting_after_ms\": %.0f}, "
      "\"lease_timeout_ms\": %ld, \"submit_wall_s\": %.2f, \"jobs_wall_s\": %.1f, \"wall_s\": %.1f, "
      "\"timed_out\": %s, \"exit_not_clean\": %d, \"problems\": [%s]}\n",
      ok ? "true" : "false", o.submits, o.rate, o.clients, o.watchers, o.workers, o.elements, o.variants, refs_json.c_str(), ref_wall_json.c_str(),
      accepted, all.retries, codes_json.c_str(), all.first_retry_s, all.last_retry_s,
      json_escape(all.last_retry_error).c_str(), all.retried_submits, all.rejected, all.gave_up, in_db, in_db - accepted, succeeded,
      failed, cancelled, unfinished, attempts_over_1, leased_again.c_str(), workers_json.c_str(), expected, stored, lost, dup_or_gap,
      mismatched, count_field_wrong, watchers_complete, watch_broken, watch_failed_calls, watch_dup, watch_gaps, watch_mismatch,
      percentile(all.latency_ms, 0.50), percentile(all.latency_ms, 0.99), max_lat, max_retry,
      accepted / std::max(1e-9, submit_wall_s), succeeded / std::max(1e-9, jobs_wall_s), worker_kill_at_s,
      submits_at_worker_kill, json_escape(killed_worker_job).c_str(), o.worker_restart_ms >= 0 ? "w1r" : "",
      server_kill_at_s, submits_at_server_kill, down_ms, server_back_at_s, workers_back_ms.load(), o.lease_timeout_ms,
      submit_wall_s, jobs_wall_s,
      ms_since(t_start) / 1000, timed_out ? "true" : "false", worker_exit_not_clean + (server_clean ? 0 : 1),
      problems_json.c_str());
  std::fflush(stdout);
  if (!ok) {
    std::fprintf(stderr, "dem-fault-load-bench: checks failed; logs in %s%s\n", dir.c_str(),
                 o.keep ? "" : " (removed; --keep keeps them)");
  }
  return ok ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"dem-fault-load-bench: load and faults (SIGKILL of a worker and of the server) on loopback"};
  Options o;
  app.add_option("--server-bin", o.server_bin, "dem-server executable")->check(CLI::ExistingFile)->capture_default_str();
  app.add_option("--worker-bin", o.worker_bin, "dem-worker executable")->check(CLI::ExistingFile)->capture_default_str();
  app.add_option("--submits", o.submits, "jobs to submit")->check(CLI::Range(3, 100'000))->capture_default_str();
  app.add_option("--rate", o.rate, "submits per second in all (paced); 0: as fast as the clients go")
      ->check(CLI::Range(0.0, 1e6))
      ->capture_default_str();
  app.add_option("--clients", o.clients, "concurrent submitting clients")->check(CLI::Range(1, 256))->capture_default_str();
  app.add_option("--watchers", o.watchers, "watchers, one per job spread over the submits")
      ->check(CLI::Range(0, 1000))
      ->capture_default_str();
  app.add_option("--workers", o.workers, "dem-worker processes (1 thread each)")->check(CLI::Range(1, 16))->capture_default_str();
  app.add_option("--variants", o.variants, "distinct specs (different RD)")->check(CLI::Range(1, 16))->capture_default_str();
  app.add_option("--elements", o.elements, "elements per job")->check(CLI::Range(10, 1000))->capture_default_str();
  app.add_option("--final-strain", o.final_strain, "final axial strain of each job [%]")
      ->check(CLI::Range(0.05, 20.0))
      ->capture_default_str();
  app.add_option("--n-min", o.n_min, "porosity bound n_min given to every job")->capture_default_str();
  app.add_option("--n-max", o.n_max, "porosity bound n_max given to every job")->capture_default_str();
  app.add_option("--seed", o.seed, "sample seed of every job")->capture_default_str();
  app.add_option("--timeout", o.timeout_s, "bound on the whole run [s]")->check(CLI::Range(10.0, 86400.0))->capture_default_str();
  app.add_option("--lease-timeout-ms", o.lease_timeout_ms, "dem-server --lease-timeout-ms")
      ->check(CLI::Range(1000L, 600'000L))
      ->capture_default_str();
  app.add_option("--down-ms", o.down_ms, "how long the server stays down after its SIGKILL [ms]")
      ->check(CLI::Range(0L, 60'000L))
      ->capture_default_str();
  app.add_option("--worker-restart-ms", o.worker_restart_ms, "restart the killed worker (as w1r) after this [ms]; -1: never")
      ->check(CLI::Range(-1L, 600'000L))
      ->capture_default_str();
  app.add_flag("--keep", o.keep, "keep the temporary folder (database, logs)");
  CLI11_PARSE(app, argc, argv);
  if (o.watchers > o.submits) {
    std::fprintf(stderr, "dem-fault-load-bench: --watchers = %d: allowed at most --submits\n", o.watchers);
    return 2;
  }
  try {
    return run(o);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "dem-fault-load-bench: %s\n", e.what());
    return 3;
  }
}
