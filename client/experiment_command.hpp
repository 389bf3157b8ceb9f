#pragma once
// `demctl experiment import FILE.csv ...`, `demctl experiment list`, `demctl experiment show NAME`:
// laboratory triaxial tests on the server, the targets of calibration campaigns (issue 7).
// The CSV format is dem/experiment_csv.hpp's; the flags override what its header says.
#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>

#include "command.hpp"
#include "dem/experiment_csv.hpp"
#include "dem/v1/dem.pb.h"

namespace demctl {

Command add_experiment_command(CLI::App& app);

/// The Experiment to import from CSV `text` of `file` (name: its stem when `name` is empty; sigma3
/// kPa -> Pa, rd % -> fraction, points in SI, source: the file name). Throws UsageError: a parse error
/// as "FILE: <the parser's message>", a bad name / sigma3 / rd naming the flag.
dem::v1::Experiment experiment_from_csv(const std::string& file, std::string_view text, const std::string& name,
                                        double sigma3_kpa, double rd_percent, const dem::ExperimentCsvOptions& options);

/// For scripts: name, source, sigma3_kPa, rd_percent, points, eps1 range [%], macro (E0_MPa, nu0,
/// phi_peak_deg, phi_c_deg, psi_deg), create_time_ms, owner; with `curve`, also the points
/// (eps1 and eps_v as fractions, dilation positive, q_kPa).
nlohmann::json experiment_json(const dem::v1::Experiment& e, bool curve);
/// "key: value" lines of one experiment.
std::string experiment_details(const dem::v1::Experiment& e);
/// One row per experiment: NAME SIGMA3 RD POINTS E0 nu0 phi_peak phi_c psi SOURCE.
std::string experiments_table(const google::protobuf::RepeatedPtrField<dem::v1::Experiment>& list);

}  // namespace demctl
