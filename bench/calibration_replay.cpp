// Replays a finished calibration campaign under another planner revision, without a DEM run:
//
//   dem-calibration-replay --campaign CAMPAIGN.json [--revision N] [--rmax-over-rmin R]
//
// CAMPAIGN.json is `demctl campaign show ID --format json` (bench/calibration_figures.py keeps one per
// case). The planner (dem/calibration.hpp) is a pure function of the settings, the targets, the start
// and the history of evaluated candidates; the DEM runs are deterministic (bit for bit, whatever the
// threads or CPU). Revisions 3, 4 and 5 change only intervals, never a candidate, so a campaign run
// under revision 2 or later would have run the same jobs under revision 5, and its stored history gives
// revision 5's intervals exactly; revision 6 (the slope probe) proposes other candidates where a step
// ended on one, and the tool says so instead of replaying it. The tool first replays the history under the campaign's own revision and
// checks that it reproduces the stored steps (status, best parameters, interval text), which shows the
// replay is faithful (a JSON value printed to 17 digits reads back to the same double, but E0 and E_c
// are stored in MPa and come back through a multiplication); then it prints the steps under --revision
// (default: today's, kRevision). One experiment only (a campaign on several is refused).
// R_max/R_min (the crossing limit on ang, not in the JSON) defaults to 2, the default sample's.
#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

#include "dem/calibration.hpp"

namespace {

using nlohmann::json;
namespace cal = dem::calibration;

cal::Parameters parameters_of(const json& p) {
  cal::Parameters out;
  const std::string model = p.at("model");
  out.spheres_per_element = model.at(0) - '0';
  out.angularity = p.at("ang");
  out.stiffness_ratio = p.at("alpha");
  out.contact_modulus = p.at("E_c_MPa").get<double>() * 1e6;
  out.friction_deg = p.at("phi_mu_deg");
  return out;
}

dem::MacroParameters macro_of(const json& m) {
  dem::MacroParameters out;
  out.E0 = m.at("E0_MPa").get<double>() * 1e6;
  out.nu0 = m.at("nu0");
  out.phi_peak_deg = m.at("phi_peak_deg");
  out.phi_c_deg = m.at("phi_c_deg");
  out.psi_deg = m.at("psi_deg");
  return out;
}

cal::Step step_of(const std::string& label) {
  for (int s = 0; s < cal::kStepCount; ++s)
    if (label == cal::step_label(static_cast<cal::Step>(s))) return static_cast<cal::Step>(s);
  throw std::runtime_error("unknown step \"" + label + "\"");
}

cal::Settings settings_of(const json& s, double rmax_over_rmin) {
  cal::Settings out;
  out.budget = s.at("budget");
  out.candidates_per_round = s.at("candidates_per_round");
  out.replicates = s.at("replicates");
  out.tolerance_phi_c_deg = s.at("tolerance_phi_c_deg");
  out.tolerance_nu0 = s.at("tolerance_nu0");
  out.tolerance_E0 = s.at("tolerance_E0_percent").get<double>() / 100.0;
  out.tolerance_phi_peak_deg = s.at("tolerance_phi_peak_deg");
  if (!s.at("tolerance_psi_deg").is_null()) out.tolerance_psi_deg = s.at("tolerance_psi_deg");
  out.revision = s.at("planner_revision");
  if (!s.at("max_passes").is_null()) out.max_passes = s.at("max_passes");
  out.angularity = {s.at("ang_range").at(0), s.at("ang_range").at(1)};
  out.stiffness_ratio = {s.at("alpha_range").at(0), s.at("alpha_range").at(1)};
  out.contact_modulus = {s.at("E_c_range_MPa").at(0).get<double>() * 1e6, s.at("E_c_range_MPa").at(1).get<double>() * 1e6};
  out.friction_deg = {s.at("phi_mu_range_deg").at(0), s.at("phi_mu_range_deg").at(1)};
  out.switch_to_3r = s.at("model_switch");
  out.early_stop = s.at("early_stop");
  out.rmax_over_rmin = rmax_over_rmin;
  return out;
}

/// The history as the server gives it to the planner (server/campaign.cpp, history_of): each
/// candidate's succeeded replicates in order, or its early stop's bound.
std::vector<cal::Evaluation> history_of(const json& candidates) {
  std::vector<cal::Evaluation> h;
  for (const json& c : candidates) {
    cal::Evaluation e;
    e.step = step_of(c.at("step"));
    e.params = parameters_of(c.at("params"));
    if (!c.at("early_stop").is_null()) {
      e.ok = true;
      e.early_stop_bound = c.at("early_stop").at("bound").get<double>();
    } else {
      e.ok = c.at("job_state") == "succeeded";
      for (const json& r : c.at("replicates"))
        if (r.at("job_state") == "succeeded") e.replicates.push_back(macro_of(r.at("macro")));
      if (e.ok && e.replicates.empty()) e.macro = macro_of(c.at("macro"));
    }
    h.push_back(e);
  }
  return h;
}

std::string parameter_value(const cal::StepOutcome& o) {
  char buf[64];
  switch (o.step) {
    case cal::Step::Angularity: std::snprintf(buf, sizeof buf, "ang %.4g", o.best.angularity); break;
    case cal::Step::StiffnessRatio: std::snprintf(buf, sizeof buf, "alpha %.4g", o.best.stiffness_ratio); break;
    case cal::Step::ContactModulus: std::snprintf(buf, sizeof buf, "E_c %.4g MPa", o.best.contact_modulus / 1e6); break;
    case cal::Step::Friction: std::snprintf(buf, sizeof buf, "phi_mu %.4g deg", o.best.friction_deg); break;
  }
  return buf;
}

/// The interval as `demctl campaign show` words it (relative for E_c), or the reason there is none.
std::string interval_text(const cal::StepOutcome& o) {
  const cal::StepInterval& i = o.interval;
  if (!i.available) return i.method;
  char buf[160];
  if (o.step == cal::Step::ContactModulus) {
    std::snprintf(buf, sizeof buf, "E_c = %.4g MPa +- %.2g %% (%.4g..%.4g MPa, 95 %%)", i.estimate / 1e6,
                  100.0 * i.half_width, i.low / 1e6, i.high / 1e6);
  } else {
    std::snprintf(buf, sizeof buf, "%.4g +- %.2g (95 %%)", i.estimate, i.half_width);
  }
  return buf;
}

void print_steps(const cal::Plan& p) {
  for (const cal::StepOutcome& o : p.steps)
  {
    std::printf("  pass %d %-18s %-10s %-18s %s\n", o.pass, cal::step_label(o.step), cal::step_status_name(o.status),
                parameter_value(o).c_str(), interval_text(o).c_str());
    if (o.interval.available)
      std::printf("      %s; R_eff %.2f\n", o.interval.method.c_str(), o.interval.effective_replicates);
  }
  std::printf("  %s\n", p.message.c_str());
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Replays a finished calibration campaign (demctl campaign show --format json) under another planner revision"};
  std::string path;
  int revision = cal::Settings::kRevision;
  double rmax_over_rmin = 2.0;
  app.add_option("--campaign", path, "the campaign's JSON (demctl campaign show ID --format json)")->required();
  app.add_option("--revision", revision, "the planner revision to replay it under")
      ->check(CLI::Range(0, cal::Settings::kRevision));
  app.add_option("--rmax-over-rmin", rmax_over_rmin, "the campaign's sample R_max/R_min (the crossing limit on ang)")
      ->check(CLI::Range(1.0, 100.0));
  CLI11_PARSE(app, argc, argv);

  std::ifstream in(path);
  if (!in) {
    std::fprintf(stderr, "dem-calibration-replay: cannot read --campaign %s\n", path.c_str());
    return 2;
  }
  try {
    const json j = json::parse(in);
    if (j.contains("experiments") && j.at("experiments").size() > 1) {
      std::fprintf(stderr, "dem-calibration-replay: %s is a campaign on %zu experiments; this tool replays one\n",
                   path.c_str(), j.at("experiments").size());
      return 2;
    }
    const cal::Settings stored = settings_of(j.at("settings"), rmax_over_rmin);
    const cal::Targets targets = cal::targets_from(macro_of(j.at("targets")));
    const std::vector<cal::Evaluation> history = history_of(j.at("candidates"));
    if (history.empty()) throw std::runtime_error("the campaign has no candidate");
    // The start: the first candidate is step (a)'s first point, the starting values themselves.
    const cal::Parameters start = history.front().params;

    const cal::Plan own = cal::plan(stored, targets, start, history);
    std::printf("%s: %zu candidates, %d jobs; replayed under its own revision %d:\n", path.c_str(), history.size(),
                own.runs, stored.revision);
    print_steps(own);
    // Faithful: the same steps, best parameters and interval texts as stored.
    const json& steps = j.at("steps");
    bool same = own.done && steps.size() == own.steps.size();
    for (std::size_t k = 0; same && k < own.steps.size(); ++k) {
      const json& s = steps[k];
      const cal::StepOutcome& o = own.steps[k];
      const cal::Parameters best = parameters_of(s.at("best"));
      const double unit = o.step == cal::Step::ContactModulus ? 1e6 : 1.0;  // E_c's interval is in MPa
      same = s.at("status") == cal::step_status_name(o.status) && s.at("pass") == o.pass &&
             std::abs(best.angularity - o.best.angularity) <= 1e-12 &&
             std::abs(best.friction_deg - o.best.friction_deg) <= 1e-12 &&
             std::abs(best.contact_modulus / o.best.contact_modulus - 1.0) <= 1e-12 &&
             s.at("interval").at("available") == o.interval.available && s.at("interval").at("method") == o.interval.method &&
             (!o.interval.available || std::abs(s.at("interval").at("estimate").get<double>() * unit / o.interval.estimate - 1.0) <= 1e-9);
      if (!same) std::printf("  differs from the stored campaign at step %zu\n", k);
    }
    std::printf("  %s\n", same ? "the same steps, best parameters and intervals as stored: the replay is faithful"
                               : "NOT the stored campaign: the replay below says nothing of it");
    if (!same) return 1;

    cal::Settings now = stored;
    now.revision = revision;
    cal::Plan p;
    try {
      p = cal::plan(now, targets, start, history);
    } catch (const std::invalid_argument& e) {
      // A revision that changes candidates (6: the slope probe) proposes another at some entry.
      std::printf("under revision %d: it proposes other candidates (%s): it cannot be replayed from this history; "
                  "--revision %d or lower replays the same candidates\n",
                  revision, e.what(), std::min(revision - 1, 5));
      return 1;
    }
    std::printf("under revision %d:\n", revision);
    print_steps(p);
    // The same candidates: a revision that proposes others cannot be replayed from this history.
    if (!p.done) {
      std::printf("  revision %d proposes other candidates: it cannot be replayed from this history\n", revision);
      return 1;
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "dem-calibration-replay: %s: %s\n", path.c_str(), e.what());
    return 1;
  }
  return 0;
}
