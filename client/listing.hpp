#pragma once
// Jobs and sweeps as tables for people and as JSON (--format json) for scripts, for `demctl jobs`,
// `show`, `sweep show`, `sweep list`. Inputs are shown in the paper's units (dem::job_inputs_json).
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "dem/v1/dem.pb.h"
#include "service_client.hpp"

namespace demctl {

/// A job for scripts: id, kind, state, sweep, depends_on, worker, times, error, sample_count, the
/// inputs (paper units), and once known porosity, rd_reached_percent, bounds and macro parameters.
nlohmann::json job_json(const dem::v1::Job& job);

/// A number with printf `format` (listings, summaries, file rows).
std::string num(double v, const char* format = "%.6g");
/// Writes `text` to stdout and flushes (a listing appears whole before any later error).
void print(const std::string& text);

/// Rows as a text table: columns padded to their widest cell, two spaces apart.
std::string text_table(const std::vector<std::vector<std::string>>& rows);

/// One row per job: ID KIND STATE SWEEP RD% SIGMA3 DEPENDS WORKER SAMPLES.
std::string jobs_table(const std::vector<dem::v1::Job>& jobs);
/// One job, "key: value" per line.
std::string job_details(const dem::v1::Job& job);

/// The rows of `sweep show`: id, the inputs that vary across `jobs`, state, phi_peak_deg, phi_c_deg,
/// E0_MPa, nu0, psi_deg (null until the job has succeeded).
nlohmann::json sweep_rows(const std::vector<dem::v1::Job>& jobs);
/// The same as a table (E0 [MPa], angles [deg]).
std::string sweep_table(const nlohmann::json& rows);

/// Every job matching `request`, page by page (ListJobs).
std::vector<dem::v1::Job> list_all_jobs(ServiceClient& client, dem::v1::ListJobsRequest request);


/// A sweep for scripts: name, jobs, create_time_ms (the keys of the other listings).
nlohmann::json sweep_json(const dem::v1::Sweep& sweep);
/// One row per sweep: NAME JOBS CREATED (UTC, yyyy-mm-dd hh:mm:ss).
std::string sweeps_table(const std::vector<dem::v1::Sweep>& sweeps);

}  // namespace demctl
