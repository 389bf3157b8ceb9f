#pragma once
// Exponential backoff with jitter for retries against a server that is down or overloaded:
// the n-th delay is drawn uniformly from [base/2, base] with base = initial * 2^n, capped at max.
#include <chrono>
#include <cstdint>
#include <random>

namespace dem::worker {

class Backoff {
 public:
  using ms = std::chrono::milliseconds;
  explicit Backoff(ms initial = ms(100), ms max = ms(5000), std::uint64_t seed = std::random_device{}());

  /// The next delay (and doubles the base for the one after, up to max).
  ms next();
  /// After a success: the next delay is short again.
  void reset() { base_ = initial_; }
  ms base() const { return base_; }

 private:
  ms initial_, max_, base_;
  std::mt19937_64 rng_;
};

}  // namespace dem::worker
