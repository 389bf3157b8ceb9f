#include "lease_loop.hpp"

#include <chrono>
#include <limits>

#include "backoff.hpp"
#include "channel.hpp"
#include "log.hpp"

namespace dem::worker {

std::shared_ptr<grpc::Channel> make_channel(const std::string& target, const ChannelSecurity& security) {
  return wire::make_service_channel(target, security, wire::kMaxReconnectBackoffMs);
}

LeaseLoop::LeaseLoop(std::shared_ptr<v1::WorkerService::StubInterface> stub, WorkerOptions options, StopSource& stop,
                     RunnerSettings settings)
    : stub_(std::move(stub)), options_(std::move(options)), stop_(stop), settings_(settings) {}

int LeaseLoop::run() {
  using namespace std::chrono;
  constexpr milliseconds kMinPoll{100};      // a server answering "no job" at once: no busy loop
  constexpr milliseconds kDeadlineSlack{10000};  // on top of wait_ms for the long poll's deadline
  Backoff backoff;
  RunnerSettings settings = settings_;
  settings.checkpoint_interval = std::chrono::seconds(options_.checkpoint_interval_s);
  JobRunner runner(*stub_, options_.threads, stop_, settings);
  int failures = 0;
  grpc::StatusCode last_code = grpc::StatusCode::OK;
  auto last_log = steady_clock::now() - hours(1);

  log_line("worker " + options_.name + " started: server " + options_.server + ", " +
           std::to_string(options_.threads) + " threads" +
           (options_.max_jobs > 0 ? ", at most " + std::to_string(options_.max_jobs) + " jobs" : std::string()));
  while (!stop_.stop_requested()) {
    v1::LeaseRequest req;
    req.set_worker(options_.name);
    req.set_threads(options_.threads);
    req.set_wait_ms(options_.lease_wait_ms);
    v1::LeaseResponse resp;
    grpc::Status status;
    const auto t0 = steady_clock::now();
    {
      grpc::ClientContext ctx;
      ctx.set_deadline(system_clock::now() + milliseconds(options_.lease_wait_ms) + kDeadlineSlack);
      if (failures > 0) wire::wait_for_server(ctx);
      StopSource::CancelOnStop cancel_on_stop(stop_, &ctx);
      status = stub_->Lease(&ctx, req, &resp);
    }
    if (stop_.stop_requested()) break;
    if (!status.ok()) {
      ++failures;
      const milliseconds delay = backoff.next();
      // Every failure while they are few, then one line per change of code or per 30 s.
      const auto now = steady_clock::now();
      if (failures <= 3 || status.error_code() != last_code || now - last_log >= seconds(30)) {
        log_line("Lease failed (" + std::to_string(failures) + (failures == 1 ? " time" : " times") + " in a row): " +
                 status_text(status) + "; retrying in " + std::to_string(delay.count()) + " ms");
        last_log = now;
      }
      last_code = status.error_code();
      stop_.sleep_for(delay);
      continue;
    }
    if (failures > 0) log_line("server " + options_.server + " reachable again");
    failures = 0;
    last_code = grpc::StatusCode::OK;
    backoff.reset();
    if (!resp.has_job()) {
      const auto took = duration_cast<milliseconds>(steady_clock::now() - t0);
      if (took < kMinPoll) stop_.sleep_for(kMinPoll - took);
      continue;
    }
    // A dropped job (lease lost, e.g. the server went down) does not count: it is not done.
    if (runner.run(resp).end == JobEnd::Dropped) continue;
    ++jobs_;
    if (options_.max_jobs > 0 && jobs_ >= options_.max_jobs) {
      log_line("done: " + std::to_string(jobs_) + " jobs (--max-jobs)");
      return 0;
    }
  }
  log_line("stopped after " + std::to_string(jobs_) + " jobs");
  return 0;
}

}  // namespace dem::worker
