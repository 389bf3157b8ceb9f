#include "campaign_listing.hpp"

#include "convert.hpp"
#include "dem/calibration.hpp"
#include "listing.hpp"

namespace demctl {

using nlohmann::json;

std::string model_name(int spheres) { return std::to_string(spheres) + "R"; }

std::string step_name(dem::v1::CalibrationStep step) {
  try {
    return dem::calibration::step_label(dem::wire::from_proto(step));
  } catch (const std::exception&) {
    return "unspecified";
  }
}

json parameters_json(const dem::v1::ModelParameters& p) {
  return {{"model", model_name(p.spheres_per_element())},
          {"ang", p.angularity()},
          {"alpha", p.stiffness_ratio()},
          {"E_c_MPa", p.contact_modulus_pa() / 1e6},
          {"phi_mu_deg", p.friction_deg()}};
}

json macro_json(const dem::v1::MacroParameters& m) {
  return {{"E0_MPa", m.e0_pa() / 1e6}, {"nu0", m.nu0()}, {"phi_peak_deg", m.phi_peak_deg()},
          {"phi_c_deg", m.phi_c_deg()}, {"psi_deg", m.psi_deg()}};
}

double step_display_value(dem::v1::CalibrationStep step, double value) {
  return step == dem::v1::CALIBRATION_STEP_CONTACT_MODULUS ? value / 1e6 : value;
}

const char* step_display_unit(dem::v1::CalibrationStep step) {
  switch (step) {
    case dem::v1::CALIBRATION_STEP_ANGULARITY:
    case dem::v1::CALIBRATION_STEP_FRICTION: return "deg";
    case dem::v1::CALIBRATION_STEP_CONTACT_MODULUS: return "MPa";
    default: return "";
  }
}

json steps_json(const dem::v1::Campaign& c) {
  json steps = json::array();
  for (const dem::v1::CampaignStepOutcome& s : c.steps()) {
    steps.push_back({{"step", step_name(s.step())},
                     {"status", s.status()},
                     {"target", step_display_value(s.step(), s.target())},
                     {"reached", step_display_value(s.step(), s.reached())},
                     {"unit", step_display_unit(s.step())},
                     {"best", parameters_json(s.best())},
                     {"best_job_id", s.best_job_id()},
                     {"note", s.note()}});
  }
  return steps;
}

json campaign_json(const dem::v1::Campaign& c) {
  json j;
  j["id"] = c.id();
  j["name"] = c.name();
  j["state"] = dem::wire::state_name(c.state());
  j["experiment"] = c.spec().experiment();
  j["step"] = step_name(c.step());
  j["rounds"] = c.rounds();
  j["sweep"] = c.sweep();
  j["message"] = c.message();
  j["create_time_ms"] = c.create_time_ms();
  j["end_time_ms"] = c.end_time_ms();
  if (!c.owner().empty()) j["owner"] = c.owner();
  j["targets"] = c.has_target() ? macro_json(c.target()) : json(nullptr);
  j["best"] = c.has_best() ? parameters_json(c.best()) : json(nullptr);
  j["best_job_id"] = c.best_job_id();
  const dem::v1::CalibrationSettings& s = c.spec().settings();
  j["settings"] = {{"budget", s.budget()},
                   {"candidates_per_round", s.candidates_per_round()},
                   {"tolerance_phi_c_deg", s.tolerance_phi_c_deg()},
                   {"tolerance_nu0", s.tolerance_nu0()},
                   {"tolerance_E0_percent", 100.0 * s.tolerance_e0()},
                   {"tolerance_phi_peak_deg", s.tolerance_phi_peak_deg()},
                   {"ang_range", {s.angularity().min(), s.angularity().max()}},
                   {"alpha_range", {s.stiffness_ratio().min(), s.stiffness_ratio().max()}},
                   {"E_c_range_MPa", {s.contact_modulus_pa().min() / 1e6, s.contact_modulus_pa().max() / 1e6}},
                   {"phi_mu_range_deg", {s.friction_deg().min(), s.friction_deg().max()}},
                   {"model_switch", !s.no_model_switch()}};
  j["steps"] = steps_json(c);
  json cands = json::array();
  for (const dem::v1::CampaignCandidate& k : c.candidates()) {
    json r = {{"index", k.index()},
              {"round", k.round()},
              {"step", step_name(k.step())},
              {"params", parameters_json(k.params())},
              {"job_id", k.job_id()},
              {"job_state", dem::wire::state_name(k.job_state())}};
    r["macro"] = k.has_macro() && k.job_state() == dem::v1::JOB_STATE_SUCCEEDED ? macro_json(k.macro()) : json(nullptr);
    if (!k.error().empty()) r["error"] = k.error();
    cands.push_back(r);
  }
  j["candidates"] = cands;
  return j;
}

std::string candidates_table(const dem::v1::Campaign& c) {
  std::vector<std::vector<std::string>> rows = {{"#", "ROUND", "STEP", "MODEL", "ang", "alpha", "E_c[MPa]",
                                                 "phi_mu[deg]", "JOB", "STATE", "phi_c[deg]", "nu0", "E0[MPa]",
                                                 "phi_peak[deg]", "psi[deg]"}};
  for (const dem::v1::CampaignCandidate& k : c.candidates()) {
    const dem::v1::ModelParameters& p = k.params();
    const bool m = k.has_macro() && k.job_state() == dem::v1::JOB_STATE_SUCCEEDED;
    rows.push_back({std::to_string(k.index()), std::to_string(k.round()), step_name(k.step()),
                    model_name(p.spheres_per_element()), num(p.angularity(), "%.4g"), num(p.stiffness_ratio(), "%.4g"),
                    num(p.contact_modulus_pa() / 1e6, "%.4g"), num(p.friction_deg(), "%.4g"),
                    k.job_id() ? std::to_string(k.job_id()) : "-", dem::wire::state_name(k.job_state()),
                    m ? num(k.macro().phi_c_deg(), "%.2f") : "-", m ? num(k.macro().nu0(), "%.3f") : "-",
                    m ? num(k.macro().e0_pa() / 1e6, "%.4g") : "-", m ? num(k.macro().phi_peak_deg(), "%.2f") : "-",
                    m ? num(k.macro().psi_deg(), "%.2f") : "-"});
  }
  return text_table(rows);
}

std::string params_text(const dem::v1::ModelParameters& p) {
  return model_name(p.spheres_per_element()) + ", ang = " + num(p.angularity(), "%.4g") +
         ", alpha = " + num(p.stiffness_ratio(), "%.4g") + ", E_c = " + num(p.contact_modulus_pa() / 1e6, "%.4g") +
         " MPa, phi_mu = " + num(p.friction_deg(), "%.4g") + " deg";
}

std::string macro_text(const dem::v1::MacroParameters& m) {
  return "E0 = " + num(m.e0_pa() / 1e6, "%.4g") + " MPa, nu0 = " + num(m.nu0(), "%.3f") + ", phi_peak = " +
         num(m.phi_peak_deg(), "%.2f") + " deg, phi_c = " + num(m.phi_c_deg(), "%.2f") + " deg, psi = " +
         num(m.psi_deg(), "%.2f") + " deg";
}

namespace {

std::string step_value(dem::v1::CalibrationStep step, double v) {
  const std::string unit = step_display_unit(step);
  return num(step_display_value(step, v), "%.4g") + (unit.empty() ? "" : " " + unit);
}

}  // namespace

std::string campaign_details(const dem::v1::Campaign& c) {
  std::vector<std::vector<std::string>> rows;
  rows.push_back({"id:", std::to_string(c.id())});
  rows.push_back({"state:", dem::wire::state_name(c.state())});
  rows.push_back({"experiment:", c.spec().experiment()});
  rows.push_back({c.state() == dem::v1::CAMPAIGN_STATE_RUNNING ? "step:" : "last step:", step_name(c.step())});
  rows.push_back({"rounds:", std::to_string(c.rounds()) + ", " + std::to_string(c.candidates_size()) + " of " +
                                 std::to_string(c.spec().settings().budget()) + " jobs"});
  if (!c.sweep().empty()) rows.push_back({"sweep:", c.sweep()});
  if (!c.message().empty()) rows.push_back({"message:", c.message()});
  if (c.has_target()) rows.push_back({"targets:", macro_text(c.target())});
  if (c.has_best()) {
    rows.push_back({c.state() == dem::v1::CAMPAIGN_STATE_SUCCEEDED ? "calibrated:" : "best so far:",
                    params_text(c.best()) + (c.best_job_id() ? " (job " + std::to_string(c.best_job_id()) + ")" : "")});
  }
  std::string out = text_table(rows);
  if (c.steps_size() > 0) {
    std::vector<std::vector<std::string>> st = {{"STEP", "STATUS", "TARGET", "REACHED", "BEST", "JOB", "NOTE"}};
    for (const dem::v1::CampaignStepOutcome& s : c.steps()) {
      st.push_back({step_name(s.step()), s.status(), step_value(s.step(), s.target()),
                    s.best_job_id() ? step_value(s.step(), s.reached()) : "-",
                    params_text(s.best()), s.best_job_id() ? std::to_string(s.best_job_id()) : "-",
                    s.note().empty() ? "-" : s.note()});
    }
    out += "\nsteps:\n" + text_table(st);
  }
  if (c.candidates_size() > 0) out += "\ncandidates:\n" + candidates_table(c);
  return out;
}

dem::v1::Campaign get_campaign(ServiceClient& client, std::int64_t id) {
  dem::v1::GetCampaignRequest request;
  request.set_id(id);
  dem::v1::Campaign c;
  auto context = ServiceClient::call_context();
  client.check(client.stub().GetCampaign(context.get(), request, &c));
  return c;
}

}  // namespace demctl
