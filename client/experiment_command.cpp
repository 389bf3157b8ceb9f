#include "experiment_command.hpp"

#include <algorithm>
#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <system_error>
#include <vector>

#include "cli_support.hpp"
#include "dem/experiment_csv.hpp"
#include "dem/input_error.hpp"
#include "job_flags.hpp"
#include "listing.hpp"
#include "service_command.hpp"

namespace demctl {

namespace {
// dem::validate_experiment_conditions' ranges, in the flags' units (kPa, %).
static_assert(dem::kMaxExperimentSigma3 == 1e9);
constexpr const char* kSigma3Allowed = "0 < sigma3 <= 1e6 (kPa)";
constexpr const char* kRdAllowed = "0..100 (%)";
}  // namespace

namespace {

using nlohmann::json;

std::pair<double, double> eps1_range(const dem::v1::Experiment& e) {
  if (e.points_size() == 0) return {0.0, 0.0};
  double lo = e.points(0).eps1(), hi = lo;
  for (const auto& p : e.points()) {
    lo = std::min(lo, p.eps1());
    hi = std::max(hi, p.eps1());
  }
  return {lo, hi};
}

}  // namespace

dem::v1::Experiment experiment_from_csv(const std::string& file, std::string_view text, const std::string& name,
                                        double sigma3_kpa, double rd_percent, const dem::ExperimentCsvOptions& options) {
  dem::v1::Experiment e;
  const std::filesystem::path path(file);
  const std::string chosen = name.empty() ? path.stem().string() : name;
  if (name.empty()) {
    try {
      check_name("--name", chosen);
    } catch (const UsageError&) {
      throw UsageError(bad_flag("--name", "(the file stem) '" + chosen + "'",
                                "1..100 characters of A-Z a-z 0-9 . _ - (give --name NAME)"));
    }
  } else {
    check_name("--name", chosen);
  }
  try {
    dem::validate_experiment_conditions(1e3 * sigma3_kpa, rd_percent / 100.0);
  } catch (const dem::InputError& err) {
    const bool sigma3 = err.field() == "experiment.sigma3_pa";
    throw UsageError(sigma3 ? bad_flag("--sigma3", num(sigma3_kpa), kSigma3Allowed)
                            : bad_flag("--rd", num(rd_percent), kRdAllowed));
  }
  dem::ExperimentCurve curve;
  try {
    curve = dem::parse_experiment_csv(text, options);
  } catch (const std::invalid_argument& err) {
    throw UsageError(file + ": " + one_line(err.what()));
  }
  e.set_name(chosen);
  e.set_sigma3_pa(1e3 * sigma3_kpa);
  e.set_rd(rd_percent / 100.0);
  e.set_source(path.filename().string());
  for (std::size_t i = 0; i < curve.eps1.size(); ++i) {
    dem::v1::ExperimentPoint* p = e.add_points();
    p->set_eps1(curve.eps1[i]);
    p->set_q_pa(curve.q[i]);
    p->set_eps_v(curve.eps_v[i]);
  }
  return e;
}

json experiment_json(const dem::v1::Experiment& e, bool curve) {
  json j;
  j["name"] = e.name();
  j["source"] = e.source();
  j["sigma3_kPa"] = e.sigma3_pa() / 1e3;
  j["rd_percent"] = 100.0 * e.rd();
  if (e.points_size() > 0) {  // ListExperiments sends none
    j["points"] = e.points_size();
    const auto [lo, hi] = eps1_range(e);
    j["eps1_range_percent"] = {100.0 * lo, 100.0 * hi};
  }
  if (e.has_macro()) {
    const dem::v1::MacroParameters& m = e.macro();
    j["macro"] = {{"E0_MPa", m.e0_pa() / 1e6}, {"nu0", m.nu0()}, {"phi_peak_deg", m.phi_peak_deg()},
                  {"phi_c_deg", m.phi_c_deg()}, {"psi_deg", m.psi_deg()}};
  } else {
    j["macro"] = nullptr;
  }
  j["create_time_ms"] = e.create_time_ms();
  if (!e.owner().empty()) j["owner"] = e.owner();
  if (curve) {
    json eps1 = json::array(), q = json::array(), epsv = json::array();
    for (const auto& p : e.points()) {
      eps1.push_back(p.eps1());
      q.push_back(p.q_pa() / 1e3);
      epsv.push_back(p.eps_v());
    }
    j["curve"] = {{"eps1", eps1}, {"q_kPa", q}, {"eps_v", epsv}};
  }
  return j;
}

std::string experiment_details(const dem::v1::Experiment& e) {
  std::vector<std::vector<std::string>> rows;
  rows.push_back({"name:", e.name()});
  if (!e.source().empty()) rows.push_back({"source:", e.source()});
  rows.push_back({"sigma3:", num(e.sigma3_pa() / 1e3) + " kPa"});
  rows.push_back({"RD:", num(100.0 * e.rd(), "%.4g") + " %"});
  const auto [lo, hi] = eps1_range(e);
  rows.push_back({"points:", std::to_string(e.points_size()) + " (eps1 " + num(100.0 * lo, "%.3g") + " .. " +
                                 num(100.0 * hi, "%.3g") + " %)"});
  if (e.has_macro()) {
    const dem::v1::MacroParameters& m = e.macro();
    rows.push_back({"E0:", num(m.e0_pa() / 1e6, "%.4g") + " MPa"});
    rows.push_back({"nu0:", num(m.nu0(), "%.3f")});
    rows.push_back({"phi_peak:", num(m.phi_peak_deg(), "%.2f") + " deg"});
    rows.push_back({"phi_c:", num(m.phi_c_deg(), "%.2f") + " deg"});
    rows.push_back({"psi:", num(m.psi_deg(), "%.2f") + " deg"});
  }
  if (!e.owner().empty()) rows.push_back({"owner:", e.owner()});
  return text_table(rows);
}

std::string experiments_table(const google::protobuf::RepeatedPtrField<dem::v1::Experiment>& list) {
  std::vector<std::vector<std::string>> rows = {{"NAME", "SIGMA3[kPa]", "RD[%]", "POINTS", "E0[MPa]", "nu0",
                                                 "phi_peak[deg]", "phi_c[deg]", "psi[deg]", "SOURCE"}};
  for (const dem::v1::Experiment& e : list) {
    const bool m = e.has_macro();
    rows.push_back({e.name(), num(e.sigma3_pa() / 1e3), num(100.0 * e.rd(), "%.4g"),
                    e.points_size() ? std::to_string(e.points_size()) : "-",
                    m ? num(e.macro().e0_pa() / 1e6, "%.4g") : "-", m ? num(e.macro().nu0(), "%.3f") : "-",
                    m ? num(e.macro().phi_peak_deg(), "%.2f") : "-", m ? num(e.macro().phi_c_deg(), "%.2f") : "-",
                    m ? num(e.macro().psi_deg(), "%.2f") : "-", e.source().empty() ? "-" : e.source()});
  }
  return text_table(rows);
}

namespace {

struct ImportOptions {
  std::string file;                 ///< the CSV file, for messages
  dem::v1::Experiment experiment;   ///< name, sigma3, rd, points, source: parsed and validated
  bool json = false;                ///< --format json: the stored experiment as `experiment show` (without points)
};

constexpr std::uintmax_t kMaxExperimentFileBytes = 64u << 20;

/// The text of an experiment file, or a UsageError "FILE: cannot read ...".
std::string read_experiment_file(const std::string& file) {
  std::error_code ec;
  if (std::filesystem::is_directory(file, ec)) throw UsageError(file + ": cannot read: a folder, allowed a CSV file");
  const std::uintmax_t size = std::filesystem::file_size(file, ec);
  if (!ec && size > kMaxExperimentFileBytes)
    throw UsageError(file + ": " + std::to_string(size) + " bytes: allowed a CSV file of at most 64 MiB");
  std::ifstream in(file, std::ios::binary);
  if (!in) throw UsageError(file + ": cannot read: " + std::generic_category().message(errno));
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

int import_experiment(ServiceClient& client, const ImportOptions& o) {
  dem::v1::ImportExperimentRequest request;
  *request.mutable_experiment() = o.experiment;
  dem::v1::Experiment e;
  auto context = ServiceClient::call_context();
  client.check(client.stub().ImportExperiment(context.get(), request, &e));
  if (e.points_size() == 0) *e.mutable_points() = o.experiment.points();  // for the eps1 range
  if (o.json) {
    print(experiment_json(e, false).dump(2) + "\n");
    return 0;
  }
  std::string text = "imported " + o.file + "\n" + experiment_details(e);
  print(text + e.name() + "\n");
  return 0;
}

int list_experiments(ServiceClient& client, bool as_json) {
  dem::v1::ListExperimentsRequest request;
  dem::v1::ListExperimentsResponse response;
  auto context = ServiceClient::call_context();
  client.check(client.stub().ListExperiments(context.get(), request, &response));
  if (as_json) {
    nlohmann::json all = nlohmann::json::array();
    for (const dem::v1::Experiment& e : response.experiments()) all.push_back(experiment_json(e, false));
    print(all.dump(2) + "\n");
  } else {
    print(experiments_table(response.experiments()));
  }
  return 0;
}

int show_experiment(ServiceClient& client, const std::string& name, bool as_json) {
  dem::v1::GetExperimentRequest request;
  request.set_name(name);
  dem::v1::Experiment e;
  auto context = ServiceClient::call_context();
  client.check(client.stub().GetExperiment(context.get(), request, &e));
  print(as_json ? experiment_json(e, true).dump(2) + "\n" : experiment_details(e));
  return 0;
}

/// `demctl experiment import FILE`.
struct ImportFlags {
  explicit ImportFlags(CLI::App& experiment)
      : leaf(experiment, "import", "import a drained triaxial test from CSV; prints its macro "
                                                 "parameters, its name as the last line"),
        file(leaf.app(), "FILE", "CSV file: columns eps1, q, eps_v (dem/experiment_csv.hpp; README)"),
        sigma3(leaf.app(), "--sigma3", "confining stress of the test [kPa], 0 < sigma3 <= 1e6 (required)", "KPA"),
        rd(leaf.app(), "--rd", "relative density of the sample [%], 0..100 (required)", "PERCENT"),
        name(leaf.app(), "--name", "experiment name, 1..100 of A-Za-z0-9._- (default: the file stem)", "NAME"),
        strain_units(leaf.app(), "--strain-units", "unit of eps1 and eps_v (default: the header's, else percent)",
                     "percent|fraction"),
        stress_units(leaf.app(), "--stress-units", "unit of q (default: the header's, else kPa)", "Pa|kPa|MPa"),
        epsv_sign(leaf.app(), "--epsv-positive",
                  "the sign of eps_v in the file: positive for dilation or for contraction (default: the file's "
                  "'# eps_v positive:' line, else dilation)",
                  "dilation|contraction"),
        format(leaf.app(), {"text", "json"}) {
    leaf.app()->footer("The file is read and checked before anything is sent; a bad file exits 2 with 'FILE: line N, "
                       "column ...'. The server computes the macro parameters (E0, nu0, phi_peak, phi_c, psi) "
                       "with the same definitions as for jobs. --format json: the stored experiment (without its "
                       "points) as one JSON object, the keys of `experiment show --format json`.");
  }
  CLI::App* app() const { return leaf.app(); }

  Run check() const {
    leaf.reject_extras();
    if (!file.given())
      throw UsageError("experiment import needs a FILE: allowed 'demctl experiment import FILE.csv --sigma3 KPA --rd PERCENT'");
    if (!sigma3.given()) throw UsageError(std::string("--sigma3 is missing: allowed ") + kSigma3Allowed + ", required by experiment import");
    if (!rd.given()) throw UsageError(std::string("--rd is missing: allowed ") + kRdAllowed + ", required by experiment import");
    // Numbers here; their ranges are core's, checked by experiment_from_csv.
    const double sigma3_kpa = parse_real("--sigma3", sigma3.text, kSigma3Allowed, [](double) { return true; });
    const double rd_percent = parse_real("--rd", rd.text, kRdAllowed, [](double) { return true; });
    if (name.given()) check_name("--name", name.text);
    dem::ExperimentCsvOptions csv;
    if (strain_units.given()) {
      csv.strain_unit = dem::strain_unit_from_name(strain_units.text);
      if (!csv.strain_unit) throw UsageError(bad_flag("--strain-units", strain_units.text, "percent, fraction"));
    }
    if (stress_units.given()) {
      csv.stress_unit = dem::stress_unit_from_name(stress_units.text);
      if (!csv.stress_unit) throw UsageError(bad_flag("--stress-units", stress_units.text, "Pa, kPa, MPa"));
    }
    if (epsv_sign.given()) {
      csv.volumetric_sign = dem::volumetric_sign_from_name(epsv_sign.text);
      if (!csv.volumetric_sign) throw UsageError(bad_flag("--epsv-positive", epsv_sign.text, "dilation, contraction"));
    }
    ImportOptions o;
    o.json = format.value() == "json";
    o.file = file.text;
    o.experiment = experiment_from_csv(o.file, read_experiment_file(o.file), name.given() ? name.text : "",
                                       sigma3_kpa, rd_percent, csv);
    return leaf.run([o](ServiceClient& client) { return import_experiment(client, o); });
  }

  ServiceLeaf leaf;
  TextOption file, sigma3, rd, name, strain_units, stress_units, epsv_sign;
  FormatFlag format;
};

/// `demctl experiment show NAME`.
struct ShowFlags {
  explicit ShowFlags(CLI::App& experiment)
      : leaf(experiment, "show", "show one experiment (json: with its points)"),
        name(leaf.app(), "NAME", "experiment name"),
        format(leaf.app(), {"table", "json"}) {}
  CLI::App* app() const { return leaf.app(); }

  Run check() const {
    leaf.reject_extras();
    if (!name.given()) throw UsageError("experiment show needs a NAME: allowed 'demctl experiment show NAME'");
    check_name("NAME", name.text);
    const bool as_json = format.value() == "json";
    return leaf.run([experiment = name.text, as_json](ServiceClient& client) {
      return show_experiment(client, experiment, as_json);
    });
  }

  ServiceLeaf leaf;
  TextOption name;
  FormatFlag format;
};

}  // namespace

Command add_experiment_command(CLI::App& app) {
  CLI::App* experiment =
      add_command(app, "experiment", "laboratory triaxial tests on the server: import FILE.csv, list, show NAME");
  return command_group(experiment,
                       {make_command<ImportFlags>(*experiment),
                        list_command(*experiment, "list the imported experiments", list_experiments),
                        make_command<ShowFlags>(*experiment)},
                       [experiment] { return no_command_message(experiment, "import FILE, list, show NAME"); });
}

}  // namespace demctl
