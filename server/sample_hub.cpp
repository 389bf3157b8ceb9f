#include "sample_hub.hpp"

namespace dem::server {

std::uint64_t SampleHub::version(std::int64_t job) const {
  std::lock_guard lock(mu_);
  auto it = versions_.find(job);
  return it == versions_.end() ? 0 : it->second;
}

void SampleHub::notify(const std::vector<std::int64_t>& jobs) {
  if (jobs.empty()) return;
  {
    std::lock_guard lock(mu_);
    for (std::int64_t j : jobs) ++versions_[j];
  }
  cv_.notify_all();
}

bool SampleHub::wait(std::int64_t job, std::uint64_t seen, std::chrono::milliseconds timeout) const {
  std::unique_lock lock(mu_);
  cv_.wait_for(lock, timeout, [&] {
    if (shut_down_) return true;
    auto it = versions_.find(job);
    return (it == versions_.end() ? 0 : it->second) != seen;
  });
  return !shut_down_;
}

std::uint64_t SampleHub::queue_version() const {
  std::lock_guard lock(mu_);
  return queue_version_;
}

void SampleHub::notify_queue() {
  {
    std::lock_guard lock(mu_);
    ++queue_version_;
  }
  cv_.notify_all();
}

bool SampleHub::wait_queue(std::uint64_t seen, Clock::time_point deadline) const {
  std::unique_lock lock(mu_);
  cv_.wait_until(lock, deadline, [&] { return shut_down_ || queue_version_ != seen; });
  return !shut_down_;
}

void SampleHub::shutdown() {
  {
    std::lock_guard lock(mu_);
    shut_down_ = true;
  }
  cv_.notify_all();
}

bool SampleHub::is_shut_down() const {
  std::lock_guard lock(mu_);
  return shut_down_;
}

}  // namespace dem::server
