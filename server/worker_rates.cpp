#include "worker_rates.hpp"

#include <algorithm>

namespace dem::server {

std::int64_t sphere_count(const v1::JobSpec& spec) {
  if (spec.packing().empty())
    return static_cast<std::int64_t>(spec.sample().elements()) * std::max(1, spec.sample().spheres_per_element());
  std::int64_t n = 0;
  const std::string& text = spec.packing();
  for (std::size_t start = 0; start < text.size();) {
    std::size_t end = text.find('\n', start);
    if (end == std::string::npos) end = text.size();
    const std::size_t first = text.find_first_not_of(" \t\r", start);
    if (first < end && text[first] != '#') ++n;
    start = end + 1;
  }
  return n;
}

bool WorkerRates::knows(const std::string& lease) const {
  std::lock_guard lock(mu_);
  return leases_.count(lease) != 0;
}

void WorkerRates::begin(const std::string& lease, const std::string& worker, std::int64_t spheres) {
  std::lock_guard lock(mu_);
  Lease& l = leases_[lease];
  l = Lease{};
  l.worker = worker;
  l.spheres = spheres;
  l.at = Clock::now();
}

void WorkerRates::observe(const std::string& lease, std::int64_t step, Clock::time_point now) {
  std::lock_guard lock(mu_);
  forget_old(now);
  const auto it = leases_.find(lease);
  if (it == leases_.end() || step <= 0) return;
  Lease& l = it->second;
  if (l.step <= 0 || step < l.step) {
    l.step = step;
    l.at = now;
    return;
  }
  const double seconds = std::chrono::duration<double>(now - l.at).count();
  if (now - l.at < kMinInterval) return;
  l.rate = static_cast<double>(step - l.step) * static_cast<double>(l.spheres) / seconds;
  l.rate_at = now;
  l.step = step;
  l.at = now;
}

void WorkerRates::end(const std::string& lease) {
  std::lock_guard lock(mu_);
  leases_.erase(lease);
}

std::map<std::string, double> WorkerRates::rates(Clock::time_point now) const {
  std::lock_guard lock(mu_);
  std::map<std::string, Clock::time_point> latest;
  std::map<std::string, double> out;
  for (const auto& [id, l] : leases_) {
    if (l.rate_at == Clock::time_point{} || now - l.rate_at > forget_after_) continue;
    const auto seen = latest.find(l.worker);
    if (seen != latest.end() && seen->second >= l.rate_at) continue;
    latest[l.worker] = l.rate_at;
    out[l.worker] = l.rate;
  }
  return out;
}

void WorkerRates::forget_old(Clock::time_point now) {
  // Reports come every second or so per lease: a sweep per report over a handful of leases is cheap.
  for (auto it = leases_.begin(); it != leases_.end();) {
    if (now - it->second.at > forget_after_) {
      it = leases_.erase(it);
    } else {
      ++it;
    }
  }
}

}  // namespace dem::server
