#pragma once
// Wakes whoever waits on a job (WatchJob streams) or on the queue (Lease long polls). Holds no data:
// a waiter notes a version, reads the store, and sleeps until the version moves (or a timeout).
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <unordered_map>
#include <vector>

namespace dem::server {

class SampleHub {
 public:
  using Clock = std::chrono::steady_clock;

  /// Current version of a job's change counter (0 before any change).
  std::uint64_t version(std::int64_t job) const;
  /// Called after a change to these jobs has been committed.
  void notify(const std::vector<std::int64_t>& jobs);
  /// Waits until job's version differs from `seen`, the timeout passes or shutdown. Returns false
  /// once shut down.
  bool wait(std::int64_t job, std::uint64_t seen, std::chrono::milliseconds timeout) const;

  /// The queue's change counter: moves when a job becomes QUEUED.
  std::uint64_t queue_version() const;
  void notify_queue();
  /// Waits until the queue version differs from `seen`, `deadline` or shutdown. False once shut down.
  bool wait_queue(std::uint64_t seen, Clock::time_point deadline) const;

  /// Wakes every waiter for good.
  void shutdown();
  bool is_shut_down() const;

 private:
  mutable std::mutex mu_;
  mutable std::condition_variable cv_;
  std::unordered_map<std::int64_t, std::uint64_t> versions_;
  std::uint64_t queue_version_ = 0;
  bool shut_down_ = false;
};

}  // namespace dem::server
