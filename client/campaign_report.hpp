#pragma once
// `demctl campaign report ID --out DIR [--force]` (issue 7; its flags in campaign_command.cpp): the
// record of a calibration campaign, written into DIR:
//  - calibrated.json: the calibrated parameters (SI and the paper's units), the campaign's state and
//    message, the experiment (name, sigma3, RD), the targets, every step's outcome, the best job's id
//    and macro parameters; `experiments`: every experiment (the first is `experiment` and `targets`),
//    each with its conditions (final strain included), its targets and the calibrated candidate there
//    (the mean and sd over its replicates at it, their jobs, the job whose curve is drawn);
//  - history.csv: one row per candidate per experiment (one experiment: per candidate), the
//    candidate's columns repeated and job, state, macro, replicates and early-stop bound those at the
//    row's experiment (column `experiment`); the header names every column with its unit;
//  - curves.csv: ONE file with every curve, each experiment's and the best candidate's job at it
//    (model), after '#' comment lines saying what they are (one per experiment): columns
//    source,eps1,q_kPa,eps_v,experiment with source "experiment" or "model", eps1 and eps_v as
//    fractions (eps_v positive for dilation), q in kPa, experiment its name;
//  - curves.svg: two panels, q [kPa] - eps1 [%] and eps_v [%] (dilation positive) - eps1 [%],
//    experiment and model overlaid (svg_plot.hpp); several experiments: a colour each.
// Existing files are replaced only with --force; every file is first written to a temporary file
// in DIR, and only once all are written are they renamed into place (nothing partial is left).
#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "dem/v1/dem.pb.h"
#include "service_client.hpp"

namespace demctl {

struct CampaignReportOptions {
  std::int64_t id = 0;
  std::filesystem::path out;
  bool force = false;
};

/// The names of the report's files, in the order they are written.
const std::vector<std::string>& report_file_names();

/// Throws UsageError ("--out = DIR: ...") when DIR is not a folder (it may not exist yet) or, without
/// `force`, already holds one of the report's files.
void check_report_dir(const std::filesystem::path& dir, bool force);

/// A candidate at one of the campaign's experiments, as the report shows it (candidate_at_experiments).
struct CandidateAt {
  std::string experiment;                 ///< its name
  dem::v1::JobState job_state = dem::v1::JOB_STATE_UNSPECIFIED;  ///< over its replicates there
  std::int64_t job_id = 0;                ///< its first replicate's job there
  std::vector<std::int64_t> replicate_jobs;
  int replicates = 0, replicates_succeeded = 0;
  bool has_macro = false;                 ///< a value there (succeeded and not stopped early)
  dem::v1::MacroParameters macro;         ///< the mean over the replicates that succeeded there
  bool has_sd = false;                    ///< two or more succeeded
  dem::v1::MacroParameters macro_sd;
  std::optional<double> early_stop_bound; ///< stopped early: the bound there [deg]
  /// The job whose curve represents it there: the first replicate that succeeded, else the first.
  std::int64_t model_job_id = 0;
};
/// Candidate `k` at each of the campaign's experiments, in order (one experiment: one entry, from
/// the candidate's own fields).
std::vector<CandidateAt> candidate_at_experiments(const dem::v1::Campaign& c, const dem::v1::CampaignCandidate& k);
/// The candidate whose job is the campaign's best job, or null.
const dem::v1::CampaignCandidate* best_candidate(const dem::v1::Campaign& c);

/// One experiment of the report: its record and the best candidate's job there with its samples
/// (0 and empty: none yet).
struct ReportExperiment {
  dem::v1::Experiment experiment;
  std::int64_t model_job_id = 0;
  std::vector<dem::v1::Sample> model;
};

/// `experiments`: the campaign's, in its order (spec.experiment first); at least one.
nlohmann::json calibrated_json(const dem::v1::Campaign& c, const std::vector<dem::v1::Experiment>& experiments,
                               const dem::v1::MacroParameters* best_macro);
std::string history_csv(const dem::v1::Campaign& c);
std::string curves_csv(const dem::v1::Campaign& c, const std::vector<ReportExperiment>& experiments);
/// `model`: the calibrated element model's name, for the legend ("3R").
std::string curves_svg(const std::vector<ReportExperiment>& experiments, const std::string& model);

/// Writes the four files into `dir` (created if missing); `best_macro` the best job's macro parameters
/// (null: taken from the campaign's candidate, if any). Returns the paths written. Throws UsageError
/// (see check_report_dir) or std::runtime_error.
std::vector<std::filesystem::path> write_campaign_report(const std::filesystem::path& dir, const dem::v1::Campaign& c,
                                                         const std::vector<ReportExperiment>& experiments,
                                                         const dem::v1::MacroParameters* best_macro, bool force);

/// GetCampaign, GetExperiment of each experiment, GetResults of the best candidate's job at each, then
/// write_campaign_report.
int campaign_report_command(ServiceClient& client, const CampaignReportOptions& o);

}  // namespace demctl
