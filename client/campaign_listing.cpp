#include "campaign_listing.hpp"

#include <algorithm>
#include <set>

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

const char* step_parameter(dem::v1::CalibrationStep step) {
  switch (step) {
    case dem::v1::CALIBRATION_STEP_ANGULARITY: return "ang";
    case dem::v1::CALIBRATION_STEP_STIFFNESS_RATIO: return "alpha";
    case dem::v1::CALIBRATION_STEP_CONTACT_MODULUS: return "E_c";
    case dem::v1::CALIBRATION_STEP_FRICTION: return "phi_mu";
    default: return "?";
  }
}

const char* step_parameter_unit(dem::v1::CalibrationStep step) {
  switch (step) {
    case dem::v1::CALIBRATION_STEP_CONTACT_MODULUS: return "MPa";
    case dem::v1::CALIBRATION_STEP_FRICTION: return "deg";
    default: return "";
  }
}

namespace {

/// A parameter value in its display unit (E_c in MPa).
double parameter_display(dem::v1::CalibrationStep step, double v) {
  return step == dem::v1::CALIBRATION_STEP_CONTACT_MODULUS ? v / 1e6 : v;
}

}  // namespace

std::string interval_text(dem::v1::CalibrationStep step, const dem::v1::ParameterInterval& iv) {
  if (!iv.available()) return iv.method().empty() ? "no interval" : iv.method();
  const std::string unit = step_parameter_unit(step);
  const std::string u = unit.empty() ? "" : " " + unit;
  const std::string level = num(100.0 * iv.confidence(), "%.3g") + " %";
  const std::string name = step_parameter(step);
  if (step == dem::v1::CALIBRATION_STEP_CONTACT_MODULUS) {
    const double rel = iv.estimate() > 0 ? 0.5 * (iv.high() - iv.low()) / iv.estimate() : 0.0;
    return name + " = " + num(parameter_display(step, iv.estimate()), "%.4g") + u + " +- " + num(100.0 * rel, "%.2g") +
           " % (" + num(parameter_display(step, iv.low()), "%.4g") + ".." +
           num(parameter_display(step, iv.high()), "%.4g") + u + ", " + level + ")";
  }
  return name + " = " + num(iv.estimate(), "%.4g") + u + " +- " + num(0.5 * (iv.high() - iv.low()), "%.2g") + u + " (" +
         level + ")";
}

json interval_json(dem::v1::CalibrationStep step, const dem::v1::ParameterInterval& iv) {
  json j = {{"available", iv.available()},
            {"parameter", step_parameter(step)},
            {"unit", step_parameter_unit(step)},
            {"text", interval_text(step, iv)},
            {"method", iv.method()}};
  if (!iv.available()) return j;
  j["estimate"] = parameter_display(step, iv.estimate());
  j["low"] = parameter_display(step, iv.low());
  j["high"] = parameter_display(step, iv.high());
  if (step == dem::v1::CALIBRATION_STEP_CONTACT_MODULUS) {
    j["relative_half_width"] = iv.estimate() > 0 ? 0.5 * (iv.high() - iv.low()) / iv.estimate() : 0.0;
  } else {
    j["half_width"] = 0.5 * (iv.high() - iv.low());
  }
  j["confidence"] = iv.confidence();
  j["replicates"] = iv.replicates();
  j["dof"] = iv.dof();
  j["effective_replicates"] = iv.effective_replicates();
  return j;
}

int step_pass(const dem::v1::CampaignStepOutcome& s) { return std::max(1, s.pass_number()); }

std::vector<const dem::v1::CampaignStepOutcome*> calibrated_pass_steps(const dem::v1::Campaign& c) {
  const auto same_pass = [](const dem::v1::CampaignStepOutcome& a, const dem::v1::CampaignStepOutcome& b) {
    return a.best().spheres_per_element() == b.best().spheres_per_element() && step_pass(a) == step_pass(b);
  };
  const dem::v1::CampaignStepOutcome* last = nullptr;  // step (d) of the calibrated pass
  for (const dem::v1::CampaignStepOutcome& s : c.steps())
    if (s.step() == dem::v1::CALIBRATION_STEP_FRICTION && c.best_job_id() != 0 && s.best_job_id() == c.best_job_id())
      last = &s;
  std::vector<const dem::v1::CampaignStepOutcome*> out;
  for (const dem::v1::CampaignStepOutcome& s : c.steps()) {
    // Without the pass: a step of another model is not the calibrated one's (one without a best has none).
    const int model = s.best().spheres_per_element();
    const bool in_pass = last ? same_pass(s, *last)
                              : !c.has_best() || model == 0 || model == c.best().spheres_per_element();
    if (!in_pass) continue;
    const auto earlier = std::find_if(out.begin(), out.end(), [&](const auto* o) { return o->step() == s.step(); });
    if (earlier != out.end()) {
      *earlier = &s;
    } else {
      out.push_back(&s);
    }
  }
  return out;
}

json steps_json(const dem::v1::Campaign& c) {
  json steps = json::array();
  for (const dem::v1::CampaignStepOutcome& s : c.steps()) {
    steps.push_back({{"step", step_name(s.step())},
                     {"pass", step_pass(s)},
                     {"model", model_name(s.best().spheres_per_element())},
                     {"status", s.status()},
                     {"target", step_display_value(s.step(), s.target())},
                     {"reached", step_display_value(s.step(), s.reached())},
                     {"reached_sd", step_display_value(s.step(), s.reached_sd())},
                     {"reached_replicates", s.reached_replicates()},
                     {"unit", step_display_unit(s.step())},
                     {"best", parameters_json(s.best())},
                     {"best_job_id", s.best_job_id()},
                     {"interval", interval_json(s.step(), s.interval())},
                     {"note", s.note()}});
    // Several experiments: each one's target and the best candidate's value there.
    json per = json::array();
    for (const dem::v1::StepExperimentOutcome& x : s.experiments())
      per.push_back({{"experiment", x.experiment()},
                     {"target", step_display_value(s.step(), x.target())},
                     {"reached", step_display_value(s.step(), x.reached())},
                     {"reached_sd", step_display_value(s.step(), x.reached_sd())},
                     {"reached_replicates", x.reached_replicates()}});
    steps.back()["experiments"] = per;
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
  // Every experiment (the first is `experiment` and `targets` above); one for a single experiment.
  json experiments = json::array();
  for (const dem::v1::CampaignExperiment& x : c.experiments())
    experiments.push_back({{"name", x.name()},
                           {"sigma3_kPa", x.sigma3_pa() / 1e3},
                           {"rd", x.rd()},
                           {"final_strain", x.final_strain()},
                           {"targets", macro_json(x.target())}});
  j["experiments"] = experiments;
  j["best"] = c.has_best() ? parameters_json(c.best()) : json(nullptr);
  j["best_job_id"] = c.best_job_id();
  j["jobs"] = c.jobs();
  j["early_stops"] = c.early_stops();
  j["failed_candidates"] = c.failed_candidates();
  const dem::v1::CalibrationSettings& s = c.spec().settings();
  j["settings"] = {{"budget", s.budget()},
                   {"candidates_per_round", s.candidates_per_round()},
                   {"replicates", std::max(1, s.replicates())},
                   {"tolerance_phi_c_deg", s.tolerance_phi_c_deg()},
                   {"tolerance_nu0", s.tolerance_nu0()},
                   {"tolerance_E0_percent", 100.0 * s.tolerance_e0()},
                   {"tolerance_phi_peak_deg", s.tolerance_phi_peak_deg()},
                   // 0 from a server before the closing check, or a campaign stored before it (no check).
                   {"tolerance_psi_deg", s.planner_revision() >= 1 ? json(s.tolerance_psi_deg()) : json(nullptr)},
                   {"planner_revision", s.planner_revision()},
                   // Revisions before 2 (or a server before the second pass): one pass per model.
                   {"max_passes", s.planner_revision() >= 2 ? json(s.max_passes()) : json(nullptr)},
                   {"ang_range", {s.angularity().min(), s.angularity().max()}},
                   {"alpha_range", {s.stiffness_ratio().min(), s.stiffness_ratio().max()}},
                   {"E_c_range_MPa", {s.contact_modulus_pa().min() / 1e6, s.contact_modulus_pa().max() / 1e6}},
                   {"phi_mu_range_deg", {s.friction_deg().min(), s.friction_deg().max()}},
                   {"model_switch", !s.no_model_switch()},
                   // Absent: a campaign stored before early stop (off).
                   {"early_stop", s.has_early_stop() && s.early_stop()}};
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
    r["macro_sd"] = k.has_macro_sd() ? macro_json(k.macro_sd()) : json(nullptr);
    r["replicates_succeeded"] = k.replicates_succeeded();
    json per = json::array();
    for (const dem::v1::CandidateExperiment& x : k.experiments())
      per.push_back({{"experiment", x.experiment()},
                     {"job_state", dem::wire::state_name(x.job_state())},
                     {"macro", x.has_macro() && x.job_state() == dem::v1::JOB_STATE_SUCCEEDED ? macro_json(x.macro())
                                                                                             : json(nullptr)},
                     {"macro_sd", x.has_macro_sd() ? macro_json(x.macro_sd()) : json(nullptr)},
                     {"replicates_succeeded", x.replicates_succeeded()}});
    r["experiments"] = per;
    r["early_stop"] = k.has_early_stop() ? json{{"bound", k.early_stop().bound()}, {"reason", k.early_stop().reason()}}
                                         : json(nullptr);
    // Several experiments: each one's bound (after the object above is made, which it would replace).
    if (k.has_early_stop() && k.early_stop().experiment_bounds_size() > 0)
      r["early_stop"]["experiment_bounds"] = k.early_stop().experiment_bounds();
    json reps = json::array();
    for (const dem::v1::CampaignReplicate& p : k.replicates()) {
      json w = {{"replicate", p.replicate()},
                {"experiment", p.experiment()},
                {"seed", p.seed()},
                {"job_id", p.job_id()},
                {"job_state", dem::wire::state_name(p.job_state())}};
      w["macro"] = p.has_macro() && p.job_state() == dem::v1::JOB_STATE_SUCCEEDED ? macro_json(p.macro()) : json(nullptr);
      if (!p.error().empty()) w["error"] = p.error();
      reps.push_back(w);
    }
    r["replicates"] = reps;
    if (!k.error().empty()) r["error"] = k.error();
    cands.push_back(r);
  }
  j["candidates"] = cands;
  return j;
}

std::string candidates_table(const dem::v1::Campaign& c) {
  bool replicated = false, stopped = false;
  for (const dem::v1::CampaignCandidate& k : c.candidates()) {
    replicated = replicated || k.replicates_size() > 1;
    stopped = stopped || k.has_early_stop();
  }
  std::vector<std::string> head = {"#", "ROUND", "STEP", "MODEL", "ang", "alpha", "E_c[MPa]", "phi_mu[deg]", "JOB", "STATE"};
  if (replicated) head.push_back("REPLICATES");
  for (const char* h : {"phi_c[deg]", "nu0", "E0[MPa]", "phi_peak[deg]", "psi[deg]"}) head.push_back(h);
  if (stopped) head.push_back("EARLY STOP");
  std::vector<std::vector<std::string>> rows = {head};
  for (const dem::v1::CampaignCandidate& k : c.candidates()) {
    const dem::v1::ModelParameters& p = k.params();
    // An early-stopped candidate shows no macro (a replicate that ended first has one, but the
    // planner uses only the bound: so does the table).
    const bool m = k.has_macro() && k.job_state() == dem::v1::JOB_STATE_SUCCEEDED && !k.has_early_stop();
    // The mean over the replicates, +- their sample sd when there are two or more.
    const bool sd = m && k.has_macro_sd();
    const auto cell = [&](double mean, double spread, const char* f) {
      if (!m) return std::string("-");
      std::string out = num(mean, f);
      if (sd) out.append(" +- ").append(num(spread, f));  // appends: "..." + std::string trips GCC 12's -Wrestrict
      return out;
    };
    std::vector<std::string> row = {std::to_string(k.index()), std::to_string(k.round()), step_name(k.step()),
                                    model_name(p.spheres_per_element()), num(p.angularity(), "%.4g"),
                                    num(p.stiffness_ratio(), "%.4g"), num(p.contact_modulus_pa() / 1e6, "%.4g"),
                                    num(p.friction_deg(), "%.4g"), k.job_id() ? std::to_string(k.job_id()) : "-",
                                    k.has_early_stop() ? "early-stopped" : dem::wire::state_name(k.job_state())};
    if (replicated) {
      std::string jobs;
      for (const dem::v1::CampaignReplicate& r : k.replicates()) {
      if (!jobs.empty()) jobs.append(",");
      jobs.append(std::to_string(r.job_id()));
    }
      row.push_back(std::to_string(k.replicates_succeeded()) + "/" + std::to_string(k.replicates_size()) + " ok (jobs " +
                    jobs + ")");
    }
    // Several experiments: each column holds every experiment's value, "a / b" in their order.
    const auto column = [&](auto value, const char* f, double scale) {
      if (k.experiments_size() == 0) return cell(value(k.macro()) / scale, value(k.macro_sd()) / scale, f);
      std::string out;
      for (const dem::v1::CandidateExperiment& x : k.experiments()) {
        if (!out.empty()) out.append(" / ");
        const bool has = x.has_macro() && x.job_state() == dem::v1::JOB_STATE_SUCCEEDED && !k.has_early_stop();
        out.append(has ? num(value(x.macro()) / scale, f) : std::string("-"));
      }
      return out;
    };
    using M = dem::v1::MacroParameters;
    row.push_back(column([](const M& x) { return x.phi_c_deg(); }, "%.2f", 1.0));
    row.push_back(column([](const M& x) { return x.nu0(); }, "%.3f", 1.0));
    row.push_back(column([](const M& x) { return x.e0_pa(); }, "%.4g", 1e6));
    if (k.has_early_stop()) {
      std::string bounds;
      for (double b : k.early_stop().experiment_bounds()) bounds.append(bounds.empty() ? "" : " / ").append(num(b, "%.2f"));
      row.push_back(">= " + (bounds.empty() ? num(k.early_stop().bound(), "%.2f") : bounds));
    } else {
      row.push_back(column([](const M& x) { return x.phi_peak_deg(); }, "%.2f", 1.0));
    }
    row.push_back(column([](const M& x) { return x.psi_deg(); }, "%.2f", 1.0));
    if (stopped) row.push_back(k.has_early_stop() ? k.early_stop().reason() : "-");
    rows.push_back(row);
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

std::string runs_text(const dem::v1::Campaign& c) {
  const dem::v1::CalibrationSettings& s = c.spec().settings();
  const bool early = s.has_early_stop() && s.early_stop();
  const int jobs = c.jobs() > 0 ? c.jobs() : c.candidates_size();
  return std::to_string(jobs) + " used, " +
         (early ? std::to_string(c.early_stops()) + " stopped early" : std::string("early stop off")) + ", " +
         std::to_string(c.failed_candidates()) + " failed";
}

std::string campaign_details(const dem::v1::Campaign& c) {
  std::vector<std::vector<std::string>> rows;
  rows.push_back({"id:", std::to_string(c.id())});
  rows.push_back({"state:", dem::wire::state_name(c.state())});
  if (c.experiments_size() > 1) {
    // Several experiments: each with its conditions; the value columns below read "first / second ...".
    std::string names;
    for (const dem::v1::CampaignExperiment& x : c.experiments())
      names.append(names.empty() ? "" : " / ").append(x.name() + " (sigma3 " + num(x.sigma3_pa() / 1e3) + " kPa, RD " +
                                                      num(100.0 * x.rd(), "%.4g") + " %, to eps1 " +
                                                      num(100.0 * x.final_strain(), "%.4g") + " %)");
    rows.push_back({"experiments:", names});
  } else {
    rows.push_back({"experiment:", c.spec().experiment()});
  }
  rows.push_back({c.state() == dem::v1::CAMPAIGN_STATE_RUNNING ? "step:" : "last step:", step_name(c.step())});
  const int replicates = std::max(1, c.spec().settings().replicates());
  // jobs: the candidates' jobs, replicates included (older servers send 0: one per candidate).
  const int jobs = c.jobs() > 0 ? c.jobs() : c.candidates_size();
  rows.push_back({"rounds:", std::to_string(c.rounds()) + ", " +
                                 (replicates > 1 ? std::to_string(c.candidates_size()) + " candidates x " +
                                                       std::to_string(replicates) + " replicates, "
                                                 : std::string()) +
                                 std::to_string(jobs) + " of " + std::to_string(c.spec().settings().budget()) + " jobs"});
  rows.push_back({"runs:", runs_text(c)});
  if (!c.sweep().empty()) rows.push_back({"sweep:", c.sweep()});
  if (!c.message().empty()) rows.push_back({"message:", c.message()});
  if (c.experiments_size() > 1) {
    for (const dem::v1::CampaignExperiment& x : c.experiments())
      rows.push_back({"targets at " + x.name() + ":", macro_text(x.target())});
  } else if (c.has_target()) {
    rows.push_back({"targets:", macro_text(c.target())});
  }
  if (c.has_best()) {
    rows.push_back({c.state() == dem::v1::CAMPAIGN_STATE_SUCCEEDED ? "calibrated:" : "best so far:",
                    params_text(c.best()) + (c.best_job_id() ? " (job " + std::to_string(c.best_job_id()) + ")" : "")});
  }
  std::string out = text_table(rows);
  if (c.steps_size() > 0) {
    // Several experiments: TARGET and REACHED are the combined ones (mean; E0 geometric), and a column
    // gives each experiment's reached / target.
    const bool several = c.experiments_size() > 1;
    std::vector<std::vector<std::string>> st = {{"STEP", "STATUS", "TARGET", "REACHED", "INTERVAL", "BEST", "JOB", "NOTE"}};
    if (several) st[0].insert(st[0].begin() + 4, "PER EXPERIMENT (reached / target)");
    // Steps of more than one model (the closing check switched) or pass (the second pass): name each
    // step's model, its pass ("3R pass 2 ang -> phi_c").
    std::set<int> models;  // of the steps that have a best (a step without one has no model yet)
    bool passes = false;
    for (const dem::v1::CampaignStepOutcome& s : c.steps()) {
      if (s.best().spheres_per_element() > 0) models.insert(s.best().spheres_per_element());
      passes = passes || step_pass(s) > 1;
    }
    const bool switched = models.size() > 1;
    for (const dem::v1::CampaignStepOutcome& s : c.steps()) {
      // The best candidate's mean, +- the sd of its replicates when it has two or more.
      std::string reached = "-";
      if (s.best_job_id()) {
        reached = step_value(s.step(), s.reached());
        if (s.reached_replicates() >= 2)
          reached += " +- " + step_value(s.step(), s.reached_sd()) + " (sd of " + std::to_string(s.reached_replicates()) +
                     ")";
      }
      std::string title = step_name(s.step());
      if (passes) title = "pass " + std::to_string(step_pass(s)) + " " + title;
      if (switched) title = model_name(s.best().spheres_per_element()) + " " + title;
      st.push_back({title,
                    s.status(), step_value(s.step(), s.target()), reached,
                    s.status() == "running" && !s.interval().available() ? "-" : interval_text(s.step(), s.interval()),
                    params_text(s.best()), s.best_job_id() ? std::to_string(s.best_job_id()) : "-",
                    s.note().empty() ? "-" : s.note()});
      if (several) {
        std::string per;
        for (const dem::v1::StepExperimentOutcome& x : s.experiments())
          per.append(per.empty() ? "" : "; ")
              .append(x.experiment() + " " + (s.best_job_id() ? step_value(s.step(), x.reached()) : std::string("-")) +
                      " / " + step_value(s.step(), x.target()));
        st.back().insert(st.back().begin() + 4, per.empty() ? "-" : per);
      }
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
