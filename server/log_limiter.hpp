#pragma once
// A rate limit for log lines that outsiders can cause (refused calls): a flood of bad calls must not
// grow the server's log without bound. Token bucket: up to `burst` lines at once, then one line per
// `interval`; the lines dropped in between are counted and the next line that passes says how many.
#include <chrono>
#include <cstdint>
#include <functional>
#include <mutex>
#include <string>

namespace dem::server {

class LogLimiter {
 public:
  using Clock = std::chrono::steady_clock;
  using Sink = std::function<void(const std::string&)>;
  /// now: the clock (a test's own; default the steady clock).
  LogLimiter(Sink sink, int burst = 20, Clock::duration interval = std::chrono::seconds(1),
             std::function<Clock::time_point()> now = &Clock::now);

  /// Passes `line` to the sink, or counts it as suppressed. A line that passes after suppressed ones
  /// ends with " (N more not logged since the last)". Thread-safe.
  void log(const std::string& line);
  std::int64_t suppressed_total() const;

 private:
  Sink sink_;
  int burst_;
  Clock::duration interval_;
  std::function<Clock::time_point()> now_;
  mutable std::mutex mu_;
  double tokens_;
  Clock::time_point last_;
  std::int64_t pending_ = 0;  // suppressed since the last line that passed
  std::int64_t suppressed_total_ = 0;
};

}  // namespace dem::server
