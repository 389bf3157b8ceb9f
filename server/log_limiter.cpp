#include "log_limiter.hpp"

#include <algorithm>
#include <stdexcept>
#include <utility>

namespace dem::server {

LogLimiter::LogLimiter(Sink sink, int burst, Clock::duration interval, std::function<Clock::time_point()> now)
    : sink_(std::move(sink)), burst_(burst), interval_(interval), now_(std::move(now)) {
  if (burst_ < 1 || interval_ <= Clock::duration::zero())
    throw std::invalid_argument("LogLimiter: burst >= 1 and interval > 0");
  tokens_ = burst_;
  last_ = now_();
}

void LogLimiter::log(const std::string& line) {
  std::string out;
  {
    std::lock_guard lock(mu_);
    const Clock::time_point t = now_();
    if (t > last_) {
      tokens_ = std::min<double>(burst_, tokens_ + std::chrono::duration<double>(t - last_) /
                                                       std::chrono::duration<double>(interval_));
      last_ = t;
    }
    if (tokens_ < 1.0) {
      ++pending_;
      ++suppressed_total_;
      return;
    }
    tokens_ -= 1.0;
    out = line;
    if (pending_ > 0) out += " (" + std::to_string(pending_) + " more not logged since the last)";
    pending_ = 0;
  }
  sink_(out);  // outside the lock: a slow sink does not hold other callers
}

std::int64_t LogLimiter::suppressed_total() const {
  std::lock_guard lock(mu_);
  return suppressed_total_;
}

}  // namespace dem::server
