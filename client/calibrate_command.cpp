#include "calibrate_command.hpp"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <stdexcept>
#include <vector>

#include "campaign_listing.hpp"
#include "cli_support.hpp"
#include "convert.hpp"
#include "dem/calibration.hpp"
#include "dem/input_error.hpp"
#include "listing.hpp"
#include "service_command.hpp"

namespace demctl {

namespace {

bool to_real(const std::string& text, double& v) {
  const std::string t = dem::trimmed(text);
  if (t.empty()) return false;
  errno = 0;
  char* end = nullptr;
  v = std::strtod(t.c_str(), &end);
  return end != t.c_str() && *end == '\0' && std::isfinite(v) && errno != ERANGE;
}

/// The campaign flags whose values core checks (calibration::Settings::validate): the field each sets,
/// as core's InputError names it (a range's covers its .min and .max), and the range as demctl says
/// it, in the flag's unit, from core's limits.
struct SettingFlag {
  const char* flag;
  const char* field;
  std::string allowed;
};

const std::vector<SettingFlag>& setting_flags() {
  using S = dem::calibration::Settings;
  const auto tol = [](double max, const char* unit) { return "0 < tol <= " + num(max) + unit; };
  const auto range = [](const dem::calibration::Range& limits, double scale, const char* unit) {
    return "MIN:MAX with " + num(limits.min / scale) + " <= MIN <= MAX <= " + num(limits.max / scale) + unit +
           " (MIN = MAX: fixed)";
  };
  static const std::vector<SettingFlag> flags = {
      {"--budget", "settings.budget", "an integer 1.." + std::to_string(S::kMaxBudget)},
      {"--candidates", "settings.candidates_per_round", "an integer 1.." + std::to_string(S::kMaxCandidatesPerRound)},
      {"--replicates", "settings.replicates", "an integer 1.." + std::to_string(S::kMaxReplicates)},
      {"--passes", "settings.max_passes", "an integer 1.." + std::to_string(S::kMaxPasses)},
      {"--tol-phi-c", "settings.tolerance_phi_c_deg", tol(S::kMaxToleranceDeg, " (deg)")},
      {"--tol-nu0", "settings.tolerance_nu0", tol(S::kMaxToleranceNu0, "")},
      {"--tol-e0", "settings.tolerance_e0", tol(100.0 * S::kMaxToleranceE0, " (%)")},
      {"--tol-phi-peak", "settings.tolerance_phi_peak_deg", tol(S::kMaxToleranceDeg, " (deg)")},
      {"--tol-psi", "settings.tolerance_psi_deg", tol(S::kMaxToleranceDeg, " (deg)")},
      {"--ang-range", "settings.angularity", range(S::kAngularityLimits, 1.0, "")},
      {"--alpha-range", "settings.stiffness_ratio", range(S::kStiffnessRatioLimits, 1.0, "")},
      {"--ec-range", "settings.contact_modulus_pa", range(S::kContactModulusLimits, 1e6, " (MPa)")},
      {"--phi-range", "settings.friction_deg", range(S::kFrictionLimits, 1.0, " (deg)")},
  };
  return flags;
}

const std::string& setting_allowed(const std::string& flag) {
  for (const SettingFlag& f : setting_flags())
    if (flag == f.flag) return f.allowed;
  throw std::logic_error("no campaign flag " + flag);
}

/// A flag's text refused with its range as demctl says it.
[[noreturn]] void refuse_setting(const FlagTexts& f, const std::string& name) {
  const std::string& t = f.text.at(name);
  throw UsageError(bad_flag(name, t.empty() ? "''" : t, setting_allowed(name)));
}

double real_flag(const FlagTexts& f, const std::string& name) {
  double v = 0.0;
  if (!to_real(f.text.at(name), v)) refuse_setting(f, name);
  return v;
}

int int_flag(const FlagTexts& f, const std::string& name) {
  const std::string t = dem::trimmed(f.text.at(name));
  int v = 0;
  const auto [ptr, ec] = std::from_chars(t.data(), t.data() + t.size(), v);
  if (t.empty() || ec != std::errc() || ptr != t.data() + t.size()) refuse_setting(f, name);
  return v;
}

/// MIN:MAX, both scaled by `scale`; MIN = MAX fixes the parameter (its step is skipped).
dem::calibration::Range range_flag(const FlagTexts& f, const std::string& name, double scale) {
  const std::string& t = f.text.at(name);
  const std::size_t colon = t.find(':');
  double a = 0.0, b = 0.0;
  if (colon == std::string::npos || !to_real(t.substr(0, colon), a) || !to_real(t.substr(colon + 1), b))
    refuse_setting(f, name);
  return {a * scale, b * scale};
}

std::string range_text(const dem::calibration::Range& r, double scale) {
  return num(r.min / scale) + ":" + num(r.max / scale);
}

const char* kHiddenJobFlags[][2] = {
    {"--rd", "not a flag of calibrate (the server takes RD from the experiment)"},
    {"--rd-at", "not a flag of calibrate (the server takes RD from the experiment)"},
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
  add("--experiment", "", "NAME",
      "the imported experiment to calibrate against (required; demctl experiment list); several at once: repeat "
      "the flag or give a comma list (e.g. two sigma3 at one RD): every candidate runs at each, and each step's "
      "target must be met at all of them, at most " + std::to_string(dem::calibration::kMaxExperiments));
  // Repeated or comma-separated: one text, "A,B" (split and checked in validate_calibrate_flags).
  flags_["--experiment"].second->delimiter(',')->multi_option_policy(CLI::MultiOptionPolicy::Join);
  add("--budget", std::to_string(d.budget), "INT", "triaxial jobs of the whole campaign, 1..1000");
  add("--candidates", std::to_string(d.candidates_per_round), "INT", "candidates per round (run in parallel), 1..16");
  add("--replicates", std::to_string(d.replicates), "INT",
      "replicate samples per candidate (seeds SEED..SEED+R-1; each a job of the budget), 1..10; with 2 or more each "
      "step reports a 95 % interval for its parameter");
  add("--passes", std::to_string(d.max_passes), "INT",
      "passes of the four steps per model, 1..10: when phi_c is off its tolerance after step (d) (phi_mu moves it "
      "too), the four steps run again from the best values; 1: one pass");
  add("--tol-phi-c", num(d.tolerance_phi_c_deg), "DEG", "tolerance on phi_c [deg] (step a), 0 < tol <= 10");
  add("--tol-nu0", num(d.tolerance_nu0), "NUM", "tolerance on nu0 (step b), 0 < tol <= 0.5");
  add("--tol-e0", num(100.0 * d.tolerance_E0), "PERCENT", "relative tolerance on E0 [%] (step c), 0 < tol <= 100");
  add("--tol-phi-peak", num(d.tolerance_phi_peak_deg), "DEG", "tolerance on phi_peak [deg] (step d), 0 < tol <= 10");
  add("--tol-psi", num(d.tolerance_psi_deg), "DEG",
      "the closing check's tolerance on psi [deg] (after step d; outside it the campaign switches 2R -> 3R -> 4R "
      "and calibrates all four again), 0 < tol <= 10");
  add("--ang-range", range_text(d.angularity, 1.0), "MIN:MAX",
      "search range of ang, within 0:10 (after a model switch clamped below the model's crossing limit, 3R/4R "
      "1.3012 at R_max/R_min 2)");
  add("--alpha-range", range_text(d.stiffness_ratio, 1.0), "MIN:MAX", "search range of alpha, within 1e-06:10");
  add("--ec-range", range_text(d.contact_modulus, 1e6), "MIN:MAX", "search range of E_c [MPa], within 0.001:1e+07");
  add("--phi-range", range_text(d.friction_deg, 1.0), "MIN:MAX", "search range of phi_mu [deg], within 0:89");
  app->add_flag("--no-model-switch", no_model_switch_,
                "keep the starting model: no 2R -> 3R in step (a) when 2R cannot reach phi_c, and no switch when psi "
                "misses the experiment's after step (d)");
  app->add_flag("--no-early-stop", no_early_stop_,
                "run every candidate to the final strain: without it, a step (d) candidate whose streamed curve already "
                "shows phi_peak above the target + tolerance is cancelled and counted as stopped early");
  app->footer(
      "Starts a calibration campaign on the server (paper 4.4, Fig. 18): (a) ang -> phi_c (2R, then 3R "
      "when 2R cannot reach it), (b) alpha -> nu0, (c) E_c -> E0, (d) phi_mu -> phi_peak, each against the "
      "experiment's value; again from the best values while phi_c is off its tolerance after (d) (--passes); then "
      "psi against the experiment's (--tol-psi): outside it, the next model (2R -> 3R -> 4R) and all four steps "
      "again. Starting values when not given: --model 2R --ang 1.0 --alpha 0.1 --ec 800 (MPa) "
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
  return validate_calibrate_flags(job_texts(), campaign_texts(), no_model_switch_, where, no_early_stop_);
}

namespace {

/// --experiment's names ("A,B": repeated flags joined by ','), each a valid name, none twice, at most
/// kMaxExperiments. Throws UsageError naming the flag and the value.
std::vector<std::string> experiment_names(const std::string& text) {
  std::vector<std::string> names;
  std::size_t from = 0;
  for (;;) {
    const std::size_t comma = text.find(',', from);
    names.push_back(dem::trimmed(text.substr(from, comma == std::string::npos ? std::string::npos : comma - from)));
    if (comma == std::string::npos) break;
    from = comma + 1;
  }
  for (std::size_t k = 0; k < names.size(); ++k) {
    check_name("--experiment", names[k]);
    for (std::size_t j = 0; j < k; ++j)
      if (names[j] == names[k])
        throw UsageError(bad_flag("--experiment", names[k], "each experiment once (it was given twice)"));
  }
  if (std::ssize(names) > dem::calibration::kMaxExperiments)
    throw UsageError(bad_flag("--experiment", text,
                              "at most " + std::to_string(dem::calibration::kMaxExperiments) + " experiments"));
  return names;
}

}  // namespace

CalibrateOptions validate_calibrate_flags(const FlagTexts& job_in, const FlagTexts& c, bool no_model_switch,
                                          const std::string& where, bool no_early_stop) {
  if (!c.given.count("--experiment"))
    throw UsageError("--experiment is missing: allowed the NAME of an imported experiment, required by " + where);
  const std::vector<std::string> experiments = experiment_names(c.text.at("--experiment"));
  const FlagTexts& job = job_in;
  for (const auto& h : kHiddenJobFlags)
    if (job.given.count(h[0])) throw UsageError(bad_flag(h[0], job.text.at(h[0]), h[1]));
  std::string model = dem::trimmed(job.text.at("--model"));
  for (char& ch : model) ch = static_cast<char>(std::toupper(static_cast<unsigned char>(ch)));
  if (model != "2R" && model != "3R") throw UsageError(bad_flag("--model", job.text.at("--model"), "2R, 3R"));
  // rd, sigma3 and (unless given) the final strain are the experiment's: the server sets them.
  const JobOptions jo = validate_job_flags(dem::JobKind::Triaxial, job, where, FlagsMake::CampaignBase);

  dem::calibration::Settings s;
  s.budget = int_flag(c, "--budget");
  s.candidates_per_round = int_flag(c, "--candidates");
  s.replicates = int_flag(c, "--replicates");
  s.max_passes = int_flag(c, "--passes");
  s.tolerance_phi_c_deg = real_flag(c, "--tol-phi-c");
  s.tolerance_nu0 = real_flag(c, "--tol-nu0");
  s.tolerance_E0 = real_flag(c, "--tol-e0") / 100.0;
  s.tolerance_phi_peak_deg = real_flag(c, "--tol-phi-peak");
  s.tolerance_psi_deg = real_flag(c, "--tol-psi");
  s.angularity = range_flag(c, "--ang-range", 1.0);
  s.stiffness_ratio = range_flag(c, "--alpha-range", 1.0);
  s.contact_modulus = range_flag(c, "--ec-range", 1e6);
  s.friction_deg = range_flag(c, "--phi-range", 1.0);
  // The ranges are core's: its refusal names the field, which names the flag.
  try {
    s.validate();
  } catch (const dem::InputError& e) {
    for (const SettingFlag& f : setting_flags()) {
      const std::string field = f.field;
      if (e.field() == field || e.field().rfind(field + ".", 0) == 0) refuse_setting(c, f.flag);
    }
    throw UsageError("invalid calibration settings: " + one_line(e.what()));
  }
  s.switch_to_3r = !no_model_switch;
  s.early_stop = !no_early_stop;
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

  CalibrateOptions o;
  o.spec.set_experiment(experiments.front());
  for (std::size_t k = 1; k < experiments.size(); ++k) o.spec.add_more_experiments(experiments[k]);
  *o.spec.mutable_base() = dem::wire::to_proto(jo.spec);
  *o.spec.mutable_settings() = dem::wire::to_proto(s);
  return o;
}

namespace {

int calibrate(ServiceClient& client, const CalibrateOptions& o) {
  dem::v1::StartCampaignRequest request;
  *request.mutable_spec() = o.spec;
  dem::v1::Campaign c;
  auto context = ServiceClient::call_context();
  client.check(client.stub().StartCampaign(context.get(), request, &c));
  const dem::v1::CampaignSpec& spec = c.has_spec() ? c.spec() : o.spec;
  const dem::v1::JobSpec& b = spec.base();
  std::string text = "campaign " + std::to_string(c.id()) + " (" + dem::wire::state_name(c.state()) +
                     ") calibrating against experiment" + (spec.more_experiments_size() > 0 ? "s " : " ") +
                     spec.experiment();
  for (const std::string& name : spec.more_experiments()) text += ", " + name;
  text += spec.more_experiments_size() > 0 ? " (every candidate at each)\n" : "\n";
  text += "start: " + model_name(b.sample().spheres_per_element()) + ", ang = " + num(b.sample().angularity()) +
          ", alpha = " + num(b.material().stiffness_ratio()) + ", E_c = " +
          num(b.material().contact_modulus_pa() / 1e6) + " MPa, phi_mu = " + num(b.material().friction_deg()) +
          " deg; " + std::to_string(b.sample().elements()) + " elements, RD = " + num(100.0 * b.rd(), "%.4g") +
          " %, sigma3 = " + num(b.sigma3_pa() / 1e3) + " kPa, to eps1 = " +
          num(100.0 * b.triaxial().final_strain(), "%.4g") + " %\n";
  const dem::v1::CalibrationSettings& s = spec.settings();
  const int replicates = std::max(1, s.replicates());
  text += "budget " + std::to_string(s.budget()) + " jobs, " + std::to_string(s.candidates_per_round()) +
          " per round" +
          (replicates > 1 ? ", " + std::to_string(replicates) + " replicates each (seeds " +
                                std::to_string(b.sample().seed()) + ".." +
                                std::to_string(b.sample().seed() + static_cast<std::uint64_t>(replicates - 1)) + ")"
                          : std::string()) +
          (c.sweep().empty() ? "" : "; jobs in sweep " + c.sweep()) + "\n";
  if (c.experiments_size() > 1) {
    for (const dem::v1::CampaignExperiment& x : c.experiments())
      text += "targets at " + x.name() + " (RD = " + num(100.0 * x.rd(), "%.4g") + " %, sigma3 = " +
              num(x.sigma3_pa() / 1e3) + " kPa, to eps1 = " + num(100.0 * x.final_strain(), "%.4g") +
              " %): " + macro_text(x.target()) + "\n";
  } else if (c.has_target()) {
    text += "targets: " + macro_text(c.target()) + "\n";
  }
  print(text + std::to_string(c.id()) + "\n");
  return 0;
}

struct CalibrateCommandFlags {
  explicit CalibrateCommandFlags(CLI::App& app)
      : leaf(app, "calibrate", "start a calibration campaign against an imported experiment "
                                             "(paper 4.4, Fig. 18); prints the campaign id as the last line"),
        flags(leaf.app()) {}
  CLI::App* app() const { return leaf.app(); }

  Run check() const {
    leaf.reject_extras();
    const CalibrateOptions o = flags.options("calibrate");
    return leaf.run([o](ServiceClient& client) { return calibrate(client, o); });
  }

  ServiceLeaf leaf;
  CalibrateFlags flags;
};

}  // namespace

Command add_calibrate_command(CLI::App& app) { return make_command<CalibrateCommandFlags>(app); }

}  // namespace demctl
