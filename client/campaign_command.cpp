#include "campaign_command.hpp"

#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>

#include "convert.hpp"
#include "experiment_command.hpp"
#include "listing.hpp"
#include "submit_command.hpp"
#include "watch_command.hpp"

namespace demctl {

namespace {

using nlohmann::json;

bool to_real(const std::string& text, double& v) {
  const std::string t = dem::trimmed(text);
  if (t.empty()) return false;
  errno = 0;
  char* end = nullptr;
  v = std::strtod(t.c_str(), &end);
  return end != t.c_str() && *end == '\0' && std::isfinite(v) && errno != ERANGE;
}

double real_flag(const FlagTexts& f, const std::string& name, const std::string& allowed, bool (*ok)(double)) {
  double v = 0.0;
  const std::string& t = f.text.at(name);
  if (!to_real(t, v) || !ok(v)) throw UsageError(bad_flag(name, t.empty() ? "''" : t, allowed));
  return v;
}

int int_flag(const FlagTexts& f, const std::string& name, int lo, int hi) {
  const std::string t = dem::trimmed(f.text.at(name));
  int v = 0;
  const auto [ptr, ec] = std::from_chars(t.data(), t.data() + t.size(), v);
  if (t.empty() || ec != std::errc() || ptr != t.data() + t.size() || v < lo || v > hi)
    throw UsageError(bad_flag(name, f.text.at(name), "an integer " + std::to_string(lo) + ".." + std::to_string(hi)));
  return v;
}

/// MIN:MAX with lo <= MIN <= MAX <= hi, both scaled by `scale`; MIN = MAX fixes the parameter (its
/// step is skipped).
dem::calibration::Range range_flag(const FlagTexts& f, const std::string& name, double lo, double hi,
                                   const std::string& unit, double scale) {
  const std::string& t = f.text.at(name);
  const std::string allowed = "MIN:MAX with " + num(lo) + " <= MIN <= MAX <= " + num(hi) + unit + " (MIN = MAX: fixed)";
  const std::size_t colon = t.find(':');
  double a = 0.0, b = 0.0;
  if (colon == std::string::npos || !to_real(t.substr(0, colon), a) || !to_real(t.substr(colon + 1), b) ||
      !(a >= lo && a <= b && b <= hi))
    throw UsageError(bad_flag(name, t.empty() ? "''" : t, allowed));
  return {a * scale, b * scale};
}

std::string range_text(const dem::calibration::Range& r, double scale) {
  return num(r.min / scale) + ":" + num(r.max / scale);
}

const char* kHiddenJobFlags[][2] = {
    {"--rd", "not a flag of calibrate (the server takes RD from the experiment)"},
    {"--sigma3", "not a flag of calibrate (the server takes sigma3 from the experiment)"},
    {"--n-min", "not a flag of calibrate (each candidate's porosity bounds are found by the server)"},
    {"--n-max", "not a flag of calibrate (each candidate's porosity bounds are found by the server)"},
    {"--packing", "not a flag of calibrate (candidates prepare their samples at the experiment's RD)"},
};

}  // namespace

// ---- calibrate ------------------------------------------------------------------------------------

CalibrateFlags::CalibrateFlags(CLI::App* app) {
  job_ = std::make_unique<JobFlagSet>(app, dem::JobKind::Triaxial, false);
  for (const auto& h : kHiddenJobFlags) app->get_option(h[0])->group("");
  const auto adjust = [&](const char* name, const char* def, const std::string& help) {
    CLI::Option* o = app->get_option(name);
    o->default_str(def);
    o->description(help);
  };
  adjust("--model", kCalibrateModel, "starting element model: 2R | 3R (step (a) switches 2R -> 3R when needed)");
  app->get_option("--model")->type_name("2R|3R");
  adjust("--ang", kCalibrateAng, "starting angularity ang (eq. 7), inside --ang-range");
  adjust("--alpha", kCalibrateAlpha, "starting stiffness ratio alpha = k_s/k_n (eq. 2), inside --alpha-range");
  adjust("--ec", kCalibrateEc, "starting contact modulus E_c [MPa], inside --ec-range");
  adjust("--phi", kCalibratePhi, "starting microscopic friction angle phi_mu [deg], inside --phi-range");
  app->get_option("--final-strain")
      ->default_str("0")
      ->description("shear every candidate to this eps1 [%], 0 < eps1 <= 90; default (0): the experiment's last eps1");

  const dem::calibration::Settings d;
  const auto add = [&](const std::string& name, const std::string& def, const std::string& type,
                       const std::string& help) {
    auto& f = flags_[name];
    f.first = def;
    f.second = app->add_option(name, f.first, help);
    f.second->type_name(type);
    if (!def.empty()) f.second->default_str(def);
  };
  add("--experiment", "", "NAME", "the imported experiment to calibrate against (required; demctl experiment list)");
  add("--budget", std::to_string(d.budget), "INT", "triaxial jobs of the whole campaign, 1..1000");
  add("--candidates", std::to_string(d.candidates_per_round), "INT", "candidates per round (run in parallel), 1..16");
  add("--tol-phi-c", num(d.tolerance_phi_c_deg), "DEG", "tolerance on phi_c [deg] (step a), 0 < tol <= 10");
  add("--tol-nu0", num(d.tolerance_nu0), "NUM", "tolerance on nu0 (step b), 0 < tol <= 0.5");
  add("--tol-e0", num(100.0 * d.tolerance_E0), "PERCENT", "relative tolerance on E0 [%] (step c), 0 < tol <= 100");
  add("--tol-phi-peak", num(d.tolerance_phi_peak_deg), "DEG", "tolerance on phi_peak [deg] (step d), 0 < tol <= 10");
  add("--ang-range", range_text(d.angularity, 1.0), "MIN:MAX", "search range of ang, within 0:10");
  add("--alpha-range", range_text(d.stiffness_ratio, 1.0), "MIN:MAX", "search range of alpha, within 1e-06:10");
  add("--ec-range", range_text(d.contact_modulus, 1e6), "MIN:MAX", "search range of E_c [MPa], within 0.001:1e+07");
  add("--phi-range", range_text(d.friction_deg, 1.0), "MIN:MAX", "search range of phi_mu [deg], within 0:89");
  app->add_flag("--no-model-switch", no_model_switch_, "keep 2R in step (a) even when it cannot reach phi_c");
  app->footer(
      "Starts a calibration campaign on the server (paper 4.4, Fig. 18): (a) ang -> phi_c (2R, then 3R "
      "when 2R cannot reach it), (b) alpha -> nu0, (c) E_c -> E0, (d) phi_mu -> phi_peak, each against the "
      "experiment's value. Starting values when not given: --model 2R --ang 1.0 --alpha 0.1 --ec 800 (MPa) "
      "--phi 25 (deg). RD and sigma3 are the experiment's. The other job flags are those of `demctl submit "
      "triaxial`. Prints a summary; the campaign id is the last line.");
}

CalibrateFlags::~CalibrateFlags() = default;

FlagTexts CalibrateFlags::job_texts() const {
  FlagTexts t = job_->texts();
  const std::pair<const char*, const char*> defaults[] = {
      {"--model", kCalibrateModel}, {"--ang", kCalibrateAng}, {"--alpha", kCalibrateAlpha},
      {"--ec", kCalibrateEc},       {"--phi", kCalibratePhi}};
  for (const auto& [name, def] : defaults)
    if (!t.given.count(name)) t.text[name] = def;
  return t;
}

FlagTexts CalibrateFlags::campaign_texts() const {
  FlagTexts t;
  for (const auto& [name, f] : flags_) {
    t.text[name] = f.first;
    if (f.second->count() > 0) t.given.insert(name);
  }
  return t;
}

CalibrateOptions CalibrateFlags::options(const std::string& where) const {
  return validate_calibrate_flags(job_texts(), campaign_texts(), no_model_switch_, where);
}

CalibrateOptions validate_calibrate_flags(const FlagTexts& job_in, const FlagTexts& c, bool no_model_switch,
                                          const std::string& where) {
  if (!c.given.count("--experiment"))
    throw UsageError("--experiment is missing: allowed the NAME of an imported experiment, required by " + where);
  check_experiment_name("--experiment", c.text.at("--experiment"));
  FlagTexts job = job_in;
  for (const auto& h : kHiddenJobFlags)
    if (job.given.count(h[0])) throw UsageError(bad_flag(h[0], job.text.at(h[0]), h[1]));
  std::string model = dem::trimmed(job.text.at("--model"));
  for (char& ch : model) ch = static_cast<char>(std::toupper(static_cast<unsigned char>(ch)));
  if (model != "2R" && model != "3R") throw UsageError(bad_flag("--model", job.text.at("--model"), "2R, 3R"));
  // Stand-ins for what the server sets from the experiment, so the job flags validate as for submit.
  job.text["--rd"] = "50";
  job.given.insert("--rd");
  job.text["--sigma3"] = job.text.at("--sigma0");
  job.given.insert("--sigma3");
  const bool final_given = job.given.count("--final-strain") != 0;
  if (!final_given) job.text["--final-strain"] = "90";
  const JobOptions jo = validate_job_flags(dem::JobKind::Triaxial, job, where);

  dem::calibration::Settings s;
  s.budget = int_flag(c, "--budget", 1, 1000);
  s.candidates_per_round = int_flag(c, "--candidates", 1, 16);
  s.tolerance_phi_c_deg = real_flag(c, "--tol-phi-c", "0 < tol <= 10 (deg)", [](double v) { return v > 0 && v <= 10; });
  s.tolerance_nu0 = real_flag(c, "--tol-nu0", "0 < tol <= 0.5", [](double v) { return v > 0 && v <= 0.5; });
  s.tolerance_E0 = real_flag(c, "--tol-e0", "0 < tol <= 100 (%)", [](double v) { return v > 0 && v <= 100; }) / 100.0;
  s.tolerance_phi_peak_deg =
      real_flag(c, "--tol-phi-peak", "0 < tol <= 10 (deg)", [](double v) { return v > 0 && v <= 10; });
  s.angularity = range_flag(c, "--ang-range", 0.0, 10.0, "", 1.0);
  s.stiffness_ratio = range_flag(c, "--alpha-range", 1e-6, 10.0, "", 1.0);
  s.contact_modulus = range_flag(c, "--ec-range", 1e-3, 1e7, " (MPa)", 1e6);
  s.friction_deg = range_flag(c, "--phi-range", 0.0, 89.0, " (deg)", 1.0);
  s.switch_to_3r = !no_model_switch;
  const dem::calibration::Parameters start = dem::calibration::parameters_of(jo.spec);
  const auto inside = [&](const std::string& flag, double v, const dem::calibration::Range& r,
                          const std::string& range_flag_name, double scale) {
    if (!(v >= r.min && v <= r.max))
      throw UsageError(bad_flag(flag, job.text.at(flag),
                                "inside " + range_flag_name + " = " + range_text(r, scale) + " (the search range)"));
  };
  inside("--ang", start.angularity, s.angularity, "--ang-range", 1.0);
  inside("--alpha", start.stiffness_ratio, s.stiffness_ratio, "--alpha-range", 1.0);
  inside("--ec", start.contact_modulus, s.contact_modulus, "--ec-range", 1e6);
  inside("--phi", start.friction_deg, s.friction_deg, "--phi-range", 1.0);
  try {
    s.validate();
  } catch (const std::invalid_argument& e) {
    throw UsageError("invalid calibration settings: " + one_line(e.what()));
  }

  CalibrateOptions o;
  o.spec.set_experiment(c.text.at("--experiment"));
  dem::v1::JobSpec& base = *o.spec.mutable_base() = dem::wire::to_proto(jo.spec);
  base.set_rd(0.0);
  base.set_sigma3_pa(0.0);
  if (!final_given) base.mutable_triaxial()->set_final_strain(0.0);
  *o.spec.mutable_settings() = dem::wire::to_proto(s);
  return o;
}

// ---- names and JSON -------------------------------------------------------------------------------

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
  json steps = json::array();
  for (const dem::v1::CampaignStepOutcome& st : c.steps()) {
    steps.push_back({{"step", step_name(st.step())},
                     {"status", st.status()},
                     {"target", step_display_value(st.step(), st.target())},
                     {"reached", step_display_value(st.step(), st.reached())},
                     {"unit", step_display_unit(st.step())},
                     {"best", parameters_json(st.best())},
                     {"best_job_id", st.best_job_id()},
                     {"note", st.note()}});
  }
  j["steps"] = steps;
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

namespace {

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

// ---- commands -------------------------------------------------------------------------------------

dem::v1::Campaign get_campaign(ServiceClient& client, std::int64_t id) {
  dem::v1::GetCampaignRequest request;
  request.set_id(id);
  dem::v1::Campaign c;
  auto context = ServiceClient::call_context();
  client.check(client.stub().GetCampaign(context.get(), request, &c));
  return c;
}

int calibrate_command(ServiceClient& client, const CalibrateOptions& o) {
  dem::v1::StartCampaignRequest request;
  *request.mutable_spec() = o.spec;
  dem::v1::Campaign c;
  auto context = ServiceClient::call_context();
  client.check(client.stub().StartCampaign(context.get(), request, &c));
  const dem::v1::CampaignSpec& spec = c.has_spec() ? c.spec() : o.spec;
  const dem::v1::JobSpec& b = spec.base();
  std::string text = "campaign " + std::to_string(c.id()) + " (" + dem::wire::state_name(c.state()) +
                     ") calibrating against experiment " + spec.experiment() + "\n";
  text += "start: " + model_name(b.sample().spheres_per_element()) + ", ang = " + num(b.sample().angularity()) +
          ", alpha = " + num(b.material().stiffness_ratio()) + ", E_c = " +
          num(b.material().contact_modulus_pa() / 1e6) + " MPa, phi_mu = " + num(b.material().friction_deg()) +
          " deg; " + std::to_string(b.sample().elements()) + " elements, RD = " + num(100.0 * b.rd(), "%.4g") +
          " %, sigma3 = " + num(b.sigma3_pa() / 1e3) + " kPa, to eps1 = " +
          num(100.0 * b.triaxial().final_strain(), "%.4g") + " %\n";
  const dem::v1::CalibrationSettings& s = spec.settings();
  text += "budget " + std::to_string(s.budget()) + " jobs, " + std::to_string(s.candidates_per_round()) +
          " per round" + (c.sweep().empty() ? "" : "; jobs in sweep " + c.sweep()) + "\n";
  if (c.has_target()) text += "targets: " + macro_text(c.target()) + "\n";
  print(text + std::to_string(c.id()) + "\n");
  return 0;
}

int campaign_list_command(ServiceClient& client, const CampaignListOptions& o) {
  dem::v1::ListCampaignsRequest request;
  dem::v1::ListCampaignsResponse response;
  auto context = ServiceClient::call_context();
  client.check(client.stub().ListCampaigns(context.get(), request, &response));
  if (o.json) {
    json all = json::array();
    for (const dem::v1::Campaign& c : response.campaigns()) {
      json j = campaign_json(c);
      j.erase("candidates");  // ListCampaigns does not carry them
      all.push_back(j);
    }
    print(all.dump(2) + "\n");
    return 0;
  }
  std::vector<std::vector<std::string>> rows = {{"ID", "STATE", "EXPERIMENT", "STEP", "ROUNDS", "BEST", "MESSAGE"}};
  for (const dem::v1::Campaign& c : response.campaigns()) {
    rows.push_back({std::to_string(c.id()), dem::wire::state_name(c.state()), c.spec().experiment(), step_name(c.step()),
                    std::to_string(c.rounds()), c.has_best() ? params_text(c.best()) : "-",
                    c.message().empty() ? "-" : c.message()});
  }
  print(text_table(rows));
  return 0;
}

int campaign_show_command(ServiceClient& client, const CampaignShowOptions& o) {
  const dem::v1::Campaign c = get_campaign(client, o.id);
  print(o.json ? campaign_json(c).dump(2) + "\n" : campaign_details(c));
  return 0;
}

int campaign_cancel_command(ServiceClient& client, const CampaignCancelOptions& o) {
  dem::v1::CancelCampaignRequest request;
  request.set_id(o.id);
  dem::v1::Campaign c;
  auto context = ServiceClient::call_context();
  client.check(client.stub().CancelCampaign(context.get(), request, &c));
  print("campaign " + std::to_string(c.id()) + ": " + dem::wire::state_name(c.state()) +
        (c.message().empty() ? "" : " (" + c.message() + ")") + "\n");
  return 0;
}

std::vector<JobOptions> predict_jobs(const dem::v1::Campaign& c, const PredictOptions& o) {
  if (c.state() != dem::v1::CAMPAIGN_STATE_SUCCEEDED) {
    throw ServiceError(kExitFailed, "campaign " + std::to_string(c.id()) + " is " + dem::wire::state_name(c.state()) +
                                        ": predict needs a succeeded campaign (its calibrated parameters)");
  }
  if (!c.has_best()) throw ServiceError(kExitFailed, "campaign " + std::to_string(c.id()) + " has no calibrated parameters");
  dem::JobSpec base;
  dem::calibration::Parameters best;
  try {
    base = dem::wire::from_proto(c.spec().base());
    best = dem::wire::from_proto(c.best());
  } catch (const std::exception& e) {
    throw ServiceError(kExitFailed, "campaign " + std::to_string(c.id()) + ": cannot read its spec: " + one_line(e.what()));
  }
  std::vector<JobOptions> jobs;
  for (double sigma3 : o.sigma3_kpa) {
    JobOptions j;
    j.kind = dem::JobKind::Triaxial;
    j.model = model_name(best.spheres_per_element);
    j.rd_percent = o.rd_percent;
    j.sigma3_kpa = sigma3;
    j.spec = dem::calibration::candidate_spec(base, best);
    j.spec.rd = o.rd_percent / 100.0;
    j.spec.sigma3 = 1e3 * sigma3;
    j.spec.triaxial.final_strain = o.final_strain_percent / 100.0;
    // Sampling no coarser than the run: the intervals must fit within the final strain.
    if (j.spec.triaxial.sample_interval > j.spec.triaxial.final_strain)
      j.spec.triaxial.sample_interval = j.spec.triaxial.final_strain;
    if (j.spec.triaxial.initial_sample_interval > j.spec.triaxial.sample_interval)
      j.spec.triaxial.initial_sample_interval = j.spec.triaxial.sample_interval;
    std::erase_if(j.spec.triaxial.cycles, [&](const dem::LoadCycle& cy) { return cy.at_strain >= j.spec.triaxial.final_strain; });
    try {
      j.spec.validate();
    } catch (const std::invalid_argument& e) {
      throw ServiceError(kExitUsage, "--sigma3 = " + num(sigma3) + " (--rd " + num(o.rd_percent) + "): " + one_line(e.what()));
    }
    jobs.push_back(std::move(j));
  }
  return jobs;
}

int predict_command(ServiceClient& client, const PredictOptions& o) {
  const dem::v1::Campaign c = get_campaign(client, o.campaign);
  SweepOptions sweep;
  sweep.kind = dem::JobKind::Triaxial;
  sweep.jobs = predict_jobs(c, o);
  sweep.name = o.name;
  const dem::v1::ModelParameters& b = c.best();
  std::fprintf(stderr, "demctl: predicting with campaign %lld: %s\n", static_cast<long long>(c.id()),
               params_text(b).c_str());
  if (!o.watch) return sweep_command(client, sweep);  // each job id, then the sweep name as the last line
  // As sweep_command, keeping the ids to follow them; the sweep name stays the last line of stdout.
  std::vector<std::int64_t> ids;
  for (const JobOptions& job : sweep.jobs) {
    ids.push_back(submit_job(client, job, sweep.name));
    std::printf("%lld\n", static_cast<long long>(ids.back()));
    std::fflush(stdout);
  }
  std::printf("%s\n", sweep.name.c_str());
  std::fflush(stdout);
  int rc = 0;
  for (std::int64_t id : ids) {
    WatchOptions w;
    w.id = id;
    const int r = watch_command(client, w, stderr);
    if (r != 0 && rc == 0) rc = r;
  }
  return rc;
}

}  // namespace demctl
