#include "backoff.hpp"

#include <algorithm>

namespace dem::worker {

Backoff::Backoff(ms initial, ms max, std::uint64_t seed)
    : initial_(std::max(initial, ms(1))), max_(std::max(max, initial_)), base_(initial_), rng_(seed) {}

Backoff::ms Backoff::next() {
  const long long hi = base_.count();
  std::uniform_int_distribution<long long> pick(std::max(1LL, hi / 2), hi);
  const ms delay(pick(rng_));
  base_ = std::min(max_, base_ * 2);
  return delay;
}

}  // namespace dem::worker
