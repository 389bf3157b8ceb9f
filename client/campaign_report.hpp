#pragma once
// `demctl campaign report ID --out DIR [--force]` (issue 7; its flags in campaign_command.cpp): the
// record of a calibration campaign, written into DIR:
//  - calibrated.json: the calibrated parameters (SI and the paper's units), the campaign's state and
//    message, the experiment (name, sigma3, RD), the targets, every step's outcome, the best job's id
//    and macro parameters;
//  - history.csv: one row per candidate; the header names every column with its unit;
//  - curves.csv: ONE file with both curves, the experiment's and the best job's (model), after
//    '#' comment lines saying what they are: columns source,eps1,q_kPa,eps_v with source
//    "experiment" or "model", eps1 and eps_v as fractions (eps_v positive for dilation), q in kPa;
//  - curves.svg: two panels, q [kPa] - eps1 [%] and eps_v [%] (dilation positive) - eps1 [%],
//    experiment and model overlaid (svg_plot.hpp).
// Existing files are replaced only with --force; every file is first written to a temporary file
// in DIR, and only once all are written are they renamed into place (nothing partial is left).
#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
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

nlohmann::json calibrated_json(const dem::v1::Campaign& c, const dem::v1::Experiment& e,
                               const dem::v1::MacroParameters* best_macro);
std::string history_csv(const dem::v1::Campaign& c);
std::string curves_csv(const dem::v1::Campaign& c, const dem::v1::Experiment& e,
                       const std::vector<dem::v1::Sample>& model);
std::string curves_svg(const dem::v1::Experiment& e, const std::vector<dem::v1::Sample>& model,
                       const std::string& model_label);

/// Writes the four files into `dir` (created if missing); `model` is the best job's samples (empty:
/// none yet), `best_macro` its macro parameters (null: taken from the campaign's candidate, if any).
/// Returns the paths written. Throws UsageError (see check_report_dir) or std::runtime_error.
std::vector<std::filesystem::path> write_campaign_report(const std::filesystem::path& dir, const dem::v1::Campaign& c,
                                                         const dem::v1::Experiment& e,
                                                         const std::vector<dem::v1::Sample>& model,
                                                         const dem::v1::MacroParameters* best_macro, bool force);

/// GetCampaign, GetExperiment, GetResults of the best job, then write_campaign_report.
int campaign_report_command(ServiceClient& client, const CampaignReportOptions& o);

}  // namespace demctl
