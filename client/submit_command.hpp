#pragma once
// `demctl submit JOB ...`: SubmitJob for job flags validated as `run` does (job_flags.hpp); prints the
// job id as the last line of stdout, and with --watch then follows the job (watch_command.hpp).
// Threads are not sent (a worker's --threads).
#include <CLI/CLI.hpp>
#include <cstdint>
#include <string>

#include "command.hpp"
#include "job_flags.hpp"
#include "service_client.hpp"

namespace demctl {

Command add_submit_command(CLI::App& app);

/// Submits one job (to `sweep`, when not empty); returns its id.
std::int64_t submit_job(ServiceClient& client, const JobOptions& job, const std::string& sweep);

}  // namespace demctl
