#pragma once
// The files `demctl run` writes in DIR: result.json (dem/job_report.hpp: every input in the paper's
// units, the results, seed, version, sign convention, units) and, for a triaxial job, samples.csv;
// each written atomically.
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "dem/job.hpp"
#include "run_command.hpp"

namespace demctl {

/// result.json of a `run` command: the job's record plus the command line and --out, and, when the
/// job took snapshots, "snapshots" (SnapshotFolder::json) and "snapshots_pvd" (relative to --out).
nlohmann::json run_result_json(const RunOptions& o, const dem::JobOutcome& outcome,
                               const nlohmann::json& snapshots = nullptr, const std::string& snapshots_pvd = {});

}  // namespace demctl
