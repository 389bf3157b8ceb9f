#include "job_flags.hpp"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <climits>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include "dem/input_error.hpp"
#include "dem/thread_team.hpp"

namespace demctl {

namespace {

constexpr int kMaxElements = dem::JobLimits::kMaxElements;
constexpr int kMaxThreads = dem::SampleSpec::kMaxThreads;
constexpr double kMaxGrowthRate = dem::RefdParams::kMaxGrowthRate;

double to_double(const std::string& flag, const std::string& text, const std::string& allowed) {
  const std::string t = dem::trimmed(text);
  if (t.empty()) throw UsageError(bad_flag(flag, "''", allowed));
  errno = 0;
  char* end = nullptr;
  const double v = std::strtod(t.c_str(), &end);
  if (end == t.c_str() || *end != '\0' || !std::isfinite(v) || errno == ERANGE) {
    throw UsageError(bad_flag(flag, text, allowed));
  }
  return v;
}

long long to_integer(const std::string& flag, const std::string& text, long long lo, long long hi,
                     const std::string& allowed) {
  const std::string t = dem::trimmed(text);
  long long v = 0;
  const auto [ptr, ec] = std::from_chars(t.data(), t.data() + t.size(), v);
  if (t.empty() || ec != std::errc() || ptr != t.data() + t.size() || v < lo || v > hi) {
    throw UsageError(bad_flag(flag, text, allowed));
  }
  return v;
}

std::uint64_t to_seed(const std::string& flag, const std::string& text) {
  const std::string t = dem::trimmed(text);
  std::uint64_t v = 0;
  const auto [ptr, ec] = std::from_chars(t.data(), t.data() + t.size(), v);
  if (t.empty() || ec != std::errc() || ptr != t.data() + t.size()) {
    throw UsageError(bad_flag(flag, text, "an integer 0..18446744073709551615"));
  }
  return v;
}

std::string upper(std::string s) {
  for (char& c : s) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return s;
}

class Reader;
std::string allowed_range(const std::string& flag, const Reader& fl);

/// Reads flags by name from a FlagTexts, with the conversions above.
class Reader {
 public:
  explicit Reader(const FlagTexts& f) : f_(f) {}
  const std::string& text(const std::string& name) const { return f_.text.at(name); }
  bool given(const std::string& name) const { return f_.given.count(name) != 0; }
  /// Reads a number flag (its range is core's to check: JobSpec::validate); a text that is not a
  /// finite number is refused with the flag's range as demctl says it (allowed_range).
  double real(const std::string& name) const { return to_double(name, text(name), allowed_range(name, *this)); }

 private:
  const FlagTexts& f_;
};

/// --cycles "AT[:FRACTION],...": axial strains [%] at which to unload to FRACTION of q (default 0.5).
/// The syntax only: the values are core's to check (TriaxialParams::validate).
std::vector<dem::LoadCycle> parse_cycles(const std::string& text, const std::string& allowed) {
  std::vector<dem::LoadCycle> cycles;
  if (dem::trimmed(text).empty()) return cycles;
  std::stringstream items(text);
  std::string item;
  while (std::getline(items, item, ',')) {
    const std::size_t colon = item.find(':');
    const std::string at_text = item.substr(0, colon);
    const std::string frac_text = colon == std::string::npos ? "0.5" : item.substr(colon + 1);
    try {
      cycles.push_back({to_double("--cycles", at_text, allowed) / 100.0, to_double("--cycles", frac_text, allowed)});
    } catch (const UsageError&) {
      throw UsageError(bad_flag("--cycles", text, allowed));
    }
  }
  if (!text.empty() && text.back() == ',') throw UsageError(bad_flag("--cycles", text, allowed));
  return cycles;
}

/// --snapshots "0,1,5,10,20": axial strains [%] at which to write a VTK snapshot, ascending. The
/// syntax only: the values are core's to check (TriaxialParams::validate).
std::vector<double> parse_snapshots(const std::string& text, const std::string& allowed) {
  std::vector<double> strains;
  if (dem::trimmed(text).empty()) return strains;
  std::stringstream items(text);
  std::string item;
  while (std::getline(items, item, ',')) {
    try {
      strains.push_back(to_double("--snapshots", item, allowed) / 100.0);
    } catch (const UsageError&) {
      throw UsageError(bad_flag("--snapshots", text, allowed + " (\"" + dem::trimmed(item) + "\" is not a number)"));
    }
  }
  if (!text.empty() && text.back() == ',')
    throw UsageError(bad_flag("--snapshots", text, allowed + " (an empty item at the end)"));
  return strains;
}

/// The flags whose values core checks (JobSpec::validate): the field each one sets, by the name
/// core's InputError gives it (the wire's; a list's name covers its items), and the range as demctl
/// says it, in the flag's unit, from core's limits (nullptr: core's own words).
struct CheckedFlag {
  const char* flag;
  const char* field;
  std::string (*allowed)(const Reader&);
};

// Written as people write them; the limits themselves are core's.
static_assert(dem::Material::kMaxContactModulus == 1e13 && dem::Material::kMaxDensity == 1e6);

std::string in_percent(double fraction) { return dem::shown_number(100.0 * fraction); }

const CheckedFlag kCheckedFlags[] = {
    {"--ang", "sample.angularity",
     [](const Reader&) {
       return "0 <= ang <= " + dem::shown_number(dem::SampleSpec::kMaxAngularity) + " (and the template must not be crossable)";
     }},
    {"--ec", "material.contact_modulus_pa", [](const Reader&) { return std::string("0 < E_c <= 1e7 (MPa)"); }},
    {"--alpha", "material.stiffness_ratio",
     [](const Reader&) { return "0 < alpha <= " + dem::shown_number(dem::Material::kMaxStiffnessRatio); }},
    {"--phi", "material.friction_deg", [](const Reader&) { return std::string("0 <= phi < 90 (deg)"); }},
    {"--density", "material.density_kg_per_m3", [](const Reader&) { return std::string("0 < rho <= 1e6 (kg/m^3)"); }},
    {"--damping", "material.local_damping", [](const Reader&) { return std::string("0 <= damping < 1"); }},
    {"--elements", "sample.elements", [](const Reader&) { return "an integer 1.." + std::to_string(kMaxElements); }},
    {"--rmax-rmin", "sample.rmax_over_rmin",
     [](const Reader&) { return "1 <= ratio <= " + dem::shown_number(dem::SampleSpec::kMaxRadiusRatio); }},
    {"--threads", "sample.threads", [](const Reader&) { return "an integer 1.." + std::to_string(kMaxThreads); }},
    {"--sigma0", "refd.sigma0_pa", [](const Reader&) { return std::string("0 < sigma_0 <= E_c (kPa)"); }},
    {"--growth-rate", "refd.growth_rate",
     [](const Reader&) { return "0 < rate <= " + dem::shown_number(kMaxGrowthRate) + " (per step)"; }},
    {"--growth-inertial-number", "refd.growth_inertial_number", [](const Reader&) { return std::string("0 <= I <= 1 (0: no cap)"); }},
    {"--preparation-damping", "refd.damping", [](const Reader&) { return std::string("0 <= damping < 1"); }},
    {"--frictionless-damping", "refd.frictionless_damping", [](const Reader&) { return std::string("0 <= damping < 1"); }},
    {"--fire-time-step", "refd.fire_time_step_factor",
     [](const Reader&) { return "0 (FIRE off) or 1 <= factor <= " + dem::shown_number(dem::RefdParams::kMaxFireFactor); }},
    {"--max-stiffness-ratio", "refd.max_stiffness_ratio",
     [](const Reader&) {
       return "0 (off) or " + dem::shown_number(dem::RefdParams::kMinStiffnessCap) + " <= ratio <= " +
              dem::shown_number(dem::RefdParams::kMaxStiffnessCap);
     }},
    {"--rd", "rd", [](const Reader&) { return std::string("0..100 (%)"); }},
    {"--rd-at", "rd_at",
     [](const Reader&) { return std::string("prepared, sigma3 (sigma3 only for a job that prepares its sample: not with --packing)"); }},
    {"--sigma3", "sigma3_pa",
     [](const Reader& fl) { return "> 0 and >= --sigma0 = " + dem::trimmed(fl.text("--sigma0")) + " (kPa), <= E_c"; }},
    {"--n-min", "bounds.n_min", [](const Reader&) { return std::string("0 <= n_min < 1"); }},
    {"--n-max", "bounds.n_max",
     [](const Reader& fl) {
       return "0 < n_max < 1" + (fl.given("--n-min") ? ", > --n-min = " + dem::trimmed(fl.text("--n-min")) : std::string());
     }},
    {"--final-strain", "triaxial.final_strain",
     [](const Reader&) { return "0 < eps1 <= " + in_percent(dem::TriaxialParams::kMaxFinalStrain) + " (%)"; }},
    {"--inertial-number", "triaxial.inertial_number",
     [](const Reader&) { return "0 < I <= " + dem::shown_number(dem::TriaxialParams::kMaxInertialNumber); }},
    {"--strain-rate", "triaxial.strain_rate_per_s",
     [](const Reader&) { return "0 < rate <= " + dem::shown_number(dem::TriaxialParams::kMaxStrainRate) + " (1/s)"; }},
    {"--sample-interval", "triaxial.sample_interval",
     [](const Reader& fl) { return "0 < interval <= --final-strain = " + dem::trimmed(fl.text("--final-strain")) + " (%)"; }},
    {"--initial-sample-interval", "triaxial.initial_sample_interval",
     [](const Reader& fl) {
       return "0 < interval <= --sample-interval = " + dem::trimmed(fl.text("--sample-interval")) + " (%)";
     }},
    {"--cycles", "triaxial.cycles",
     [](const Reader& fl) {
       return "a list AT[:FRACTION],... of increasing axial strains 0 < AT < --final-strain = " +
              dem::trimmed(fl.text("--final-strain")) + " (%), FRACTION of q in [0, 1) (default 0.5), at most " +
              std::to_string(dem::TriaxialParams::kMaxCycles);
     }},
    {"--snapshots", "triaxial.snapshot_strains",
     [](const Reader& fl) {
       return "a list of ascending axial strains 0 <= eps1 <= --final-strain = " + dem::trimmed(fl.text("--final-strain")) +
              " (%), at most " + std::to_string(dem::TriaxialParams::kMaxSnapshots);
     }},
    {"--packing", "packing", nullptr},
};

std::string allowed_range(const std::string& flag, const Reader& fl) {
  for (const CheckedFlag& c : kCheckedFlags)
    if (flag == c.flag && c.allowed) return c.allowed(fl);
  return "a number";
}

/// The flag that set `field` (InputError::field: "triaxial.cycles[2].at_strain" is --cycles'), or
/// nullptr for a field no flag sets.
const CheckedFlag* flag_of(const std::string& field) {
  for (const CheckedFlag& c : kCheckedFlags) {
    const std::string name = c.field;
    if (field == name || (field.rfind(name, 0) == 0 && (field[name.size()] == '[' || field[name.size()] == ' ')))
      return &c;
  }
  return nullptr;
}

/// Which snapshot strain core refused, and how, in --snapshots' unit: " (6 is out of range)".
std::string snapshot_detail(const std::string& field, const dem::TriaxialParams& t) {
  const std::string list = "triaxial.snapshot_strains[";
  if (field.rfind(list, 0) != 0) return {};
  const std::size_t k = std::stoul(field.substr(list.size()));
  if (k >= t.snapshot_strains.size()) return {};
  const double v = t.snapshot_strains[k];
  const std::string shown = dem::shown_number(100.0 * v);
  if (!(v >= 0.0 && v <= t.final_strain)) return " (" + shown + " is out of range)";
  return k > 0 ? " (" + shown + " does not follow " + dem::shown_number(100.0 * t.snapshot_strains[k - 1]) + ")" : "";
}

std::string read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw UsageError(bad_flag("--packing", path, "a readable packing file (x y z r clumpId per line)"));
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

}  // namespace

std::string bad_flag(const std::string& flag, const std::string& value, const std::string& allowed) {
  return flag + " = " + value + ": allowed " + allowed;
}

int default_threads() { return std::clamp(dem::available_cpus(), 1, static_cast<int>(kMaxThreads)); }

void JobFlagSet::add(CLI::App* app, const std::string& name, const std::string& default_text, const std::string& help) {
  Flag& flag = flags_[name];
  flag.text = default_text;
  flag.opt = app->add_option(name, flag.text, help);
  const bool integer = name == "--elements" || name == "--seed" || name == "--threads";
  flag.opt->type_name(name == "--model"     ? "1R|2R|3R|4R"
                      : name == "--rd-at" ? "prepared|sigma3"
                      : name == "--packing" ? "FILE"
                      : integer             ? "INT"
                                            : "NUM");
  if (!default_text.empty()) flag.opt->default_str(default_text);
}

JobFlagSet::JobFlagSet(CLI::App* app, dem::JobKind kind, bool with_threads) : kind_(kind) {
  // Every default is core's (the values GetDefaults sends other clients), in the flag's unit.
  const dem::Material material;
  const dem::SampleSpec sample;
  add(app, "--model", std::to_string(sample.spheres_per_element) + "R", "element model: 1R | 2R | 3R | 4R (spheres per element)");
  add(app, "--ang", dem::shown_number(sample.angularity), "angularity ang = d/(2R) (eq. 7), >= 0; the template must not be crossable");
  add(app, "--ec", dem::shown_number(material.contact_modulus / 1e6), "contact modulus E_c [MPa], > 0 (k_n = E_c R, eq. 1)");
  add(app, "--alpha", dem::shown_number(material.stiffness_ratio), "stiffness ratio alpha = k_s/k_n, > 0 (eq. 2)");
  add(app, "--phi", dem::shown_number(material.friction_deg), "microscopic friction angle phi_mu [deg], 0 <= phi < 90");
  add(app, "--density", dem::shown_number(material.density), "grain density rho [kg/m^3], > 0");
  add(app, "--damping", dem::shown_number(material.local_damping), "Cundall local damping, 0 <= damping < 1");
  add(app, "--elements", std::to_string(sample.elements), "number of elements, 1.." + std::to_string(kMaxElements));
  add(app, "--rmax-rmin", dem::shown_number(sample.rmax_over_rmin), "R_max/R_min, >= 1 (radii uniform in [R_min, R_max])");
  add(app, "--sigma0", dem::shown_number(dem::RefdParams{}.sigma0 / 1e3), "REFD wall stress sigma_0 [kPa], > 0");
  add(app, "--growth-rate", dem::shown_number(dem::RefdParams{}.growth_rate),
      "REFD relative radius growth per step, 0 < rate <= " + dem::shown_number(kMaxGrowthRate));
  add(app, "--growth-inertial-number", dem::shown_number(dem::RefdParams{}.growth_inertial_number),
      "REFD growth cap once the elements touch, as Roux's inertial number of the growth, 0 <= I <= 1 (0: none)");
  add(app, "--preparation-damping", dem::shown_number(dem::RefdParams{}.damping),
      "local damping during REFD and the sample at RD (--damping from the isotropic compression on), 0 <= damping < 1");
  add(app, "--frictionless-damping", dem::shown_number(dem::RefdParams{}.frictionless_damping),
      "local damping of the REFD stage at phi_mu = 0 (n_min), 0 <= damping < 1");
  add(app, "--fire-time-step", dem::shown_number(dem::RefdParams{}.fire_time_step_factor),
      "REFD stages that lower phi_mu: FIRE relaxation, its time step up to this multiple of the stable one, 0 (off) or 1..10");
  add(app, "--max-stiffness-ratio", dem::shown_number(dem::RefdParams{}.max_stiffness_ratio),
      "largest E_c/sigma_0 during the preparation (a stiffer material is prepared softer, then restored), 0 (off) or 100..1e12");
  add(app, "--seed", std::to_string(sample.seed), "random seed (same seed, same sample), 0..2^64-1");
  if (with_threads) {
    add(app, "--threads", "",
        "OpenMP threads, 1.." + std::to_string(kMaxThreads) +
            " (default: hardware concurrency; results do not depend on it)");
    flags_["--threads"].opt->default_str(std::to_string(default_threads()));
  }
  if (kind == dem::JobKind::PorosityBounds) return;
  add(app, "--rd", "", "target relative density RD [%] (eq. 8), 0..100 (required), where --rd-at says");
  add(app, "--rd-at", dem::rd_at_name(dem::JobSpec{}.rd_at),
      "where --rd is meant: prepared = the sample as prepared at sigma_0 (one preparation serves every sigma_3; "
      "the compression to sigma_3 then densifies it), sigma3 = after the isotropic compression to sigma_3, as a "
      "laboratory and the paper's Table 3 report it (the sample is prepared again at corrected targets until it is "
      "within 0.5 point, at most 4 preparations)");
  add(app, "--sigma3", "", "confining stress sigma_3 [kPa], >= sigma_0 (required)");
  add(app, "--n-min", "", "porosity bound n_min, with --n-max to skip the REFD bounds run");
  add(app, "--n-max", "", "porosity bound n_max, given with --n-min");
  if (kind == dem::JobKind::Sample) return;
  const dem::TriaxialParams t;
  add(app, "--final-strain", dem::shown_number(100.0 * t.final_strain), "stop at this axial strain eps1 [%], 0 < eps1 <= 90");
  add(app, "--inertial-number", dem::shown_number(t.inertial_number),
      "Roux's reduced strain rate I = rate sqrt(m/(a sigma3)), m the mean element mass, a the diameter of a sphere of mass m (paper 5.2), 0 < I <= 0.1");
  add(app, "--strain-rate", "", "axial strain rate [1/s], > 0 (instead of --inertial-number)");
  add(app, "--sample-interval", dem::shown_number(100.0 * t.sample_interval), "record a sample every this much eps1 [%]");
  add(app, "--initial-sample-interval", dem::shown_number(100.0 * t.initial_sample_interval),
      "... and this much in the first 1% and through cycles [%]");
  add(app, "--cycles", "", "unload-reload cycles AT[:FRACTION],...: at eps1 = AT [%] unload to FRACTION of q");
  add(app, "--snapshots", "",
      "VTK snapshots for ParaView at these axial strains [%], e.g. 0,1,5,10,20 (ascending, 0..--final-strain): "
      "run: --out DIR/snapshots; submit: fetched by `demctl results ID --snapshots DIR`");
  add(app, "--packing", "",
      "start from this packing (x y z r clumpId, ../shared/bench format) instead of preparing one; "
      "the RD is known only with --n-min --n-max");
}

FlagTexts JobFlagSet::texts() const {
  FlagTexts t;
  for (const auto& [name, flag] : flags_) {
    t.text[name] = flag.text;
    if (flag.opt->count() > 0) t.given.insert(name);
  }
  return t;
}

std::set<std::string> JobFlagSet::names() const {
  std::set<std::string> n;
  for (const auto& kv : flags_) n.insert(kv.first);
  return n;
}

JobOptions validate_job_flags(dem::JobKind kind, const FlagTexts& flags, const std::string& where, FlagsMake make) {
  const bool base = make == FlagsMake::CampaignBase;
  const Reader fl(flags);
  JobOptions o;
  o.kind = kind;
  dem::JobSpec& s = o.spec;
  s.kind = kind;

  // What the flags say, converted to SI; the ranges are core's (below).
  const std::string model = upper(dem::trimmed(fl.text("--model")));
  if (model != "1R" && model != "2R" && model != "3R" && model != "4R") {
    throw UsageError(bad_flag("--model", fl.text("--model"), "1R, 2R, 3R, 4R"));
  }
  o.model = model;
  s.sample.spheres_per_element = model[0] - '0';
  s.sample.angularity = fl.real("--ang");
  s.material.contact_modulus = 1e6 * fl.real("--ec");
  s.material.stiffness_ratio = fl.real("--alpha");
  s.material.friction_deg = fl.real("--phi");
  s.material.density = fl.real("--density");
  s.material.local_damping = fl.real("--damping");
  const auto integer = [&fl](const std::string& flag, long long lo, long long hi) {
    return to_integer(flag, fl.text(flag), lo, hi, allowed_range(flag, fl));
  };
  s.sample.elements = static_cast<int>(integer("--elements", INT_MIN, INT_MAX));
  s.sample.rmax_over_rmin = fl.real("--rmax-rmin");
  s.refd.sigma0 = 1e3 * fl.real("--sigma0");
  s.refd.growth_rate = fl.real("--growth-rate");
  s.refd.growth_inertial_number = fl.real("--growth-inertial-number");
  s.refd.damping = fl.real("--preparation-damping");
  s.refd.frictionless_damping = fl.real("--frictionless-damping");
  s.refd.fire_time_step_factor = fl.real("--fire-time-step");
  s.refd.max_stiffness_ratio = fl.real("--max-stiffness-ratio");
  s.sample.seed = to_seed("--seed", fl.text("--seed"));
  s.sample.threads = fl.given("--threads") ? static_cast<int>(integer("--threads", INT_MIN, INT_MAX)) : default_threads();

  if (kind != dem::JobKind::PorosityBounds) {
    const std::string at = dem::trimmed(fl.text("--rd-at"));
    if (at == dem::rd_at_name(dem::RdAt::Preparation))
      s.rd_at = dem::RdAt::Preparation;
    else if (at == dem::rd_at_name(dem::RdAt::Sigma3))
      s.rd_at = dem::RdAt::Sigma3;
    else
      throw UsageError(bad_flag("--rd-at", fl.text("--rd-at"), "prepared, sigma3"));
  }
  const bool with_packing = kind == dem::JobKind::Triaxial && fl.given("--packing");
  if (kind != dem::JobKind::PorosityBounds && !base) {
    if (with_packing) {
      if (fl.given("--rd"))
        throw UsageError(bad_flag("--rd", fl.text("--rd"), "no --rd with --packing (the packing is sheared as it is)"));
    } else {
      if (!fl.given("--rd")) throw UsageError("--rd is missing: allowed 0..100 (%), required by " + where);
      o.rd_percent = fl.real("--rd");
    }
    s.rd = o.rd_percent / 100.0;
    if (!fl.given("--sigma3")) {
      throw UsageError("--sigma3 is missing: allowed >= --sigma0 (kPa), required by " + where);
    }
    o.sigma3_kpa = fl.real("--sigma3");
    s.sigma3 = 1e3 * o.sigma3_kpa;
    const bool has_min = fl.given("--n-min"), has_max = fl.given("--n-max");
    if (has_min != has_max) {
      const std::string given = has_min ? "--n-min" : "--n-max";
      const std::string other = has_min ? "--n-max" : "--n-min";
      throw UsageError(bad_flag(given, fl.text(given), "only together with " + other + " (both or neither)"));
    }
    if (has_min) {
      dem::PorosityBounds b;
      b.n_min = fl.real("--n-min");
      b.n_max = fl.real("--n-max");
      o.n_min = b.n_min;
      o.n_max = b.n_max;
      s.bounds = b;
      s.bounds_given = true;
    }
  }
  if (kind == dem::JobKind::Triaxial) {
    dem::TriaxialParams& t = s.triaxial;
    t.final_strain = base && !fl.given("--final-strain") ? 0.0 : fl.real("--final-strain") / 100.0;
    t.inertial_number = fl.real("--inertial-number");
    if (fl.given("--strain-rate")) {
      if (fl.given("--inertial-number"))
        throw UsageError(bad_flag("--strain-rate", fl.text("--strain-rate"), "either --strain-rate or --inertial-number"));
      t.strain_rate = fl.real("--strain-rate");
      // 0 would mean "from the inertial number" to core: a rate given is a rate.
      if (!(t.strain_rate > 0.0))
        throw UsageError(bad_flag("--strain-rate", fl.text("--strain-rate"), allowed_range("--strain-rate", fl)));
    }
    t.sample_interval = fl.real("--sample-interval") / 100.0;
    t.initial_sample_interval = fl.real("--initial-sample-interval") / 100.0;
    t.cycles = parse_cycles(fl.text("--cycles"), allowed_range("--cycles", fl));
    t.snapshot_strains = parse_snapshots(fl.text("--snapshots"), allowed_range("--snapshots", fl));
    if (with_packing) {
      o.packing_path = fl.text("--packing");
      s.packing = read_file(o.packing_path);
      s.packing_name = o.packing_path;
      if (s.packing.empty()) throw UsageError(bad_flag("--packing", o.packing_path, "a packing file with spheres (it is empty)"));
    }
  }

  // Every range is core's: its refusal names the field, which names the flag.
  try {
    if (base)
      s.validate_campaign_base();
    else
      s.validate();
  } catch (const dem::InputError& e) {
    // The template must not let the smallest sphere through it (paper 2.2): --ang with its context.
    if (e.field() == dem::JobSpec::kCrossingField)
      throw UsageError("--ang = " + fl.text("--ang") + " (--model " + o.model + ", --rmax-rmin " + fl.text("--rmax-rmin") +
                       "): " + one_line(e.value()));
    const CheckedFlag* c = flag_of(e.field());
    if (!c) throw UsageError("invalid input: " + one_line(e.what()));
    const std::string& text = fl.text(c->flag);
    if (!c->allowed) throw UsageError(std::string(c->flag) + " = " + text + ": " + one_line(e.what()));
    throw UsageError(bad_flag(c->flag, text, c->allowed(fl) + snapshot_detail(e.field(), s.triaxial)));
  } catch (const std::invalid_argument& e) {
    throw UsageError("invalid input: " + one_line(e.what()));
  }
  return o;
}

}  // namespace demctl
