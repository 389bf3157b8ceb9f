#include "campaign_report.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <stdexcept>
#include <system_error>
#include <utility>

#include "campaign_listing.hpp"
#include "convert.hpp"
#include "job_flags.hpp"
#include "listing.hpp"
#include "file_write.hpp"
#include "svg_plot.hpp"

namespace demctl {

namespace {

using nlohmann::json;
namespace fs = std::filesystem;

/// Numbers in the files: 10 significant digits.
std::string full(double v) { return num(v, "%.10g"); }

/// The shortest text that reads back as the same double.
std::string exact(double v) {
  char buf[64];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, r.ptr);
}

/// A CSV field: quoted when it holds a comma, a quote or a newline.
std::string csv_field(const std::string& s) {
  if (s.find_first_of(",\"\n\r") == std::string::npos) return s;
  std::string out = "\"";
  for (char c : s) {
    if (c == '"') out += '"';
    out += (c == '\n' || c == '\r') ? ' ' : c;
  }
  return out + "\"";
}

/// One line for a '#' comment.
std::string comment_text(std::string s) {
  for (char& c : s)
    if (c == '\n' || c == '\r') c = ' ';
  return s;
}

json macro_full(const dem::v1::MacroParameters& m) {
  return {{"E0_Pa", m.e0_pa()},   {"E0_MPa", m.e0_pa() / 1e6}, {"nu0", m.nu0()},
          {"phi_peak_deg", m.phi_peak_deg()}, {"phi_c_deg", m.phi_c_deg()}, {"psi_deg", m.psi_deg()}};
}

json params_full(const dem::v1::ModelParameters& p) {
  return {{"si",
           {{"spheres_per_element", p.spheres_per_element()},
            {"angularity", p.angularity()},
            {"stiffness_ratio", p.stiffness_ratio()},
            {"contact_modulus_Pa", p.contact_modulus_pa()},
            {"friction_rad", p.friction_deg() * std::numbers::pi / 180.0}}},
          {"paper", parameters_json(p)}};
}

/// One experiment's record for JSON: name, source, sigma3, RD, points, and (from the campaign's view,
/// when it has it) the final strain the candidates ran to.
json experiment_full(const dem::v1::Experiment& e, const dem::v1::CampaignExperiment* x) {
  json j = {{"name", e.name()},
            {"source", e.source()},
            {"sigma3_Pa", e.sigma3_pa()},
            {"sigma3_kPa", e.sigma3_pa() / 1e3},
            {"rd", e.rd()},
            {"rd_percent", 100.0 * e.rd()},
            {"points", e.points_size()}};
  if (x) j["final_strain"] = x->final_strain();
  return j;
}

/// The campaign's view of its experiment k (Campaign.experiments), or null (a server before them).
const dem::v1::CampaignExperiment* campaign_experiment(const dem::v1::Campaign& c, std::size_t k) {
  return k < static_cast<std::size_t>(c.experiments_size()) ? &c.experiments(static_cast<int>(k)) : nullptr;
}

/// Candidate k's state and macro values from `from` (k itself, or one of its CandidateExperiments:
/// the same fields), and its replicate jobs at `experiment` (-1: every replicate) with the first
/// that succeeded as the model job (0: none).
template <class From>
CandidateAt candidate_at(const From& from, const dem::v1::CampaignCandidate& k, int experiment, bool stopped) {
  CandidateAt a;
  a.job_state = from.job_state();
  a.has_macro = from.has_macro() && from.job_state() == dem::v1::JOB_STATE_SUCCEEDED && !stopped;
  a.macro = from.macro();
  a.has_sd = a.has_macro && from.has_macro_sd();
  a.macro_sd = from.macro_sd();
  for (const dem::v1::CampaignReplicate& r : k.replicates()) {
    if (experiment >= 0 && r.experiment() != experiment) continue;
    a.replicate_jobs.push_back(r.job_id());
    if (r.job_state() == dem::v1::JOB_STATE_SUCCEEDED && a.model_job_id == 0) a.model_job_id = r.job_id();
  }
  return a;
}

}  // namespace

std::vector<CandidateAt> candidate_at_experiments(const dem::v1::Campaign& c, const dem::v1::CampaignCandidate& k) {
  const bool stopped = k.has_early_stop();
  // One experiment: the candidate's own fields (its replicates all at it).
  if (k.experiments_size() == 0) {
    CandidateAt a = candidate_at(k, k, -1, stopped);
    a.experiment = c.experiments_size() > 0 ? c.experiments(0).name() : c.spec().experiment();
    a.job_id = k.job_id();
    a.replicates = std::max(1, k.replicates_size());
    a.replicates_succeeded = k.replicates_size() > 0 ? k.replicates_succeeded() : (a.has_macro ? 1 : 0);
    if (a.replicate_jobs.empty()) a.replicate_jobs.push_back(k.job_id());
    if (a.model_job_id == 0) a.model_job_id = a.job_id;
    if (stopped) a.early_stop_bound = k.early_stop().bound();
    return {a};
  }
  std::vector<CandidateAt> out;
  for (int e = 0; e < k.experiments_size(); ++e) {
    const dem::v1::CandidateExperiment& x = k.experiments(e);
    CandidateAt a = candidate_at(x, k, e, stopped);
    a.experiment = x.experiment();
    a.replicates_succeeded = x.replicates_succeeded();
    a.replicates = static_cast<int>(a.replicate_jobs.size());
    a.job_id = a.replicate_jobs.empty() ? 0 : a.replicate_jobs.front();
    if (a.model_job_id == 0) a.model_job_id = a.job_id;
    if (stopped)
      a.early_stop_bound = e < k.early_stop().experiment_bounds_size() ? k.early_stop().experiment_bounds(e)
                                                                        : k.early_stop().bound();
    out.push_back(a);
  }
  return out;
}

const dem::v1::CampaignCandidate* best_candidate(const dem::v1::Campaign& c) {
  if (c.best_job_id() == 0) return nullptr;
  for (const dem::v1::CampaignCandidate& k : c.candidates())
    if (k.job_id() == c.best_job_id()) return &k;
  return nullptr;
}

const std::vector<std::string>& report_file_names() {
  static const std::vector<std::string> names = {"calibrated.json", "history.csv", "curves.csv", "curves.svg"};
  return names;
}

void check_report_dir(const fs::path& dir, bool force) {
  std::error_code ec;
  if (dir.empty()) throw UsageError("--out is missing: allowed a folder path (required; created if missing)");
  const auto st = fs::status(dir, ec);
  if (!fs::exists(st)) return;
  if (!fs::is_directory(st)) throw UsageError(bad_flag("--out", dir.string(), "a folder (this is not one)"));
  if (force) return;
  for (const std::string& name : report_file_names()) {
    if (fs::exists(fs::symlink_status(dir / name, ec))) {
      throw UsageError(bad_flag("--out", dir.string(),
                                "a folder without calibrated.json, history.csv, curves.csv, curves.svg (it has " +
                                    name + "; add --force to replace them)"));
    }
  }
}

json calibrated_json(const dem::v1::Campaign& c, const std::vector<dem::v1::Experiment>& experiments,
                     const dem::v1::MacroParameters* best_macro) {
  if (experiments.empty()) throw std::invalid_argument("calibrated_json: no experiment");
  const dem::v1::Experiment& e = experiments.front();
  json j;
  j["campaign"] = {{"id", c.id()},
                   {"name", c.name()},
                   {"state", dem::wire::state_name(c.state())},
                   {"message", c.message()},
                   {"sweep", c.sweep()},
                   {"rounds", c.rounds()},
                   {"candidates", c.candidates_size()},
                   {"replicates", std::max(1, c.spec().settings().replicates())},
                   {"jobs", c.jobs() > 0 ? c.jobs() : c.candidates_size()},
                   {"early_stops", c.early_stops()},
                   {"failed_candidates", c.failed_candidates()},
                   {"runs", runs_text(c)},
                   {"create_time_ms", c.create_time_ms()},
                   {"end_time_ms", c.end_time_ms()}};
  // The first experiment, as before several; `experiments` below has every one.
  j["experiment"] = experiment_full(e, nullptr);
  const dem::v1::MacroParameters& target = c.has_target() ? c.target() : e.macro();
  j["targets"] = macro_full(target);
  // Each experiment: its conditions, its targets, and the calibrated candidate there (the mean over
  // its replicates at that experiment, their sd, and the job whose curve the report draws).
  const dem::v1::CampaignCandidate* best = best_candidate(c);
  const std::vector<CandidateAt> at = best ? candidate_at_experiments(c, *best) : std::vector<CandidateAt>{};
  json per = json::array();
  for (std::size_t k = 0; k < experiments.size(); ++k) {
    json x = experiment_full(experiments[k], campaign_experiment(c, k));
    x["targets"] = macro_full(k == 0 ? target : experiments[k].macro());
    if (k < at.size()) {
      const CandidateAt& a = at[k];
      x["calibrated"] = {{"job_state", dem::wire::state_name(a.job_state)},
                         {"macro", a.has_macro ? macro_full(a.macro) : json(nullptr)},
                         {"macro_sd", a.has_sd ? macro_full(a.macro_sd) : json(nullptr)},
                         {"replicates", a.replicates},
                         {"replicates_succeeded", a.replicates_succeeded},
                         {"replicate_jobs", a.replicate_jobs},
                         {"curve_job_id", a.model_job_id}};
      if (a.early_stop_bound) x["calibrated"]["early_stop_bound_deg"] = *a.early_stop_bound;
    } else {
      x["calibrated"] = nullptr;
    }
    per.push_back(x);
  }
  j["experiments"] = per;
  j["calibrated"] = c.has_best() ? params_full(c.best()) : json(nullptr);
  j["steps"] = steps_json(c);
  // Each calibrated parameter's interval (its step's; "text" is value +- interval, or why there is none).
  // After a model switch or a second pass, the steps of the pass that gave the calibrated parameters.
  json intervals = json::object();
  for (const dem::v1::CampaignStepOutcome* s : calibrated_pass_steps(c))
    intervals[step_parameter(s->step())] = interval_json(s->step(), s->interval());
  j["intervals"] = intervals;
  const dem::v1::MacroParameters* m = best_macro ? best_macro : (best && best->has_macro() ? &best->macro() : nullptr);
  j["best_job"] = c.best_job_id() ? json{{"id", c.best_job_id()}, {"macro", m ? macro_full(*m) : json(nullptr)}}
                                  : json(nullptr);
  j["units"] = {{"E0_Pa", "Pa"},
                {"E0_MPa", "MPa"},
                {"contact_modulus_Pa", "Pa"},
                {"E_c_MPa", "MPa"},
                {"friction_rad", "rad"},
                {"angles", "deg (*_deg, phi_mu_deg)"},
                {"sigma3_kPa", "kPa"},
                {"rd", "fraction"},
                {"rd_percent", "%"},
                {"steps.target/reached", "steps.unit: deg (phi_c, phi_peak), MPa (E0), - (nu0)"},
                {"final_strain", "fraction"},
                {"intervals", "intervals.*.unit: - (ang, alpha), MPa (E_c), deg (phi_mu); 95 % delta method"}};
  return j;
}

std::string history_csv(const dem::v1::Campaign& c) {
  std::string s =
      "index,round,step,model,ang,alpha,E_c_MPa,phi_mu_deg,job_id,job_state,phi_c_deg,nu0,E0_MPa,phi_peak_deg,"
      "psi_deg,error,replicates,replicates_succeeded,replicate_jobs,phi_c_sd_deg,nu0_sd,E0_sd_MPa,phi_peak_sd_deg,"
      "psi_sd_deg,early_stop_reason,experiment,early_stop_bound_deg\n";
  // A row per candidate per experiment (one experiment: a row per candidate), the candidate's columns
  // repeated; job, state, macro, replicates and the early stop's bound are those at the row's experiment.
  for (const dem::v1::CampaignCandidate& k : c.candidates()) {
    const dem::v1::ModelParameters& p = k.params();
    const std::string candidate = std::to_string(k.index()) + "," + std::to_string(k.round()) + "," +
                                  csv_field(step_name(k.step())) + "," + model_name(p.spheres_per_element()) + "," +
                                  full(p.angularity()) + "," + full(p.stiffness_ratio()) + "," +
                                  full(p.contact_modulus_pa() / 1e6) + "," + full(p.friction_deg()) + ",";
    for (const CandidateAt& a : candidate_at_experiments(c, k)) {
      const bool m = a.has_macro, sd = a.has_sd;
      const dem::v1::MacroParameters& mm = a.macro;
      const dem::v1::MacroParameters& d = a.macro_sd;
      std::string jobs;
      for (std::int64_t j : a.replicate_jobs) jobs.append(jobs.empty() ? "" : ";").append(std::to_string(j));
      s += candidate + std::to_string(a.job_id) + "," + dem::wire::state_name(a.job_state) + "," +
           (m ? full(mm.phi_c_deg()) : "") + "," + (m ? full(mm.nu0()) : "") + "," + (m ? full(mm.e0_pa() / 1e6) : "") +
           "," + (m ? full(mm.phi_peak_deg()) : "") + "," + (m ? full(mm.psi_deg()) : "") + "," + csv_field(k.error());
      // Replicates: how many, how many succeeded, their jobs; the spread (sample sd) of the macro over them.
      s += "," + std::to_string(a.replicates) + "," + std::to_string(a.replicates_succeeded) + "," + jobs + "," +
           (sd ? full(d.phi_c_deg()) : "") + "," + (sd ? full(d.nu0()) : "") + "," + (sd ? full(d.e0_pa() / 1e6) : "") +
           "," + (sd ? full(d.phi_peak_deg()) : "") + "," + (sd ? full(d.psi_deg()) : "") + "," +
           csv_field(k.has_early_stop() ? k.early_stop().reason() : "") + "," + csv_field(a.experiment) + "," +
           (a.early_stop_bound ? full(*a.early_stop_bound) : "") + "\n";
    }
  }
  return s;
}

std::string curves_csv(const dem::v1::Campaign& c, const std::vector<ReportExperiment>& experiments) {
  std::string s;
  for (const ReportExperiment& x : experiments) {
    const dem::v1::Experiment& e = x.experiment;
    s += "# curves of campaign " + std::to_string(c.id()) + ": source experiment = " + comment_text(e.name()) +
         " (sigma3 = " + num(e.sigma3_pa() / 1e3, "%.6g") + " kPa, RD = " + num(100.0 * e.rd(), "%.4g") +
         " %), source model = " +
         (x.model_job_id ? "job " + std::to_string(x.model_job_id) + " (the best candidate" +
                               (experiments.size() > 1 ? " at " + comment_text(e.name()) : std::string()) + "; " +
                               std::to_string(x.model.size()) + " samples)"
                         : std::string("none yet (no best job)")) +
         "\n";
  }
  s += "# eps1: axial strain, fraction, compression positive; q_kPa: deviator sigma1 - sigma3 in kPa; eps_v: "
       "volumetric strain, fraction, DILATION positive; experiment: the experiment the row belongs to (the model "
       "rows: the best candidate's job at it)\n";
  s += "source,eps1,q_kPa,eps_v,experiment\n";
  for (const ReportExperiment& x : experiments) {
    const std::string name = csv_field(x.experiment.name());
    for (const dem::v1::ExperimentPoint& p : x.experiment.points())
      s += "experiment," + exact(p.eps1()) + "," + exact(p.q_pa() / 1e3) + "," + exact(p.eps_v()) + "," + name + "\n";
    for (const dem::v1::Sample& p : x.model)
      s += "model," + exact(p.eps1()) + "," + exact(p.q_pa() / 1e3) + "," + exact(p.eps_v()) + "," + name + "\n";
  }
  return s;
}

std::string curves_svg(const std::vector<ReportExperiment>& experiments, const std::string& model) {
  // One experiment: black and red. Several: a colour per experiment, its points and its model alike.
  static const std::vector<std::string> palette = {"#1f77b4", "#d62728", "#2ca02c", "#9467bd",
                                                   "#ff7f0e", "#8c564b", "#e377c2", "#17becf"};
  const bool several = experiments.size() > 1;
  std::vector<svg::Series> qs, vs;
  for (std::size_t k = 0; k < experiments.size(); ++k) {
    const ReportExperiment& x = experiments[k];
    const dem::v1::Experiment& e = x.experiment;
    const std::string colour = several ? palette[k % palette.size()] : "#000000";
    const std::string at = several ? " (sigma3 = " + num(e.sigma3_pa() / 1e3, "%.4g") + " kPa)" : std::string();
    svg::Series eq{"experiment " + e.name() + at, {}, {}, {colour, 1.5, false, true}};
    svg::Series ev = eq;
    svg::Series mq{"model" + (several ? " at " + e.name() : std::string()) + " (job " + std::to_string(x.model_job_id) +
                       ", " + model + ")",
                   {},
                   {},
                   {several ? colour : "#d62728", 2.0, false, false}};
    svg::Series mv = mq;
    for (const dem::v1::ExperimentPoint& p : e.points()) {
      eq.x.push_back(100.0 * p.eps1());
      eq.y.push_back(p.q_pa() / 1e3);
      ev.x.push_back(100.0 * p.eps1());
      ev.y.push_back(100.0 * p.eps_v());
    }
    for (const dem::v1::Sample& p : x.model) {
      mq.x.push_back(100.0 * p.eps1());
      mq.y.push_back(p.q_pa() / 1e3);
      mv.x.push_back(100.0 * p.eps1());
      mv.y.push_back(100.0 * p.eps_v());
    }
    qs.push_back(eq);
    vs.push_back(ev);
    if (!x.model.empty()) {
      qs.push_back(mq);
      vs.push_back(mv);
    }
  }
  // The conditions in the titles: one experiment's sigma3 and RD; several: their RD when they share
  // it (each sigma3 is in the legend).
  std::string conditions;
  if (!experiments.empty()) {
    const dem::v1::Experiment& e = experiments.front().experiment;
    bool same_rd = true;
    for (const ReportExperiment& x : experiments) same_rd = same_rd && x.experiment.rd() == e.rd();
    if (!several) {
      conditions = " (sigma3 = " + num(e.sigma3_pa() / 1e3, "%.4g") + " kPa, RD = " + num(100.0 * e.rd(), "%.3g") + " %)";
    } else if (same_rd) {
      conditions = " (RD = " + num(100.0 * e.rd(), "%.3g") + " %)";
    }
  }
  std::vector<svg::Panel> panels = {
      {"deviator q" + conditions, "axial strain \u03b5\u2081 [%]", "q [kPa]", qs, svg::Corner::BottomRight},
      {"volumetric strain" + conditions, "axial strain \u03b5\u2081 [%]", "\u03b5v [%] (dilation positive)", vs,
       svg::Corner::TopLeft}};
  return svg::render_svg(panels, 1100, 450);
}

std::vector<fs::path> write_campaign_report(const fs::path& dir, const dem::v1::Campaign& c,
                                            const std::vector<ReportExperiment>& experiments,
                                            const dem::v1::MacroParameters* best_macro, bool force) {
  check_report_dir(dir, force);
  std::vector<dem::v1::Experiment> records;
  for (const ReportExperiment& x : experiments) records.push_back(x.experiment);
  const std::string model = c.has_best() ? model_name(c.best().spheres_per_element()) : std::string("-");
  const std::vector<std::string> texts = {calibrated_json(c, records, best_macro).dump(2) + "\n", history_csv(c),
                                          curves_csv(c, experiments), curves_svg(experiments, model)};
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw UsageError("--out = " + dir.string() + ": cannot create the folder: " + ec.message());
  const std::vector<std::string>& names = report_file_names();
  std::vector<fs::path> temps;
  const auto remove_temps = [&] {
    for (const fs::path& t : temps) {
      std::error_code ignored;
      fs::remove(t, ignored);
    }
  };
  try {
    for (std::size_t i = 0; i < names.size(); ++i) {
      std::string tmpl = (dir / ("." + names[i] + ".XXXXXX")).string();
      const int fd = ::mkstemp(tmpl.data());
      if (fd < 0)
        throw std::runtime_error("cannot create a file in " + dir.string() + ": " + std::generic_category().message(errno));
      temps.push_back(tmpl);
      try {
        write_all(fd, texts[i], tmpl);
        if (::fchmod(fd, 0644) != 0 || ::fsync(fd) != 0)
          throw std::runtime_error("cannot write " + tmpl + ": " + std::generic_category().message(errno));
      } catch (...) {
        ::close(fd);
        throw;
      }
      if (::close(fd) != 0) throw std::runtime_error("cannot write " + tmpl + ": " + std::generic_category().message(errno));
    }
    // Checked again right before the renames (the folder may have changed since the flags were read).
    check_report_dir(dir, force);
  } catch (...) {
    remove_temps();
    throw;
  }
  std::vector<fs::path> written;
  for (std::size_t i = 0; i < names.size(); ++i) {
    const fs::path target = dir / names[i];
    fs::rename(temps[i], target, ec);
    if (ec) {
      for (std::size_t k = i; k < temps.size(); ++k) {
        std::error_code ignored;
        fs::remove(temps[k], ignored);
      }
      throw std::runtime_error("cannot rename " + temps[i].string() + " to " + target.string() + ": " + ec.message());
    }
    written.push_back(target);
  }
  const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY);
  if (dfd >= 0) {
    ::fsync(dfd);
    ::close(dfd);
  }
  return written;
}

int campaign_report_command(ServiceClient& client, const CampaignReportOptions& o) {
  const dem::v1::Campaign c = get_campaign(client, o.id);
  std::vector<std::string> names{c.spec().experiment()};
  names.insert(names.end(), c.spec().more_experiments().begin(), c.spec().more_experiments().end());
  // The best candidate at each experiment: the job whose curve is drawn there.
  const dem::v1::CampaignCandidate* best = best_candidate(c);
  const std::vector<CandidateAt> at = best ? candidate_at_experiments(c, *best) : std::vector<CandidateAt>{};
  std::vector<ReportExperiment> experiments;
  dem::v1::MacroParameters macro;
  bool have_macro = false;
  for (std::size_t k = 0; k < names.size(); ++k) {
    ReportExperiment& x = experiments.emplace_back();
    {
      dem::v1::GetExperimentRequest request;
      request.set_name(names[k]);
      auto context = ServiceClient::call_context();
      client.check(client.stub().GetExperiment(context.get(), request, &x.experiment));
    }
    x.model_job_id = k < at.size() ? at[k].model_job_id : 0;
    if (x.model_job_id == 0) continue;
    dem::v1::GetResultsRequest request;
    request.set_id(x.model_job_id);
    dem::v1::GetResultsResponse response;
    auto context = ServiceClient::call_context();
    client.check(client.stub().GetResults(context.get(), request, &response));
    x.model.assign(response.samples().begin(), response.samples().end());
    // best_job's macro in calibrated.json: the best job's own, when its curve is one of these.
    if (x.model_job_id == c.best_job_id() && response.job().has_macro()) {
      macro = response.job().macro();
      have_macro = true;
    }
  }
  const auto written = write_campaign_report(o.out, c, experiments, have_macro ? &macro : nullptr, o.force);
  for (const fs::path& p : written) std::printf("wrote %s\n", p.c_str());
  std::printf("campaign %lld: %s%s\n", static_cast<long long>(c.id()), dem::wire::state_name(c.state()),
              c.best_job_id() ? "" : " (no best job yet: curves.csv and curves.svg hold the experiment only)");
  std::fflush(stdout);
  return 0;
}

}  // namespace demctl
