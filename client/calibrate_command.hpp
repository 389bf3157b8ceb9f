#pragma once
// `demctl calibrate --experiment NAME ...` (StartCampaign): the paper's four-step calibration
// (section 4.4, Fig. 18; dem/calibration.hpp) against an imported experiment, run by the server.
// Follow it with `demctl campaign` (campaign_command.hpp).
#include <CLI/CLI.hpp>
#include <map>
#include <memory>
#include <string>
#include <utility>

#include "command.hpp"
#include "dem/v1/dem.pb.h"
#include "job_flags.hpp"

namespace demctl {

Command add_calibrate_command(CLI::App& app);

/// Starting values of a campaign when not given (the paper starts with 2R).
inline constexpr const char* kCalibrateModel = "2R";
inline constexpr const char* kCalibrateAng = "1.0";
inline constexpr const char* kCalibrateAlpha = "0.1";
inline constexpr const char* kCalibrateEc = "800";   // MPa
inline constexpr const char* kCalibratePhi = "25";   // deg

struct CalibrateOptions {
  dem::v1::CampaignSpec spec;  ///< experiment, base (rd, sigma3 0: the server's), settings (all filled)
};

/// The flags of `demctl calibrate`: the triaxial job flags of `submit triaxial` (job_flags.hpp,
/// without --rd, --sigma3, --n-min, --n-max, --packing: the campaign sets rd and sigma3 from the
/// experiment, and bounds per candidate) with the campaign's starting defaults, plus the campaign's own.
class CalibrateFlags {
 public:
  explicit CalibrateFlags(CLI::App* app);
  ~CalibrateFlags();
  CalibrateFlags(const CalibrateFlags&) = delete;
  CalibrateFlags& operator=(const CalibrateFlags&) = delete;
  /// After parsing: the validated campaign. Throws UsageError naming the flag, value and range.
  CalibrateOptions options(const std::string& where) const;
  /// The job flags' texts with the campaign defaults filled in, and the campaign flags' texts.
  FlagTexts job_texts() const;
  FlagTexts campaign_texts() const;

 private:
  std::unique_ptr<JobFlagSet> job_;
  std::map<std::string, std::pair<std::string, CLI::Option*>> flags_;
  bool no_model_switch_ = false;
  bool no_early_stop_ = false;
};

/// Validation of calibrate's flag texts (what CalibrateFlags::options does), for tests.
CalibrateOptions validate_calibrate_flags(const FlagTexts& job, const FlagTexts& campaign, bool no_model_switch,
                                          const std::string& where, bool no_early_stop = false);

}  // namespace demctl
