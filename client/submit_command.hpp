#pragma once
// `demctl submit JOB ...` and `demctl sweep JOB ...`: SubmitJob for flags validated as `run` does
// (job_flags.hpp). Threads are not sent (a worker's --threads).
#include <cstdint>
#include <string>

#include "job_flags.hpp"
#include "service_client.hpp"
#include "service_options.hpp"

namespace demctl {

/// Submits one job; returns its id.
std::int64_t submit_job(ServiceClient& client, const JobOptions& job, const std::string& sweep);

/// Prints the job id as the last line of stdout; with --watch then follows it (watch_command).
int submit_command(ServiceClient& client, const SubmitOptions& o);

/// Submits every job of the sweep (all validated already), printing each id, then the sweep name
/// as the last line.
int sweep_command(ServiceClient& client, const SweepOptions& o);

}  // namespace demctl
