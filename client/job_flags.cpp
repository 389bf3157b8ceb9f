#include "job_flags.hpp"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include "dem/element_template.hpp"
#include "dem/thread_team.hpp"

namespace demctl {

namespace {

constexpr int kMaxElements = 10'000'000;
constexpr int kMaxThreads = 1024;
constexpr double kMaxGrowthRate = 0.01;  // as dem::RefdParams::validate
constexpr int kMaxCycles = 100;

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

/// Reads flags by name from a FlagTexts, with the conversions above.
class Reader {
 public:
  explicit Reader(const FlagTexts& f) : f_(f) {}
  const std::string& text(const std::string& name) const { return f_.text.at(name); }
  bool given(const std::string& name) const { return f_.given.count(name) != 0; }
  /// Reads a real flag and checks ok(v); `allowed` is the range as the user reads it.
  template <class Ok>
  double real(const std::string& name, const std::string& allowed, Ok ok) const {
    const double v = to_double(name, text(name), allowed);
    if (!ok(v)) throw UsageError(bad_flag(name, text(name), allowed));
    return v;
  }

 private:
  const FlagTexts& f_;
};

/// --cycles "AT[:FRACTION],...": axial strains [%] at which to unload to FRACTION of q (default 0.5).
std::vector<dem::LoadCycle> parse_cycles(const std::string& text, double final_strain_percent) {
  std::vector<dem::LoadCycle> cycles;
  const std::string allowed = "a list AT[:FRACTION],... of increasing axial strains 0 < AT < --final-strain = " +
                              dem::shown_number(final_strain_percent) + " (%), FRACTION of q in [0, 1) (default 0.5)";
  if (dem::trimmed(text).empty()) return cycles;
  std::stringstream items(text);
  std::string item;
  double previous = 0.0;
  while (std::getline(items, item, ',')) {
    const std::size_t colon = item.find(':');
    const std::string at_text = item.substr(0, colon);
    const std::string frac_text = colon == std::string::npos ? "0.5" : item.substr(colon + 1);
    double at = 0.0, frac = 0.0;
    try {
      at = to_double("--cycles", at_text, allowed);
      frac = to_double("--cycles", frac_text, allowed);
    } catch (const UsageError&) {
      throw UsageError(bad_flag("--cycles", text, allowed));
    }
    if (!(at > previous && at < final_strain_percent && frac >= 0.0 && frac < 1.0) ||
        cycles.size() >= static_cast<std::size_t>(kMaxCycles)) {
      throw UsageError(bad_flag("--cycles", text, allowed + ", at most " + std::to_string(kMaxCycles)));
    }
    cycles.push_back({at / 100.0, frac});
    previous = at;
  }
  return cycles;
}

/// --snapshots "0,1,5,10,20": axial strains [%] at which to write a VTK snapshot, ascending.
std::vector<double> parse_snapshots(const std::string& text, double final_strain_percent) {
  const std::size_t max_count = dem::TriaxialParams::kMaxSnapshots;
  const std::string allowed = "a list of ascending axial strains 0 <= eps1 <= --final-strain = " +
                              dem::shown_number(final_strain_percent) + " (%), at most " + std::to_string(max_count);
  std::vector<double> strains;
  if (dem::trimmed(text).empty()) return strains;
  std::stringstream items(text);
  std::string item;
  double previous = -1.0;
  while (std::getline(items, item, ',')) {
    double v = 0.0;
    try {
      v = to_double("--snapshots", item, allowed);
    } catch (const UsageError&) {
      throw UsageError(bad_flag("--snapshots", text, allowed + " (\"" + dem::trimmed(item) + "\" is not a number)"));
    }
    if (!(v >= 0.0 && v <= final_strain_percent))
      throw UsageError(bad_flag("--snapshots", text, allowed + " (" + dem::shown_number(v) + " is out of range)"));
    if (!(v > previous))
      throw UsageError(bad_flag("--snapshots", text, allowed + " (" + dem::shown_number(v) + " does not follow " + dem::shown_number(previous) + ")"));
    if (strains.size() >= max_count) throw UsageError(bad_flag("--snapshots", text, allowed));
    strains.push_back(v / 100.0);
    previous = v;
  }
  if (!text.empty() && text.back() == ',')
    throw UsageError(bad_flag("--snapshots", text, allowed + " (an empty item at the end)"));
  return strains;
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
  flag.opt->type_name(name == "--model" ? "1R|2R|3R|4R" : name == "--packing" ? "FILE" : integer ? "INT" : "NUM");
  if (!default_text.empty()) flag.opt->default_str(default_text);
}

JobFlagSet::JobFlagSet(CLI::App* app, dem::JobKind kind, bool with_threads) : kind_(kind) {
  add(app, "--model", "3R", "element model: 1R | 2R | 3R | 4R (spheres per element)");
  add(app, "--ang", "1.3", "angularity ang = d/(2R) (eq. 7), >= 0; the template must not be crossable");
  add(app, "--ec", "800", "contact modulus E_c [MPa], > 0 (k_n = E_c R, eq. 1)");
  add(app, "--alpha", "0.1", "stiffness ratio alpha = k_s/k_n, > 0 (eq. 2)");
  add(app, "--phi", "19", "microscopic friction angle phi_mu [deg], 0 <= phi < 90");
  add(app, "--density", "2650", "grain density rho [kg/m^3], > 0");
  add(app, "--damping", "0.2", "Cundall local damping, 0 <= damping < 1");
  add(app, "--elements", "8000", "number of elements, 1.." + std::to_string(kMaxElements));
  add(app, "--rmax-rmin", "2", "R_max/R_min, >= 1 (radii uniform in [R_min, R_max])");
  add(app, "--sigma0", "1", "REFD wall stress sigma_0 [kPa], > 0");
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
  add(app, "--seed", "1", "random seed (same seed, same sample), 0..2^64-1");
  if (with_threads) {
    add(app, "--threads", "",
        "OpenMP threads, 1.." + std::to_string(kMaxThreads) +
            " (default: hardware concurrency; results do not depend on it)");
    flags_["--threads"].opt->default_str(std::to_string(default_threads()));
  }
  if (kind == dem::JobKind::PorosityBounds) return;
  add(app, "--rd", "", "target relative density RD [%] (eq. 8), 0..100 (required)");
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

JobOptions validate_job_flags(dem::JobKind kind, const FlagTexts& flags, const std::string& where) {
  const Reader fl(flags);
  JobOptions o;
  o.kind = kind;
  dem::JobSpec& s = o.spec;
  s.kind = kind;

  const std::string model = upper(dem::trimmed(fl.text("--model")));
  if (model != "1R" && model != "2R" && model != "3R" && model != "4R") {
    throw UsageError(bad_flag("--model", fl.text("--model"), "1R, 2R, 3R, 4R"));
  }
  o.model = model;
  s.sample.spheres_per_element = model[0] - '0';
  s.sample.angularity = fl.real("--ang", "0 <= ang <= 10 (and the template must not be crossable)",
                                [](double v) { return v >= 0.0 && v <= 10.0; });
  // Upper bounds as dem::Material::validate (and finite once scaled to SI: --ec 1e308 would be inf Pa).
  s.material.contact_modulus =
      1e6 * fl.real("--ec", "0 < E_c <= 1e7 (MPa)", [](double v) { return v > 0.0 && v <= 1e7; });
  s.material.stiffness_ratio = fl.real("--alpha", "0 < alpha <= 10", [](double v) { return v > 0.0 && v <= 10.0; });
  s.material.friction_deg = fl.real("--phi", "0 <= phi < 90 (deg)", [](double v) { return v >= 0.0 && v < 90.0; });
  s.material.density =
      fl.real("--density", "0 < rho <= 1e6 (kg/m^3)", [](double v) { return v > 0.0 && v <= 1e6; });
  s.material.local_damping =
      fl.real("--damping", "0 <= damping < 1", [](double v) { return v >= 0.0 && v < 1.0; });
  s.sample.elements = static_cast<int>(to_integer("--elements", fl.text("--elements"), 1, kMaxElements,
                                                  "an integer 1.." + std::to_string(kMaxElements)));
  s.sample.rmax_over_rmin = fl.real("--rmax-rmin", "1 <= ratio <= 100", [](double v) { return v >= 1.0 && v <= 100.0; });
  const double sigma0_kpa =
      fl.real("--sigma0", "0 < sigma_0 <= E_c (kPa)", [&s](double v) { return v > 0.0 && 1e3 * v <= s.material.contact_modulus; });
  s.refd.sigma0 = 1e3 * sigma0_kpa;
  s.refd.growth_rate = fl.real("--growth-rate", "0 < rate <= " + dem::shown_number(kMaxGrowthRate) + " (per step)",
                               [](double v) { return v > 0.0 && v <= kMaxGrowthRate; });
  s.refd.growth_inertial_number = fl.real("--growth-inertial-number", "0 <= I <= 1 (0: no cap)",
                                          [](double v) { return v >= 0.0 && v <= 1.0; });
  s.refd.damping =
      fl.real("--preparation-damping", "0 <= damping < 1", [](double v) { return v >= 0.0 && v < 1.0; });
  s.refd.frictionless_damping =
      fl.real("--frictionless-damping", "0 <= damping < 1", [](double v) { return v >= 0.0 && v < 1.0; });
  s.refd.fire_time_step_factor = fl.real("--fire-time-step", "0 (FIRE off) or 1 <= factor <= 10",
                                         [](double v) { return v == 0.0 || (v >= 1.0 && v <= 10.0); });
  s.refd.max_stiffness_ratio = fl.real("--max-stiffness-ratio", "0 (off) or 100 <= ratio <= 1e12",
                                       [](double v) { return v == 0.0 || (v >= 100.0 && v <= 1e12); });
  s.sample.seed = to_seed("--seed", fl.text("--seed"));
  s.sample.threads = fl.given("--threads")
                         ? static_cast<int>(to_integer("--threads", fl.text("--threads"), 1, kMaxThreads,
                                                       "an integer 1.." + std::to_string(kMaxThreads)))
                         : default_threads();

  const bool with_packing = kind == dem::JobKind::Triaxial && fl.given("--packing");
  if (kind != dem::JobKind::PorosityBounds) {
    if (with_packing) {
      if (fl.given("--rd"))
        throw UsageError(bad_flag("--rd", fl.text("--rd"), "no --rd with --packing (the packing is sheared as it is)"));
    } else {
      if (!fl.given("--rd")) throw UsageError("--rd is missing: allowed 0..100 (%), required by " + where);
      o.rd_percent = fl.real("--rd", "0..100 (%)", [](double v) { return v >= 0.0 && v <= 100.0; });
    }
    s.rd = o.rd_percent / 100.0;
    if (!fl.given("--sigma3")) {
      throw UsageError("--sigma3 is missing: allowed >= --sigma0 (kPa), required by " + where);
    }
    o.sigma3_kpa = fl.real("--sigma3", "> 0 and >= --sigma0 = " + dem::shown_number(sigma0_kpa) + " (kPa), <= E_c",
                           [&](double v) { return v > 0.0 && v >= sigma0_kpa && 1e3 * v <= s.material.contact_modulus; });
    s.sigma3 = 1e3 * o.sigma3_kpa;
    const bool has_min = fl.given("--n-min"), has_max = fl.given("--n-max");
    if (has_min != has_max) {
      const std::string given = has_min ? "--n-min" : "--n-max";
      const std::string other = has_min ? "--n-max" : "--n-min";
      throw UsageError(bad_flag(given, fl.text(given), "only together with " + other + " (both or neither)"));
    }
    if (has_min) {
      const double lo = fl.real("--n-min", "0 <= n_min < 1", [](double v) { return v >= 0.0 && v < 1.0; });
      const double hi = fl.real("--n-max", "0 < n_max < 1", [](double v) { return v > 0.0 && v < 1.0; });
      if (!(lo < hi)) throw UsageError(bad_flag("--n-max", fl.text("--n-max"), "> --n-min = " + fl.text("--n-min")));
      o.n_min = lo;
      o.n_max = hi;
      dem::PorosityBounds b;
      b.n_min = lo;
      b.n_max = hi;
      s.bounds = b;
      s.bounds_given = true;
    }
  }
  if (kind == dem::JobKind::Triaxial) {
    dem::TriaxialParams& t = s.triaxial;
    const double final_percent =
        fl.real("--final-strain", "0 < eps1 <= 90 (%)", [](double v) { return v > 0.0 && v <= 90.0; });
    t.final_strain = final_percent / 100.0;
    t.inertial_number = fl.real("--inertial-number", "0 < I <= 0.1", [](double v) { return v > 0.0 && v <= 0.1; });
    if (fl.given("--strain-rate")) {
      if (fl.given("--inertial-number"))
        throw UsageError(bad_flag("--strain-rate", fl.text("--strain-rate"), "either --strain-rate or --inertial-number"));
      t.strain_rate = fl.real("--strain-rate", "0 < rate <= 1000 (1/s)", [](double v) { return v > 0.0 && v <= 1000.0; });
    }
    const double interval = fl.real("--sample-interval", "0 < interval <= --final-strain = " + dem::shown_number(final_percent) + " (%)",
                                    [&](double v) { return v > 0.0 && v <= final_percent; });
    t.sample_interval = interval / 100.0;
    t.initial_sample_interval =
        fl.real("--initial-sample-interval", "0 < interval <= --sample-interval = " + dem::shown_number(interval) + " (%)",
                [&](double v) { return v > 0.0 && v <= interval; }) /
        100.0;
    t.cycles = parse_cycles(fl.text("--cycles"), final_percent);
    t.snapshot_strains = parse_snapshots(fl.text("--snapshots"), final_percent);
    if (with_packing) {
      o.packing_path = fl.text("--packing");
      s.packing = read_file(o.packing_path);
      s.packing_name = o.packing_path;
      if (s.packing.empty()) throw UsageError(bad_flag("--packing", o.packing_path, "a packing file with spheres (it is empty)"));
    }
  }

  // The template must exist and must not let the smallest sphere through it (paper 2.2).
  if (!with_packing) {
    try {
      dem::check_not_crossable(dem::ElementTemplate::standard(s.sample.spheres_per_element, s.sample.angularity),
                               s.sample.rmax_over_rmin);
    } catch (const std::invalid_argument& e) {
      throw UsageError("--ang = " + fl.text("--ang") + " (--model " + o.model + ", --rmax-rmin " +
                       fl.text("--rmax-rmin") + "): " + one_line(e.what()));
    }
  }
  // The core's own checks, as a backstop: whatever they reject is reported in their words.
  try {
    s.validate();
  } catch (const std::invalid_argument& e) {
    throw UsageError("invalid input: " + one_line(e.what()));
  }
  return o;
}

}  // namespace demctl
