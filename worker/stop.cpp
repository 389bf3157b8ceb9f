#include "stop.hpp"

#include <grpcpp/client_context.h>
#include <signal.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <ctime>
#include <string>

#include "log.hpp"

namespace dem::worker {

void StopSource::request_stop() {
  std::lock_guard<std::mutex> lock(mutex_);
  stop_.store(true, std::memory_order_release);
  for (grpc::ClientContext* ctx : contexts_) ctx->TryCancel();
  cv_.notify_all();
}

bool StopSource::sleep_for(std::chrono::milliseconds d) {
  std::unique_lock<std::mutex> lock(mutex_);
  cv_.wait_for(lock, d, [this] { return stop_requested(); });
  return !stop_requested();
}

StopSource::CancelOnStop::CancelOnStop(StopSource& stop, grpc::ClientContext* ctx) : stop_(stop), ctx_(ctx) {
  std::lock_guard<std::mutex> lock(stop_.mutex_);
  stop_.contexts_.insert(ctx_);
  if (stop_.stop_requested()) ctx_->TryCancel();
}

StopSource::CancelOnStop::~CancelOnStop() {
  std::lock_guard<std::mutex> lock(stop_.mutex_);
  stop_.contexts_.erase(ctx_);
}

namespace {
sigset_t stop_signals() {
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGINT);
  sigaddset(&set, SIGTERM);
  return set;
}
}  // namespace

SignalWatcher::SignalWatcher(StopSource& stop) : stop_(stop) {
  const sigset_t set = stop_signals();
  pthread_sigmask(SIG_BLOCK, &set, nullptr);
  thread_ = std::thread([this] {
    const sigset_t watched = stop_signals();
    const timespec tick{0, 200'000'000};  // to notice quit_
    while (!quit_.load()) {
      const int sig = sigtimedwait(&watched, nullptr, &tick);
      if (sig < 0) continue;  // EAGAIN (tick) or EINTR
      if (signal_.load() == 0) {
        signal_.store(sig);
        log_line(std::string("received ") + (sig == SIGTERM ? "SIGTERM" : "SIGINT") +
                 ": stopping (a running job is checkpointed and handed back to the server; one more signal "
                 "exits at once)");
        stop_.request_stop();
      } else {
        log_line("second signal: exiting now");
        std::_Exit(128 + sig);
      }
    }
  });
}

SignalWatcher::~SignalWatcher() {
  quit_.store(true);
  if (thread_.joinable()) thread_.join();
}

}  // namespace dem::worker
