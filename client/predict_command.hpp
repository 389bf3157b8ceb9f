#pragma once
// `demctl predict --campaign ID --rd PERCENT --sigma3 KPA[,KPA...]`: triaxial jobs with a succeeded
// campaign's calibrated parameters (calibrate_command.hpp), submitted as one sweep; prints each job id,
// then the sweep name as the last line; with --watch then follows each job in turn.
#include <CLI/CLI.hpp>
#include <cstdint>
#include <string>
#include <vector>

#include "command.hpp"
#include "dem/v1/dem.pb.h"
#include "job_flags.hpp"

namespace demctl {

Command add_predict_command(CLI::App& app);

struct PredictOptions {
  std::int64_t campaign = 0;
  double rd_percent = 0.0;
  std::vector<double> sigma3_kpa;     ///< one job each, in the order given
  double final_strain_percent = 20.0;
  std::string name;                   ///< sweep name, default predict-<id>-<UTC yyyymmdd-hhmmss>
  bool watch = false;                 ///< then follow each job in turn (summaries on stderr)
};

/// The prediction jobs of a SUCCEEDED campaign: its base with the calibrated parameters
/// (calibration::candidate_spec), at --rd and each --sigma3, to --final-strain. Throws ServiceError
/// (1) when the campaign is not SUCCEEDED, (2) for a spec the core rejects (naming the flag).
std::vector<JobOptions> predict_jobs(const dem::v1::Campaign& c, const PredictOptions& o);

}  // namespace demctl
