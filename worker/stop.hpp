#pragma once
// Stopping the worker: a flag raised once (SIGTERM/SIGINT, or a test), interruptible sleeps, and
// gRPC calls cancelled when it is raised (so that a long-poll Lease returns at once).
//
// Signals are never handled in a signal handler: SignalWatcher blocks SIGINT/SIGTERM in the process
// (create it before any other thread, so that every thread inherits the mask) and a thread of its own
// waits for them with sigtimedwait, then calls StopSource::request_stop in ordinary thread context.
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <set>
#include <thread>

namespace grpc {
class ClientContext;
}

namespace dem::worker {

class StopSource {
 public:
  bool stop_requested() const noexcept { return stop_.load(std::memory_order_acquire); }
  /// Raises the flag, wakes every sleep_for and TryCancels every registered context. Idempotent.
  void request_stop();
  /// Sleeps for `d` or until stop is requested; returns true when not stopped.
  bool sleep_for(std::chrono::milliseconds d);

  /// While alive, request_stop() cancels `ctx` (and cancels it at once if already stopped).
  class CancelOnStop {
   public:
    CancelOnStop(StopSource& stop, grpc::ClientContext* ctx);
    ~CancelOnStop();
    CancelOnStop(const CancelOnStop&) = delete;
    CancelOnStop& operator=(const CancelOnStop&) = delete;

   private:
    StopSource& stop_;
    grpc::ClientContext* ctx_;
  };

 private:
  std::atomic<bool> stop_{false};
  std::mutex mutex_;
  std::condition_variable cv_;
  std::set<grpc::ClientContext*> contexts_;
};

class SignalWatcher {
 public:
  /// Blocks SIGINT and SIGTERM in the calling thread (and so in threads created after) and starts
  /// the watching thread. A first signal calls stop.request_stop(); a second one ends the process at
  /// once (exit status 128 + signal).
  explicit SignalWatcher(StopSource& stop);
  ~SignalWatcher();
  SignalWatcher(const SignalWatcher&) = delete;
  SignalWatcher& operator=(const SignalWatcher&) = delete;

  /// The first signal received, 0 if none.
  int signal_received() const noexcept { return signal_.load(); }

 private:
  StopSource& stop_;
  std::atomic<bool> quit_{false};
  std::atomic<int> signal_{0};
  std::thread thread_;
};

}  // namespace dem::worker
