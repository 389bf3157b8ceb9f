#include "plot_command.hpp"

#include <fcntl.h>
#include <stdio.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <optional>
#include <set>
#include <sstream>
#include <stdexcept>
#include <system_error>

#include "campaign_listing.hpp"
#include "cli_support.hpp"
#include "convert.hpp"
#include "listing.hpp"
#include "file_write.hpp"
#include "job_flags.hpp"
#include "service_command.hpp"
#include "svg_plot.hpp"

namespace demctl {

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

/// One input of a job as the legend shows it: a number with a prefix and a suffix, or a text.
struct LegendField {
  const char* prefix;
  const char* suffix;
  std::function<std::optional<double>(const dem::JobSpec&)> number;  ///< nullopt: not applicable
  std::function<std::string(const dem::JobSpec&)> text;              ///< instead of number
};

bool from_packing(const dem::JobSpec& s) { return !s.packing.empty(); }

std::string cycles_text(const dem::JobSpec& s) {
  if (s.triaxial.cycles.empty()) return "no cycles";
  std::string out = "cycles";
  for (const dem::LoadCycle& c : s.triaxial.cycles)
    out += " " + num(100.0 * c.at_strain, "%.4g") + ":" + num(c.unload_to_fraction, "%.3g");
  return out;
}

/// In the paper's order and units: test conditions, then the model, then the numerics.
const std::vector<LegendField>& legend_fields() {
  using S = dem::JobSpec;
  using O = std::optional<double>;
  static const std::vector<LegendField> fields = {
      {"\u03c3\u2083 = ", " kPa", [](const S& s) { return O(s.sigma3 / 1e3); }, {}},
      {"RD = ", " %", [](const S& s) { return O(100.0 * s.rd); }, {}},
      {"", "", {}, [](const S& s) {
         return from_packing(s) ? "packing " + s.packing_name : "model " + model_name(s.sample.spheres_per_element);
       }},
      {"ang = ", "", [](const S& s) { return from_packing(s) ? O() : O(s.sample.angularity); }, {}},
      {"\u03b1 = ", "", [](const S& s) { return O(s.material.stiffness_ratio); }, {}},
      {"E_c = ", " MPa", [](const S& s) { return O(s.material.contact_modulus / 1e6); }, {}},
      {"\u03c6_\u03bc = ", "\u00b0", [](const S& s) { return O(s.material.friction_deg); }, {}},
      {"", " elements", [](const S& s) { return from_packing(s) ? O() : O(s.sample.elements); }, {}},
      {"R_max/R_min = ", "", [](const S& s) { return from_packing(s) ? O() : O(s.sample.rmax_over_rmin); }, {}},
      {"seed = ", "", [](const S& s) { return from_packing(s) ? O() : O(static_cast<double>(s.sample.seed)); }, {}},
      {"I = ", "", [](const S& s) { return s.triaxial.strain_rate > 0 ? O() : O(s.triaxial.inertial_number); }, {}},
      {"d\u03b5\u2081/dt = ", " /s", [](const S& s) { return s.triaxial.strain_rate > 0 ? O(s.triaxial.strain_rate) : O(); }, {}},
      {"\u03b5\u2081 max = ", " %", [](const S& s) { return O(100.0 * s.triaxial.final_strain); }, {}},
      {"n_min = ", "", [](const S& s) { return s.bounds_given && s.bounds ? O(s.bounds->n_min) : O(); }, {}},
      {"n_max = ", "", [](const S& s) { return s.bounds_given && s.bounds ? O(s.bounds->n_max) : O(); }, {}},
      {"\u03c1 = ", " kg/m\u00b3", [](const S& s) { return O(s.material.density); }, {}},
      {"damping = ", "", [](const S& s) { return O(s.material.local_damping); }, {}},
      {"\u03c3\u2080 = ", " kPa", [](const S& s) { return O(s.refd.sigma0 / 1e3); }, {}},
      {"REFD growth = ", "", [](const S& s) { return O(s.refd.growth_rate); }, {}},
      {"REFD growth I = ", "", [](const S& s) { return O(s.refd.growth_inertial_number); }, {}},
      {"REFD damping = ", "", [](const S& s) { return s.refd.damping != -1.0 ? O(s.refd.damping) : O(); }, {}},
      {"REFD damping at φμ = 0: ", "", [](const S& s) { return s.refd.frictionless_damping != -1.0 ? O(s.refd.frictionless_damping) : O(); }, {}},
      {"REFD FIRE dt factor = ", "", [](const S& s) { return s.refd.fire_time_step_factor > 0 ? O(s.refd.fire_time_step_factor) : O(); }, {}},
      {"REFD E_c/σ₀ max = ", "", [](const S& s) { return s.refd.max_stiffness_ratio > 0 ? O(s.refd.max_stiffness_ratio) : O(); }, {}},
      {"box = ", " m\u00b3", [](const S& s) { return from_packing(s) ? O() : O(s.sample.box_volume); }, {}},
      {"servo gain = ", "", [](const S& s) { return O(s.triaxial.servo_gain); }, {}},
      {"", "", {}, cycles_text},
  };
  return fields;
}

std::string number_text(double v, int digits) {
  if (v == std::floor(v) && std::abs(v) < 1e15) return num(v, "%.0f");
  char format[16];
  std::snprintf(format, sizeof format, "%%.%dg", digits);
  return num(v, format);
}

/// The field's text for every spec, with as few digits (3..12) as keep different values apart;
/// "-" where it does not apply.
std::vector<std::string> field_texts(const LegendField& f, const std::vector<dem::JobSpec>& specs) {
  std::vector<std::string> out(specs.size());
  if (f.text) {
    for (std::size_t i = 0; i < specs.size(); ++i) out[i] = f.text(specs[i]);
    return out;
  }
  std::vector<std::optional<double>> v;
  for (const dem::JobSpec& s : specs) v.push_back(f.number(s));
  for (int digits = 3; digits <= 12; ++digits) {
    for (std::size_t i = 0; i < specs.size(); ++i)
      out[i] = v[i] ? std::string(f.prefix) + number_text(*v[i], digits) + f.suffix : std::string(f.prefix) + "-";
    bool apart = true;
    for (std::size_t i = 0; i < specs.size() && apart; ++i)
      for (std::size_t j = i + 1; j < specs.size() && apart; ++j)
        if (v[i] != v[j] && out[i] == out[j]) apart = false;
    if (apart) break;
  }
  return out;
}

std::string lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

double number_or(const json& in, const char* key, double fallback) {
  const auto it = in.find(key);
  return it != in.end() && it->is_number() ? it->get<double>() : fallback;
}

/// The columns of samples.csv: name -> index.
std::vector<std::string> split_csv_line(const std::string& line) {
  std::vector<std::string> cells;
  std::string cell;
  std::istringstream in(line);
  while (std::getline(in, cell, ',')) {
    if (!cell.empty() && cell.back() == '\r') cell.pop_back();
    cells.push_back(cell);
  }
  return cells;
}

bool parse_double(const std::string& text, double& v) {
  const char* b = text.data();
  const char* e = b + text.size();
  const auto r = std::from_chars(b, e, v);
  return r.ec == std::errc() && r.ptr == e;
}

std::string folder_error(const std::string& name, const std::string& why) {
  return name + ": " + why + " (allowed: a job id, or a `demctl run triaxial --out DIR` folder with samples.csv and "
                             "result.json)";
}

std::string exists_message(const fs::path& out) {
  return bad_flag("--out", out.string(), "a file that does not exist yet (this one does; add --force to replace it)");
}

PlotCurve job_curve(ServiceClient& client, std::int64_t id) {
  dem::v1::GetResultsRequest request;
  request.set_id(id);
  dem::v1::GetResultsResponse response;
  auto context = ServiceClient::call_context();
  client.check(client.stub().GetResults(context.get(), request, &response));
  const dem::v1::Job& job = response.job();
  const std::string name = "job " + std::to_string(id);
  if (job.spec().kind() != dem::v1::JOB_KIND_TRIAXIAL) {
    std::string kind = "unspecified";
    try {
      kind = dem::job_kind_name(dem::wire::from_proto(job.spec().kind()));
    } catch (const std::exception&) {
    }
    throw ServiceError(kExitUsage, name + " is a " + kind + " job: plot draws triaxial jobs only (q and eps_v against eps1)");
  }
  const std::string state = dem::wire::state_name(job.state());
  const bool running = job.state() == dem::v1::JOB_STATE_RUNNING;
  if (job.state() != dem::v1::JOB_STATE_SUCCEEDED && !running) {
    std::string why = name + " is " + state;
    if (!job.error().empty()) why += " (" + one_line(job.error()) + ")";
    throw ServiceError(kExitFailed, why + ": plot needs a succeeded job, or a running one with samples");
  }
  if (response.samples_size() == 0)
    throw ServiceError(kExitFailed, name + " is " + state + " and has no samples" +
                                        (running ? " yet (its shear has not started): try again later" : ""));
  PlotCurve c;
  c.name = name;
  c.spec = dem::wire::from_proto(job.spec());
  for (const dem::v1::Sample& s : response.samples()) {
    c.eps1.push_back(s.eps1());
    c.q_pa.push_back(s.q_pa());
    c.eps_v.push_back(s.eps_v());
  }
  if (running) c.note = "running, " + std::to_string(response.samples_size()) + " samples so far";
  return c;
}

}  // namespace

std::vector<std::string> legend_labels(const std::vector<std::string>& names, const std::vector<dem::JobSpec>& specs) {
  if (names.size() != specs.size()) throw std::invalid_argument("legend_labels: as many names as specs");
  std::vector<std::string> labels = names;
  std::vector<std::vector<std::string>> parts(specs.size());
  for (const LegendField& f : legend_fields()) {
    const std::vector<std::string> texts = field_texts(f, specs);
    if (std::all_of(texts.begin(), texts.end(), [&](const std::string& t) { return t == texts.front(); })) continue;
    for (std::size_t i = 0; i < specs.size(); ++i) parts[i].push_back(texts[i]);
  }
  for (std::size_t i = 0; i < specs.size(); ++i) {
    for (std::size_t k = 0; k < parts[i].size(); ++k) labels[i] += (k == 0 ? ": " : ", ") + parts[i][k];
  }
  return labels;
}

std::string shared_conditions(const std::vector<dem::JobSpec>& specs) {
  if (specs.empty()) return "";
  std::string out;
  const std::vector<LegendField>& fields = legend_fields();
  for (std::size_t k = 0; k < 3; ++k) {  // σ3, RD, model
    const std::vector<std::string> texts = field_texts(fields[k], specs);
    if (!std::all_of(texts.begin(), texts.end(), [&](const std::string& t) { return t == texts.front(); })) continue;
    out += (out.empty() ? "" : ", ") + texts.front();
  }
  return out;
}

dem::JobSpec spec_from_inputs(const json& in) {
  dem::JobSpec s;
  s.kind = dem::JobKind::Triaxial;
  if (!in.is_object()) return s;
  s.sigma3 = 1e3 * number_or(in, "sigma3_kPa", s.sigma3 / 1e3);
  s.rd = number_or(in, "rd_percent", 100.0 * s.rd) / 100.0;
  if (const auto it = in.find("packing"); it != in.end() && it->is_string()) {
    s.packing_name = it->get<std::string>();
    s.packing = "(from " + s.packing_name + ")";  // marks a packing run; the text itself is not in result.json
  }
  s.sample.spheres_per_element =
      static_cast<int>(number_or(in, "spheres_per_element", s.sample.spheres_per_element));
  s.sample.angularity = number_or(in, "ang", s.sample.angularity);
  s.sample.elements = static_cast<int>(number_or(in, "elements", s.sample.elements));
  s.sample.rmax_over_rmin = number_or(in, "rmax_over_rmin", s.sample.rmax_over_rmin);
  s.sample.box_volume = number_or(in, "box_volume_m3", s.sample.box_volume);
  if (const auto it = in.find("seed"); it != in.end() && it->is_number_integer())
    s.sample.seed = it->get<std::uint64_t>();
  s.material.contact_modulus = 1e6 * number_or(in, "contact_modulus_MPa", s.material.contact_modulus / 1e6);
  s.material.stiffness_ratio = number_or(in, "alpha", s.material.stiffness_ratio);
  s.material.friction_deg = number_or(in, "friction_deg", s.material.friction_deg);
  s.material.density = number_or(in, "density_kg_per_m3", s.material.density);
  s.material.local_damping = number_or(in, "local_damping", s.material.local_damping);
  s.refd.sigma0 = 1e3 * number_or(in, "sigma0_kPa", s.refd.sigma0 / 1e3);
  s.refd.growth_rate = number_or(in, "growth_rate_per_step", s.refd.growth_rate);
  s.refd.growth_inertial_number = number_or(in, "growth_inertial_number", s.refd.growth_inertial_number);
  // Absent from a result.json written before the preparation had a material of its own: off.
  s.refd.max_stiffness_ratio = number_or(in, "max_stiffness_ratio", 0.0);
  s.refd.damping = number_or(in, "preparation_damping", -1.0);
  s.refd.frictionless_damping = number_or(in, "frictionless_damping", -1.0);
  s.refd.fire_time_step_factor = number_or(in, "fire_time_step_factor", 0.0);  // absent: before FIRE
  const auto n_min = in.find("n_min"), n_max = in.find("n_max");
  if (n_min != in.end() && n_max != in.end() && n_min->is_number() && n_max->is_number()) {
    s.bounds = dem::PorosityBounds{};
    s.bounds->n_min = n_min->get<double>();
    s.bounds->n_max = n_max->get<double>();
    s.bounds_given = true;
  }
  s.triaxial.final_strain = number_or(in, "final_strain_percent", 100.0 * s.triaxial.final_strain) / 100.0;
  s.triaxial.strain_rate = number_or(in, "strain_rate_per_s", 0.0);
  s.triaxial.inertial_number = number_or(in, "inertial_number", s.triaxial.inertial_number);
  s.triaxial.sample_interval = number_or(in, "sample_interval_percent", 100.0 * s.triaxial.sample_interval) / 100.0;
  s.triaxial.servo_gain = number_or(in, "servo_gain", s.triaxial.servo_gain);
  if (const auto it = in.find("cycles"); it != in.end() && it->is_array()) {
    for (const json& c : *it) {
      dem::LoadCycle cycle;
      cycle.at_strain = number_or(c, "at_strain_percent", 0.0) / 100.0;
      cycle.unload_to_fraction = number_or(c, "unload_to_fraction", 0.0);
      s.triaxial.cycles.push_back(cycle);
    }
  }
  return s;
}

PlotSource parse_plot_source(const std::string& arg) {
  PlotSource src;
  src.text = arg;
  if (!arg.empty() && std::all_of(arg.begin(), arg.end(), [](char c) { return c >= '0' && c <= '9'; })) {
    std::int64_t id = 0;
    const auto r = std::from_chars(arg.data(), arg.data() + arg.size(), id);
    if (r.ec != std::errc() || id < 1)
      throw UsageError(bad_flag("ID", arg, "a job id (an integer >= 1) or a `demctl run triaxial --out` folder"));
    src.job_id = id;
    return src;
  }
  std::error_code ec;
  if (arg.empty() || !fs::exists(arg, ec)) throw UsageError(folder_error(arg.empty() ? "''" : arg, "no such job id or folder"));
  if (!fs::is_directory(arg, ec)) throw UsageError(folder_error(arg, "not a folder"));
  for (const char* file : {"result.json", "samples.csv"})
    if (!fs::is_regular_file(fs::path(arg) / file, ec))
      throw UsageError(folder_error(arg, std::string("no ") + file + " in it"));
  src.dir = arg;
  return src;
}

PlotCurve read_run_folder(const fs::path& dir, const std::string& name) {
  PlotCurve c;
  c.name = name;
  json result;
  {
    std::ifstream in(dir / "result.json");
    if (!in) throw UsageError(folder_error(name, "cannot read result.json"));
    try {
      result = json::parse(in);
    } catch (const std::exception& e) {
      throw UsageError(folder_error(name, "result.json is not JSON: " + one_line(e.what())));
    }
  }
  if (!result.is_object() || result.value("job", std::string()) != "triaxial")
    throw UsageError(folder_error(name, "result.json is not that of a triaxial run"));
  c.spec = spec_from_inputs(result.contains("inputs") ? result["inputs"] : json());
  std::ifstream in(dir / "samples.csv");
  if (!in) throw UsageError(folder_error(name, "cannot read samples.csv"));
  std::string line;
  if (!std::getline(in, line)) throw UsageError(folder_error(name, "samples.csv is empty"));
  const std::vector<std::string> header = split_csv_line(line);
  const auto column = [&](const char* key) -> std::size_t {
    const auto it = std::find(header.begin(), header.end(), key);
    if (it == header.end()) throw UsageError(folder_error(name, std::string("samples.csv has no column ") + key));
    return static_cast<std::size_t>(it - header.begin());
  };
  const std::size_t ie = column("eps1"), iq = column("q"), iv = column("epsv");
  long row = 1;
  while (std::getline(in, line)) {
    ++row;
    if (line.empty() || line == "\r") continue;
    const std::vector<std::string> cells = split_csv_line(line);
    double e = 0, q = 0, v = 0;
    if (cells.size() != header.size() || !parse_double(cells[ie], e) || !parse_double(cells[iq], q) ||
        !parse_double(cells[iv], v))
      throw UsageError(folder_error(name, "samples.csv line " + std::to_string(row) + " is not a row of numbers"));
    c.eps1.push_back(e);
    c.q_pa.push_back(q);
    c.eps_v.push_back(v);
  }
  if (c.eps1.empty()) throw UsageError(folder_error(name, "samples.csv has no samples"));
  return c;
}

bool plot_out_is_png(const fs::path& out) {
  const std::string ext = lower(out.extension().string());
  if (ext == ".png") return true;
  if (ext == ".svg") return false;
  throw UsageError(bad_flag("--out", out.string().empty() ? "''" : out.string(),
                            "a file name ending in .svg or .png (the extension decides the format)"));
}

void check_plot_out(const fs::path& out, bool force) {
  std::error_code ec;
  const auto st = fs::status(out, ec);
  if (fs::is_directory(st)) throw UsageError(bad_flag("--out", out.string(), "a file path (this is a folder)"));
  const fs::path dir = out.has_parent_path() ? out.parent_path() : fs::path(".");
  if (!fs::is_directory(dir, ec) || ::access(dir.c_str(), W_OK | X_OK) != 0)
    throw UsageError(bad_flag("--out", out.string(), "a file in an existing writable folder"));
  if (!force && fs::exists(fs::symlink_status(out, ec))) throw UsageError(exists_message(out));
}

std::string plot_svg(const std::vector<PlotCurve>& curves, int width, int height) {
  std::vector<std::string> names;
  std::vector<dem::JobSpec> specs;
  for (const PlotCurve& c : curves) {
    names.push_back(c.name);
    specs.push_back(c.spec);
  }
  const std::vector<std::string> labels = legend_labels(names, specs);
  const std::string shared = shared_conditions(specs);
  const std::string conditions = shared.empty() ? "" : " (" + shared + ")";
  svg::Panel q{"deviator q" + conditions, "axial strain \u03b5\u2081 [%]", "q [kPa]", {}, svg::Corner::BottomRight};
  svg::Panel v{"volumetric strain" + conditions, "axial strain \u03b5\u2081 [%]", "\u03b5v [%] (dilation positive)",
               {}, svg::Corner::TopLeft};
  for (std::size_t k = 0; k < curves.size(); ++k) {
    const PlotCurve& c = curves[k];
    svg::Style style;
    style.width = 1.8;
    style.dashed = k >= 7;  // the palette has seven colours
    svg::Series sq{labels[k] + (c.note.empty() ? "" : " (" + c.note + ")"), {}, {}, style};
    svg::Series sv{"", {}, {}, style};  // one legend (in the q panel) for both
    for (std::size_t i = 0; i < c.eps1.size(); ++i) {
      sq.x.push_back(100.0 * c.eps1[i]);
      sq.y.push_back(i < c.q_pa.size() ? c.q_pa[i] / 1e3 : NAN);
      sv.x.push_back(100.0 * c.eps1[i]);
      sv.y.push_back(i < c.eps_v.size() ? 100.0 * c.eps_v[i] : NAN);
    }
    q.series.push_back(std::move(sq));
    v.series.push_back(std::move(sv));
  }
  return svg::render_svg({q, v}, width, height);
}

void write_plot(const fs::path& out, const std::string& svg, bool png, int width, int height, bool force,
                const fs::path& rsvg) {
  const fs::path dir = out.has_parent_path() ? out.parent_path() : fs::path(".");
  std::string tmp = (dir / ("." + out.filename().string() + ".XXXXXX")).string();
  const int fd = ::mkstemp(tmp.data());
  if (fd < 0)
    throw std::runtime_error("cannot create a file in " + dir.string() + ": " + std::generic_category().message(errno));
  RemoveOnExit remove{tmp};
  try {
    if (!png) write_all(fd, svg, tmp);
    if (::fchmod(fd, 0644) != 0) throw std::runtime_error("cannot write " + tmp + ": " + std::generic_category().message(errno));
  } catch (...) {
    ::close(fd);
    throw;
  }
  if (::close(fd) != 0) throw std::runtime_error("cannot write " + tmp + ": " + std::generic_category().message(errno));
  if (png) svg::svg_to_png(svg, tmp, width, height, rsvg);
  {
    const int f = ::open(tmp.c_str(), O_RDONLY);
    if (f >= 0) {
      ::fsync(f);
      ::close(f);
    }
  }
  if (force) {
    std::error_code ec;
    fs::rename(tmp, out, ec);
    if (ec) throw std::runtime_error("cannot rename " + tmp + " to " + out.string() + ": " + ec.message());
  } else {
    // Never over a file that appeared since the flags were checked.
    if (::renameat2(AT_FDCWD, tmp.c_str(), AT_FDCWD, out.c_str(), RENAME_NOREPLACE) != 0) {
      if (errno == EEXIST) throw UsageError(exists_message(out));
      if (errno != EINVAL && errno != ENOSYS)
        throw std::runtime_error("cannot rename " + tmp + " to " + out.string() + ": " +
                                 std::generic_category().message(errno));
      std::error_code ec;  // a file system without RENAME_NOREPLACE: check, then rename
      if (fs::exists(fs::symlink_status(out, ec))) throw UsageError(exists_message(out));
      fs::rename(tmp, out, ec);
      if (ec) throw std::runtime_error("cannot rename " + tmp + " to " + out.string() + ": " + ec.message());
    }
  }
  remove.path.clear();
}

namespace {

struct PlotOptions {
  std::vector<PlotSource> sources;
  std::filesystem::path out;
  bool png = false;  ///< else svg (from the extension of --out)
  bool force = false;
  int width = 1100, height = 450;  ///< --size [px]
  std::filesystem::path rsvg;      ///< rsvg-convert (png only)
};

/// Fetches the job curves (the client is made only when a job id is given), writes the figure.
int plot(const std::function<ServiceClient&()>& client, const PlotOptions& o) {
  std::vector<PlotCurve> curves;
  for (const PlotSource& src : o.sources) {
    if (src.job_id != 0) {
      curves.push_back(job_curve(client(), src.job_id));
      if (!curves.back().note.empty())
        std::fprintf(stderr, "demctl: %s is running: plotting its %zu samples so far\n", curves.back().name.c_str(),
                     curves.back().eps1.size());
    } else {
      std::string name = src.text;
      while (name.size() > 1 && name.back() == '/') name.pop_back();
      curves.push_back(read_run_folder(src.dir, name));
    }
  }
  write_plot(o.out, plot_svg(curves, o.width, o.height), o.png, o.width, o.height, o.force, o.rsvg);
  std::size_t samples = 0;
  for (const PlotCurve& c : curves) samples += c.eps1.size();
  std::printf("wrote %s (%zu curves, %zu samples)\n", o.out.c_str(), curves.size(), samples);
  std::fflush(stdout);
  return 0;
}

struct PlotFlags {
  explicit PlotFlags(CLI::App& app)
      : leaf(app, "plot",
             "q-eps1 and eps_v-eps1 of triaxial jobs (ids on the server or `demctl run triaxial` folders), "
             "overlaid, as SVG or PNG"),
        sources_option(leaf.app()->add_option("sources", sources,
                                              "a job id (succeeded, or running: its samples so far) or the --out "
                                              "folder of `demctl run triaxial` (samples.csv, result.json); one or "
                                              "more")),
        out(leaf.app(), "--out", "the figure (required): .svg, or .png (rsvg-convert)", "FIG.svg|FIG.png"),
        force(leaf.app(), "--force", "replace --out if it exists"),
        size(leaf.app(), "--size", "figure size in pixels, each 200..10000", "WIDTHxHEIGHT") {
    sources_option->type_name("ID|DIR");
    size.option->default_str("1100x450");
    leaf.app()->footer(
        "Two panels: q [kPa] and eps_v [%] (dilation positive) against eps1 [%], one curve per argument; the legend "
        "names each job and only the inputs that differ between them (sigma3, RD, model, ang, alpha, E_c, phi_mu, "
        "elements, seed, I, ...). An argument of digits only is a job id (write ./12 for a folder named 12); the server "
        "is contacted only for job ids. The extension of --out decides the format; PNG needs rsvg-convert (Debian "
        "package librsvg2-bin). The figure is written to a temporary file and renamed into place.");
  }
  CLI::App* app() const { return leaf.app(); }

  Run check() const {
    leaf.reject_extras();
    PlotOptions o;
    if (sources.empty())
      throw UsageError("plot needs a job ID or a run folder: allowed 'demctl plot ID|DIR [ID|DIR ...] --out FIG.svg|FIG.png'");
    constexpr std::size_t kMaxCurves = 50;
    if (sources.size() > kMaxCurves)
      throw UsageError("plot: " + std::to_string(sources.size()) + " curves: allowed at most " +
                       std::to_string(kMaxCurves));
    if (!out.given() || out.text.find_first_not_of(" \t") == std::string::npos)
      throw UsageError("--out is missing: allowed a file name ending in .svg or .png (required by plot)");
    o.out = out.text;
    o.png = plot_out_is_png(o.out);
    o.force = force.on;
    if (size.given()) {
      const std::string& text = size.text;
      const std::string allowed = "WIDTHxHEIGHT in pixels, each an integer 200..10000 (e.g. 1100x450)";
      const std::size_t x = text.find('x');
      if (x == std::string::npos) throw UsageError(bad_flag("--size", text.empty() ? "''" : text, allowed));
      try {
        o.width = static_cast<int>(parse_integer("--size", text.substr(0, x), 200, allowed));
        o.height = static_cast<int>(parse_integer("--size", text.substr(x + 1), 200, allowed));
      } catch (const UsageError&) {
        throw UsageError(bad_flag("--size", text, allowed));
      }
      if (o.width > 10000 || o.height > 10000) throw UsageError(bad_flag("--size", text, allowed));
    }
    check_plot_out(o.out, o.force);
    if (o.png) {
      const auto rsvg = svg::find_program("rsvg-convert");
      if (!rsvg)
        throw UsageError("--out = " + out.text +
                         ": a .png needs rsvg-convert, which is not in $PATH (Debian: apt-get install librsvg2-bin); "
                         ".svg works without it");
      o.rsvg = *rsvg;
    }
    for (const std::string& a : sources) o.sources.push_back(parse_plot_source(a));
    return leaf.run_lazily([o](const std::function<ServiceClient&()>& client) { return plot(client, o); });
  }

  ServiceLeaf leaf;
  std::vector<std::string> sources;
  CLI::Option* sources_option;
  TextOption out;
  BoolFlag force;
  TextOption size;
};

}  // namespace

Command add_plot_command(CLI::App& app) { return make_command<PlotFlags>(app); }

}  // namespace demctl
