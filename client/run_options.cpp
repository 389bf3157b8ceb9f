#include "run_options.hpp"

#include <CLI/CLI.hpp>
#include <algorithm>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <map>
#include <sstream>
#include <thread>

#include "dem/element_template.hpp"

namespace demctl {

namespace {

constexpr int kMaxElements = 10'000'000;
constexpr int kMaxThreads = 1024;
constexpr double kMaxGrowthRate = 0.01;  // as dem::RefdParams::validate

/// A flag read as text; converted and range-checked after parsing so every message has one form.
struct Flag {
  std::string text;
  CLI::Option* opt = nullptr;
  bool given() const { return opt != nullptr && opt->count() > 0; }
};

/// The flags of one `run` command.
struct Flags {
  std::map<std::string, Flag> f;
  Flag& operator[](const std::string& name) { return f[name]; }
  bool has(const std::string& name) const { return f.count(name) > 0; }
  CLI::Option* force = nullptr;
  bool force_value = false;
};

std::string fail(const std::string& flag, const std::string& value, const std::string& allowed) {
  return flag + " = " + value + ": allowed " + allowed;
}

std::string trim(std::string s) {
  const auto not_space = [](unsigned char c) { return !std::isspace(c); };
  s.erase(s.begin(), std::find_if(s.begin(), s.end(), not_space));
  s.erase(std::find_if(s.rbegin(), s.rend(), not_space).base(), s.end());
  return s;
}

/// One line: newlines of a library message become "; ".
std::string one_line(std::string s) {
  s = trim(std::move(s));
  std::string r;
  for (char c : s) {
    if (c == '\n') {
      r += "; ";
    } else if (c != '\r') {
      r += c;
    }
  }
  return r;
}

double to_double(const std::string& flag, const std::string& text, const std::string& allowed) {
  const std::string t = trim(text);
  if (t.empty()) throw UsageError(fail(flag, "''", allowed));
  errno = 0;
  char* end = nullptr;
  const double v = std::strtod(t.c_str(), &end);
  if (end == t.c_str() || *end != '\0' || !std::isfinite(v) || errno == ERANGE) {
    throw UsageError(fail(flag, text, allowed));
  }
  return v;
}

long long to_integer(const std::string& flag, const std::string& text, long long lo, long long hi,
                     const std::string& allowed) {
  const std::string t = trim(text);
  long long v = 0;
  const auto [ptr, ec] = std::from_chars(t.data(), t.data() + t.size(), v);
  if (t.empty() || ec != std::errc() || ptr != t.data() + t.size() || v < lo || v > hi) {
    throw UsageError(fail(flag, text, allowed));
  }
  return v;
}

std::uint64_t to_seed(const std::string& flag, const std::string& text) {
  const std::string t = trim(text);
  std::uint64_t v = 0;
  const auto [ptr, ec] = std::from_chars(t.data(), t.data() + t.size(), v);
  if (t.empty() || ec != std::errc() || ptr != t.data() + t.size()) {
    throw UsageError(fail(flag, text, "an integer 0..18446744073709551615"));
  }
  return v;
}

/// Reads a real flag and checks ok(v); `allowed` is the range as the user reads it.
template <class Ok>
double real_flag(Flags& fl, const std::string& name, const std::string& allowed, Ok ok) {
  const std::string& text = fl[name].text;
  const double v = to_double(name, text, allowed);
  if (!ok(v)) throw UsageError(fail(name, text, allowed));
  return v;
}

std::string fmt(double v) {
  std::ostringstream s;
  s.precision(10);
  s << v;
  return s.str();
}

void add_flag(CLI::App* app, Flags& fl, const std::string& name, const std::string& default_text,
              const std::string& help) {
  Flag& flag = fl[name];
  flag.text = default_text;
  flag.opt = app->add_option(name, flag.text, help);
  const bool integer = name == "--elements" || name == "--seed" || name == "--threads";
  flag.opt->type_name(name == "--model" ? "1R|2R|3R|4R" : name == "--out" ? "DIR" : integer ? "INT" : "NUM");
  if (!default_text.empty()) flag.opt->default_str(default_text);
}

void add_common_flags(CLI::App* app, Flags& fl) {
  add_flag(app, fl, "--model", "3R", "element model: 1R | 2R | 3R | 4R (spheres per element)");
  add_flag(app, fl, "--ang", "1.3", "angularity ang = d/(2R) (eq. 7), >= 0; the template must not be crossable");
  add_flag(app, fl, "--ec", "800", "contact modulus E_c [MPa], > 0 (k_n = E_c R, eq. 1)");
  add_flag(app, fl, "--alpha", "0.1", "stiffness ratio alpha = k_s/k_n, > 0 (eq. 2)");
  add_flag(app, fl, "--phi", "19", "microscopic friction angle phi_mu [deg], 0 <= phi < 90");
  add_flag(app, fl, "--density", "2650", "grain density rho [kg/m^3], > 0");
  add_flag(app, fl, "--damping", "0.2", "Cundall local damping, 0 <= damping < 1");
  add_flag(app, fl, "--elements", "8000", "number of elements, 1.." + std::to_string(kMaxElements));
  add_flag(app, fl, "--rmax-rmin", "2", "R_max/R_min, >= 1 (radii uniform in [R_min, R_max])");
  add_flag(app, fl, "--sigma0", "1", "REFD wall stress sigma_0 [kPa], > 0");
  add_flag(app, fl, "--growth-rate", fmt(dem::RefdParams{}.growth_rate),
           "REFD relative radius growth per step, 0 < rate <= " + fmt(kMaxGrowthRate));
  add_flag(app, fl, "--seed", "1", "random seed (same seed, same sample), 0..2^64-1");
  add_flag(app, fl, "--threads", "",
           "OpenMP threads, 1.." + std::to_string(kMaxThreads) +
               " (default: hardware concurrency; results do not depend on it)");
  fl["--threads"].opt->default_str(std::to_string(default_threads()));
  add_flag(app, fl, "--out", "", "result folder (required); created if missing; gets result.json");
  fl.force = app->add_flag("--force", fl.force_value, "replace an existing DIR/result.json");
}

void add_sample_flags(CLI::App* app, Flags& fl) {
  add_flag(app, fl, "--rd", "", "target relative density RD [%] (eq. 8), 0..100 (required)");
  add_flag(app, fl, "--sigma3", "", "isotropic confining stress sigma_3 [kPa], >= sigma_0 (required)");
  add_flag(app, fl, "--n-min", "",
           "porosity bound n_min, with --n-max to skip the REFD bounds run");
  add_flag(app, fl, "--n-max", "", "porosity bound n_max, given with --n-min");
}

std::string upper(std::string s) {
  for (char& c : s) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return s;
}

RunOptions validate(Command command, Flags& fl, int argc, const char* const* argv) {
  RunOptions o;
  o.command = command;
  for (int i = 0; i < argc; ++i) o.argv.emplace_back(argv[i]);

  const std::string model = upper(trim(fl["--model"].text));
  if (model != "1R" && model != "2R" && model != "3R" && model != "4R") {
    throw UsageError(fail("--model", fl["--model"].text, "1R, 2R, 3R, 4R"));
  }
  o.model = model;
  o.spheres_per_element = model[0] - '0';

  o.ang = real_flag(fl, "--ang", ">= 0 (upper bound: the template must not be crossable)",
                    [](double v) { return v >= 0.0; });
  o.ec_mpa = real_flag(fl, "--ec", "> 0 (MPa)", [](double v) { return v > 0.0; });
  o.alpha = real_flag(fl, "--alpha", "> 0", [](double v) { return v > 0.0; });
  o.phi_deg = real_flag(fl, "--phi", "0 <= phi < 90 (deg)", [](double v) { return v >= 0.0 && v < 90.0; });
  o.density = real_flag(fl, "--density", "> 0 (kg/m^3)", [](double v) { return v > 0.0; });
  o.damping = real_flag(fl, "--damping", "0 <= damping < 1", [](double v) { return v >= 0.0 && v < 1.0; });
  o.elements = static_cast<int>(to_integer("--elements", fl["--elements"].text, 1, kMaxElements,
                                           "an integer 1.." + std::to_string(kMaxElements)));
  o.rmax_rmin = real_flag(fl, "--rmax-rmin", ">= 1", [](double v) { return v >= 1.0; });
  o.sigma0_kpa = real_flag(fl, "--sigma0", "> 0 (kPa)", [](double v) { return v > 0.0; });
  o.growth_rate = real_flag(fl, "--growth-rate", "0 < rate <= " + fmt(kMaxGrowthRate) + " (per step)",
                            [](double v) { return v > 0.0 && v <= kMaxGrowthRate; });
  o.seed = to_seed("--seed", fl["--seed"].text);
  o.threads = fl["--threads"].given() ? static_cast<int>(to_integer("--threads", fl["--threads"].text, 1, kMaxThreads,
                                                                    "an integer 1.." + std::to_string(kMaxThreads)))
                                      : default_threads();

  if (command == Command::Sample) {
    if (!fl["--rd"].given()) throw UsageError("--rd is missing: allowed 0..100 (%), required by run sample");
    o.rd_percent = real_flag(fl, "--rd", "0..100 (%)", [](double v) { return v >= 0.0 && v <= 100.0; });
    if (!fl["--sigma3"].given()) {
      throw UsageError("--sigma3 is missing: allowed >= --sigma0 (kPa), required by run sample");
    }
    const double s0 = o.sigma0_kpa;
    o.sigma3_kpa = real_flag(fl, "--sigma3", "> 0 and >= --sigma0 = " + fmt(s0) + " (kPa)",
                             [s0](double v) { return v > 0.0 && v >= s0; });
    const bool has_min = fl["--n-min"].given(), has_max = fl["--n-max"].given();
    if (has_min != has_max) {
      const std::string given = has_min ? "--n-min" : "--n-max";
      const std::string other = has_min ? "--n-max" : "--n-min";
      throw UsageError(fail(given, fl[given].text, "only together with " + other + " (both or neither)"));
    }
    if (has_min) {
      const double lo = real_flag(fl, "--n-min", "0 <= n_min < 1", [](double v) { return v >= 0.0 && v < 1.0; });
      const double hi = real_flag(fl, "--n-max", "0 < n_max < 1", [](double v) { return v > 0.0 && v < 1.0; });
      if (!(lo < hi)) throw UsageError(fail("--n-max", fl["--n-max"].text, "> --n-min = " + fl["--n-min"].text));
      o.n_min = lo;
      o.n_max = hi;
    }
  }

  // The template must exist and must not let the smallest sphere through it (paper 2.2).
  try {
    dem::check_not_crossable(dem::ElementTemplate::standard(o.spheres_per_element, o.ang), o.rmax_rmin);
  } catch (const std::invalid_argument& e) {
    throw UsageError("--ang = " + fl["--ang"].text + " (--model " + o.model + ", --rmax-rmin " +
                     fl["--rmax-rmin"].text + "): " + one_line(e.what()));
  }

  // The core's own checks, as a backstop: whatever they reject is reported in their words.
  try {
    o.material().validate();
    o.sample_spec().validate();
    o.refd_params().validate();
  } catch (const std::invalid_argument& e) {
    throw UsageError("invalid input: " + one_line(e.what()));
  }

  const std::string out_text = fl["--out"].text;
  if (!fl["--out"].given() || trim(out_text).empty()) {
    throw UsageError("--out is missing: allowed a folder path (required; created if missing)");
  }
  o.out = out_text;
  o.force = fl.force_value;
  std::error_code ec;
  const auto st = std::filesystem::status(o.out, ec);
  if (std::filesystem::exists(st)) {
    if (!std::filesystem::is_directory(st)) {
      throw UsageError(fail("--out", out_text, "a folder (this is not one)"));
    }
    if (!o.force && std::filesystem::exists(o.out / "result.json", ec)) {
      throw UsageError(fail("--out", out_text, "a folder without result.json (or add --force to replace it)"));
    }
  }
  return o;
}

/// The first argument a command did not recognise, if any.
std::optional<std::string> first_extra(const CLI::App* app) {
  const std::vector<std::string> extras = app->remaining();
  if (extras.empty()) return std::nullopt;
  return extras.front();
}

std::string unknown_message(const std::string& arg, const std::string& where) {
  if (!arg.empty() && arg[0] == '-') {
    return "unknown flag " + arg + " for '" + where + "': allowed flags are listed by '" + where + " --help'";
  }
  return "unexpected argument '" + arg + "' for '" + where + "': allowed only flags, see '" + where + " --help'";
}

}  // namespace

const char* command_name(Command c) { return c == Command::Sample ? "sample" : "porosity-bounds"; }

int default_threads() { return std::max(1u, std::min<unsigned>(std::thread::hardware_concurrency(), kMaxThreads)); }

dem::Material RunOptions::material() const {
  dem::Material m;
  m.contact_modulus = ec_mpa * 1e6;
  m.stiffness_ratio = alpha;
  m.friction_deg = phi_deg;
  m.density = density;
  m.local_damping = damping;
  return m;
}

dem::SampleSpec RunOptions::sample_spec() const {
  dem::SampleSpec s;
  s.spheres_per_element = spheres_per_element;
  s.angularity = ang;
  s.elements = elements;
  s.rmax_over_rmin = rmax_rmin;
  s.seed = seed;
  s.threads = threads;
  return s;
}

dem::RefdParams RunOptions::refd_params() const {
  dem::RefdParams r;
  r.sigma0 = sigma0_kpa * 1e3;
  r.growth_rate = growth_rate;
  return r;
}

ParseResult parse_command_line(int argc, const char* const* argv) {
  CLI::App app{"demctl: DEM triaxial simulation service client (after Salot, Gotteland & Villard 2009)", "demctl"};
  app.set_version_flag("--version", std::string("demctl ") + DEM_VERSION);
  app.allow_extras();
  app.footer(
      "Units: stresses in kPa, E_c in MPa, angles in degrees, RD in %, density in kg/m^3 (converted to SI "
      "internally). Signs: stresses compression positive; eps_v positive for dilation.");

  CLI::App* run = app.add_subcommand("run", "run a job in this process (no server) and write DIR/result.json");
  run->allow_extras();
  CLI::App* bounds =
      run->add_subcommand("porosity-bounds", "REFD (paper 2.3): n_max at phi_mu, then friction lowered to 0 for n_min");
  CLI::App* sample = run->add_subcommand(
      "sample", "REFD porosity bounds, a sample at --rd (eq. 8), isotropic compression to --sigma3");
  bounds->allow_extras();
  sample->allow_extras();

  Flags bounds_flags, sample_flags;
  add_common_flags(bounds, bounds_flags);
  add_common_flags(sample, sample_flags);
  add_sample_flags(sample, sample_flags);

  ParseResult r;
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    std::ostringstream out, err;
    r.exit_code = app.exit(e, out, err);
    r.out_text = out.str();
    return r;
  } catch (const CLI::CallForAllHelp& e) {
    std::ostringstream out, err;
    r.exit_code = app.exit(e, out, err);
    r.out_text = out.str();
    return r;
  } catch (const CLI::CallForVersion& e) {
    std::ostringstream out, err;
    r.exit_code = app.exit(e, out, err);
    r.out_text = out.str();
    return r;
  } catch (const CLI::ArgumentMismatch& e) {
    // "--out: 1 required TEXT missing": a flag at the end of the line without its value.
    const std::string what = one_line(e.what());
    const std::string flag = what.substr(0, what.find(':'));
    r.exit_code = 2;
    r.err_text = what.find("missing") != std::string::npos
                     ? "demctl: " + flag + " has no value: allowed " + flag + " VALUE (see demctl run --help)\n"
                     : "demctl: " + what + ": allowed " + flag + " once, with one value\n";
    return r;
  } catch (const CLI::ParseError& e) {
    r.exit_code = 2;
    r.err_text = "demctl: " + one_line(e.what()) + ": allowed usage as in demctl --help\n";
    return r;
  }

  try {
    if (!run->parsed()) {
      const auto extra = first_extra(&app);
      if (extra && !extra->empty() && (*extra)[0] != '-') {
        throw UsageError("unknown command '" + *extra + "': allowed run (see demctl --help)");
      }
      throw UsageError("a command is required: allowed 'run porosity-bounds', 'run sample' (see demctl --help)");
    }
    if (auto extra = first_extra(&app)) throw UsageError(unknown_message(*extra, "demctl"));
    CLI::App* chosen = bounds->parsed() ? bounds : sample->parsed() ? sample : nullptr;
    if (chosen == nullptr) {
      const auto extra = first_extra(run);
      const std::string what = extra && !extra->empty() && (*extra)[0] != '-' ? "unknown job '" + *extra + "'"
                                                                              : std::string("run needs a job");
      throw UsageError(what + ": allowed porosity-bounds, sample (see demctl run --help)");
    }
    if (auto extra = first_extra(run)) throw UsageError(unknown_message(*extra, "demctl run"));
    const Command command = chosen == sample ? Command::Sample : Command::PorosityBounds;
    const std::string where = std::string("demctl run ") + command_name(command);
    if (auto extra = first_extra(chosen)) throw UsageError(unknown_message(*extra, where));
    r.run = validate(command, command == Command::Sample ? sample_flags : bounds_flags, argc, argv);
  } catch (const UsageError& e) {
    r.run.reset();
    r.exit_code = 2;
    r.err_text = std::string("demctl: ") + one_line(e.what()) + "\n";
  }
  return r;
}

}  // namespace demctl
