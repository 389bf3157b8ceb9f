#include "experiment_command.hpp"

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <filesystem>
#include <stdexcept>

#include "job_flags.hpp"
#include "listing.hpp"

namespace demctl {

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

void check_experiment_name(const std::string& flag, const std::string& name) {
  const bool ok = !name.empty() && name.size() <= 100 && std::all_of(name.begin(), name.end(), [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '_' || c == '-';
  });
  if (!ok) throw UsageError(bad_flag(flag, "'" + name + "'", "1..100 characters of A-Z a-z 0-9 . _ -"));
}

dem::v1::Experiment experiment_from_csv(const std::string& file, std::string_view text, const std::string& name,
                                        double sigma3_kpa, double rd_percent, const dem::ExperimentCsvOptions& options) {
  dem::v1::Experiment e;
  const std::filesystem::path path(file);
  const std::string chosen = name.empty() ? path.stem().string() : name;
  if (name.empty()) {
    try {
      check_experiment_name("--name", chosen);
    } catch (const UsageError&) {
      throw UsageError(bad_flag("--name", "(the file stem) '" + chosen + "'",
                                "1..100 characters of A-Z a-z 0-9 . _ - (give --name NAME)"));
    }
  } else {
    check_experiment_name("--name", chosen);
  }
  if (!(sigma3_kpa > 0.0 && sigma3_kpa <= 1e6)) throw UsageError(bad_flag("--sigma3", num(sigma3_kpa), "0 < sigma3 <= 1e6 (kPa)"));
  if (!(rd_percent >= 0.0 && rd_percent <= 100.0)) throw UsageError(bad_flag("--rd", num(rd_percent), "0..100 (%)"));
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

int experiment_import_command(ServiceClient& client, const ExperimentImportOptions& o) {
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

int experiment_list_command(ServiceClient& client, const ExperimentListOptions& o) {
  dem::v1::ListExperimentsRequest request;
  dem::v1::ListExperimentsResponse response;
  auto context = ServiceClient::call_context();
  client.check(client.stub().ListExperiments(context.get(), request, &response));
  if (o.json) {
    json all = json::array();
    for (const dem::v1::Experiment& e : response.experiments()) all.push_back(experiment_json(e, false));
    print(all.dump(2) + "\n");
  } else {
    print(experiments_table(response.experiments()));
  }
  return 0;
}

int experiment_show_command(ServiceClient& client, const ExperimentShowOptions& o) {
  dem::v1::GetExperimentRequest request;
  request.set_name(o.name);
  dem::v1::Experiment e;
  auto context = ServiceClient::call_context();
  client.check(client.stub().GetExperiment(context.get(), request, &e));
  print(o.json ? experiment_json(e, true).dump(2) + "\n" : experiment_details(e));
  return 0;
}

}  // namespace demctl
