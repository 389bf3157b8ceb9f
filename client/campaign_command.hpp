#pragma once
// `demctl calibrate --experiment NAME ...` (StartCampaign), `demctl campaign list|show ID|cancel ID`
// and `demctl predict --campaign ID ...` (issue 7): the paper's four-step calibration (section 4.4,
// Fig. 18; dem/calibration.hpp) run by the server, and predictions with its calibrated parameters.
#include <CLI/CLI.hpp>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "dem/calibration.hpp"
#include "dem/v1/dem.pb.h"
#include "job_flags.hpp"
#include "service_client.hpp"
#include "service_options.hpp"

namespace demctl {

/// Starting values of a campaign when not given (the paper starts with 2R).
inline constexpr const char* kCalibrateModel = "2R";
inline constexpr const char* kCalibrateAng = "1.0";
inline constexpr const char* kCalibrateAlpha = "0.1";
inline constexpr const char* kCalibrateEc = "800";   // MPa
inline constexpr const char* kCalibratePhi = "25";   // deg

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
};

/// Validation of calibrate's flag texts (what CalibrateFlags::options does), for tests.
CalibrateOptions validate_calibrate_flags(const FlagTexts& job, const FlagTexts& campaign, bool no_model_switch,
                                          const std::string& where);

/// "2R", "3R", ...
std::string model_name(int spheres_per_element);
/// "ang -> phi_c", ... ("unspecified" for an unknown step).
std::string step_name(dem::v1::CalibrationStep step);
/// Parameters in the paper's units: model, ang, alpha, E_c_MPa, phi_mu_deg.
nlohmann::json parameters_json(const dem::v1::ModelParameters& p);
/// A macro record: E0_MPa, nu0, phi_peak_deg, phi_c_deg, psi_deg.
nlohmann::json macro_json(const dem::v1::MacroParameters& m);
/// The unit of a step's target/reached: "deg", "", "MPa" (values of E0 are shown in MPa).
double step_display_value(dem::v1::CalibrationStep step, double value);
const char* step_display_unit(dem::v1::CalibrationStep step);

/// For scripts: the whole campaign (targets, steps, candidates, best) in the paper's units.
nlohmann::json campaign_json(const dem::v1::Campaign& c);
/// For people: state, experiment, step, targets, step outcomes, candidates, best.
std::string campaign_details(const dem::v1::Campaign& c);
/// One row per candidate: INDEX ROUND STEP MODEL ang alpha E_c phi_mu JOB STATE phi_c nu0 E0 phi_peak psi.
std::string candidates_table(const dem::v1::Campaign& c);

/// The prediction jobs of a SUCCEEDED campaign: its base with the calibrated parameters
/// (calibration::candidate_spec), at --rd and each --sigma3, to --final-strain. Throws ServiceError
/// (1) when the campaign is not SUCCEEDED, (2) for a spec the core rejects (naming the flag).
std::vector<JobOptions> predict_jobs(const dem::v1::Campaign& c, const PredictOptions& o);

int calibrate_command(ServiceClient& client, const CalibrateOptions& o);
int campaign_list_command(ServiceClient& client, const CampaignListOptions& o);
int campaign_show_command(ServiceClient& client, const CampaignShowOptions& o);
int campaign_cancel_command(ServiceClient& client, const CampaignCancelOptions& o);
int predict_command(ServiceClient& client, const PredictOptions& o);

/// GetCampaign.
dem::v1::Campaign get_campaign(ServiceClient& client, std::int64_t id);

}  // namespace demctl
