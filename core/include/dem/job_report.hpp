#pragma once
// The record of a finished job, the same whether it ran in `demctl run` or in a worker:
// result.json (inputs, results, seed, version, sign convention, the unit of every field) and, for a
// triaxial job, samples.csv.
//
// Units in result.json: a dimensional field carries its unit in its key (_kPa, _MPa, _deg, _percent,
// _s, _kg_per_m3, _m3, _per_step, _per_s, _rad, _Pa); the "units" object lists every numeric field
// (path -> unit; "1" dimensionless, "count" a count, "integer" the seed). The names E0 [Pa]
// and rd [%] are kept as they are and listed there.
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "dem/job.hpp"

namespace dem {

inline constexpr const char* kSignConvention = "stresses compression positive; εv positive for dilation";

/// Who ran the job, for the record.
struct RunRecord {
  std::string program = "demctl";             ///< "demctl" | "dem-worker"
  std::string command;                        ///< "run triaxial", "job 12", ...
  std::vector<std::string> command_line;      ///< as typed, when there is one
};

/// Every input of the job, in the paper's units (kPa, MPa, deg, %).
nlohmann::json job_inputs_json(const JobSpec& spec);

/// result.json of a finished job.
nlohmann::json job_result_json(const JobSpec& spec, const JobOutcome& outcome, const RunRecord& record);

/// Column names of samples.csv, in order.
const std::vector<std::string>& sample_columns();
/// samples.csv: a header row, then one row per sample, every value with 17 significant digits (so
/// that the file is the same, byte for byte, for the same samples).
std::string samples_csv(const std::vector<TriaxialSample>& samples);

/// Unit of a field from its key ("sigma0_kPa" -> "kPa", "porosity" -> "1", "steps" -> "count").
std::string unit_of_key(const std::string& key);
/// Sets j["units"] to {path: unit} for every numeric leaf of j (arrays as "name[].field").
void add_units(nlohmann::json& j);

}  // namespace dem
