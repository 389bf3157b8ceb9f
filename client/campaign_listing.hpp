#pragma once
// Calibration campaigns as demctl shows them: names of models and steps, JSON for scripts, tables and
// summaries for people (`campaign list|show`, `calibrate`, `predict`, `campaign report`), and
// GetCampaign.
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "dem/v1/dem.pb.h"
#include "service_client.hpp"

namespace demctl {

/// "2R", "3R", ...
std::string model_name(int spheres_per_element);
/// "ang -> phi_c", ... ("unspecified" for an unknown step).
std::string step_name(dem::v1::CalibrationStep step);
/// Parameters in the paper's units: model, ang, alpha, E_c_MPa, phi_mu_deg.
nlohmann::json parameters_json(const dem::v1::ModelParameters& p);
/// A macro record: E0_MPa, nu0, phi_peak_deg, phi_c_deg, psi_deg (also for a spread: the same units).
nlohmann::json macro_json(const dem::v1::MacroParameters& m);
/// The unit of a step's target/reached: "deg", "", "MPa" (values of E0 are shown in MPa).
double step_display_value(dem::v1::CalibrationStep step, double value);
const char* step_display_unit(dem::v1::CalibrationStep step);

/// A step's parameter ("ang", "alpha", "E_c", "phi_mu") and its display unit ("", "", "MPa", "deg").
const char* step_parameter(dem::v1::CalibrationStep step);
const char* step_parameter_unit(dem::v1::CalibrationStep step);
/// The step's parameter interval for people: "ang = 0.912 +- 0.047 (95 %)", for E_c "E_c = 412 MPa
/// +- 4.1 % (395..429 MPa, 95 %)" (its interval is symmetric in ln E_c), or the reason there is none
/// ("no interval (1 replicate)").
std::string interval_text(dem::v1::CalibrationStep step, const dem::v1::ParameterInterval& interval);
/// The interval for scripts, in display units: available, parameter, unit, estimate, low, high,
/// half_width (E_c: relative_half_width instead), confidence, replicates, dof, text, method.
nlohmann::json interval_json(dem::v1::CalibrationStep step, const dem::v1::ParameterInterval& interval);

/// A step outcome's pass of the four steps (1, 2, ...; 1 from a server before the second pass).
int step_pass(const dem::v1::CampaignStepOutcome& s);
/// The steps of the pass that gave the calibrated parameters, one per step, in order: the last pass
/// (model and pass) whose step (d) best is the campaign's best job; without one (a campaign running,
/// or ended during its first pass), the last outcome of each step not on another model than the best's.
std::vector<const dem::v1::CampaignStepOutcome*> calibrated_pass_steps(const dem::v1::Campaign& c);

/// Every step's outcome: step, pass, model, status, target, reached (the best candidate's mean over its
/// replicates), reached_sd, reached_replicates, unit, best (parameters_json), best_job_id, interval
/// (interval_json), note.
nlohmann::json steps_json(const dem::v1::Campaign& c);
/// For scripts: the whole campaign (targets, steps, candidates, best) in the paper's units.
nlohmann::json campaign_json(const dem::v1::Campaign& c);
/// "12 used, 3 stopped early, 1 failed": the campaign's jobs (replicates included), its candidates
/// stopped early (or "early stop off") and those that failed.
std::string runs_text(const dem::v1::Campaign& c);
/// For people: state, experiment, step, targets, step outcomes, candidates, best.
std::string campaign_details(const dem::v1::Campaign& c);
/// One row per candidate: INDEX ROUND STEP MODEL ang alpha E_c phi_mu JOB STATE phi_c nu0 E0 phi_peak psi.
std::string candidates_table(const dem::v1::Campaign& c);
/// "3R, ang = 1.3, alpha = 0.1, E_c = 800 MPa, phi_mu = 19 deg".
std::string params_text(const dem::v1::ModelParameters& p);
/// "E0 = 80 MPa, nu0 = 0.250, phi_peak = 41.00 deg, phi_c = 33.00 deg, psi = 12.00 deg".
std::string macro_text(const dem::v1::MacroParameters& m);

/// GetCampaign.
dem::v1::Campaign get_campaign(ServiceClient& client, std::int64_t id);

}  // namespace demctl
