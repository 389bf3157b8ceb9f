#pragma once
// Exponential backoff with jitter for retries against a server that is down or overloaded:
// the n-th delay is drawn uniformly from [base/2, base] with base = initial * 2^n, capped at max.
#include <chrono>
#include <cstdint>
#include <random>

#include "channel.hpp"

namespace dem::worker {

class Backoff {
 public:
  using ms = std::chrono::milliseconds;
  /// The default cap is the channel's (wire::kMaxReconnectBackoffMs): a restarted server is found again
  /// within about 1 s of listening, before the leases of the jobs the workers hold run out.
  explicit Backoff(ms initial = ms(100), ms max = ms(wire::kMaxReconnectBackoffMs),
                   std::uint64_t seed = std::random_device{}());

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
