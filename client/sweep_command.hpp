#pragma once
// `demctl sweep JOB ...` submits the product of the job flags' comma lists (sweep_expand.hpp), every
// job validated before anything is sent, as one named sweep; prints each job id, then the sweep name
// as the last line. `demctl sweep show NAME` summarises one sweep (a row per job), `demctl sweep list`
// lists them (listing.hpp).
#include <CLI/CLI.hpp>
#include <string>
#include <vector>

#include "command.hpp"
#include "dem/job.hpp"
#include "job_flags.hpp"
#include "service_client.hpp"

namespace demctl {

Command add_sweep_command(CLI::App& app);

/// A sweep to submit (`sweep JOB`, `predict`).
struct SweepOptions {
  dem::JobKind kind = dem::JobKind::Triaxial;
  std::vector<JobOptions> jobs;  ///< every combination, validated
  std::string name;              ///< --name, or sweep-<UTC yyyymmdd-hhmmss>
};

/// Submits every job of the sweep (all validated already), printing each id, then the sweep name as
/// the last line.
int sweep_command(ServiceClient& client, const SweepOptions& o);

/// <prefix><UTC yyyymmdd-hhmmss> of now (default sweep names).
std::string utc_stamp_name(const std::string& prefix);

}  // namespace demctl
