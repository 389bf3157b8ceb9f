#pragma once
// How fast each worker computes, in sphere-steps per second (the figure /metrics shows): from
// consecutive reports of one lease, (step now - step before) x the job's spheres / (time between).
// The server sees only the reports, so this is what a worker achieved, network and all.
//
// Keyed by lease (a re-leased job is a new lease, possibly on another worker); a lease not heard of
// for a while is forgotten. Thread-safe.
#include <chrono>
#include <cstdint>
#include <map>
#include <mutex>
#include <string>
#include <unordered_map>

#include "dem/v1/dem.pb.h"

namespace dem::server {

/// Spheres a job simulates: the packing's spheres (one a non-comment line) when it comes with one,
/// else elements x spheres per element.
std::int64_t sphere_count(const v1::JobSpec& spec);

class WorkerRates {
 public:
  using Clock = std::chrono::steady_clock;
  /// A lease whose report is older than `forget_after` is dropped (and its worker no longer shown).
  explicit WorkerRates(std::chrono::milliseconds forget_after = std::chrono::minutes(1)) : forget_after_(forget_after) {}

  /// True when `lease` is known (begin() was called and it was not forgotten).
  bool knows(const std::string& lease) const;
  /// A lease held by `worker` on a job of `spheres` spheres.
  void begin(const std::string& lease, const std::string& worker, std::int64_t spheres);
  /// A report of `lease` at job step `step` (ignored for unknown leases and step <= 0). A step
  /// below the previous one starts over (a stage that counts anew); reports closer than
  /// kMinInterval to the previous one are folded into the next (a burst says nothing of speed).
  void observe(const std::string& lease, std::int64_t step, Clock::time_point now = Clock::now());
  /// The lease ended (completed, failed, released): its worker's rate is no longer current.
  void end(const std::string& lease);

  /// Sphere-steps per second of each worker with a rate from a report within `forget_after` (the
  /// latest of its leases), by worker name.
  std::map<std::string, double> rates(Clock::time_point now = Clock::now()) const;

  static constexpr std::chrono::milliseconds kMinInterval{200};

 private:
  struct Lease {
    std::string worker;
    std::int64_t spheres = 0;
    std::int64_t step = 0;         ///< at `at`; 0: none yet
    Clock::time_point at{};
    double rate = 0;               ///< sphere-steps/s; 0: none yet
    Clock::time_point rate_at{};
  };
  void forget_old(Clock::time_point now);

  std::chrono::milliseconds forget_after_;
  mutable std::mutex mu_;
  std::unordered_map<std::string, Lease> leases_;
};

}  // namespace dem::server
