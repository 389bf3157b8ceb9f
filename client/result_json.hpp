#pragma once
// DIR/result.json of `demctl run`: results, every input (in the paper's units, as given), the seed,
// the program version, the sign convention and the unit of every field.
//
// Units: a dimensional field carries its unit in its key (_kPa, _MPa, _deg, _percent, _s, _kg_per_m3,
// _m3, _per_step); the "units" object lists every numeric field (path -> unit; "1" dimensionless,
// "count" a count, "integer" the seed).
#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "dem/sample_preparation.hpp"
#include "run_options.hpp"

namespace demctl {

inline constexpr const char* kSignConvention = "stresses compression positive; εv positive for dilation";

/// Every input of the run (material, sample, REFD and isotropic parameters, seed, threads).
nlohmann::json inputs_json(const RunOptions& o);

/// result.json of `run porosity-bounds`.
nlohmann::json porosity_bounds_json(const RunOptions& o, const dem::PorosityBounds& b, double wall_time_s);

/// result.json of `run sample`. `bounds` came from the REFD run (path filled) or from --n-min/--n-max
/// (`bounds_from_flags`, path empty).
nlohmann::json sample_json(const RunOptions& o, const dem::PorosityBounds& bounds, bool bounds_from_flags,
                           const dem::SampleResult& prepared, const dem::IsotropicResult& iso, double wall_time_s);

/// Unit of a field from its key ("sigma0_kPa" -> "kPa", "porosity" -> "1", "steps" -> "count").
std::string unit_of_key(const std::string& key);
/// Sets j["units"] to {path: unit} for every numeric leaf of j (arrays as "name[].field").
void add_units(nlohmann::json& j);

/// Writes `text` to dir/name atomically: a temporary file in `dir`, flushed to disk, then renamed over
/// dir/name, so a crash leaves either no file or the whole file. Throws std::runtime_error.
void write_file_atomically(const std::filesystem::path& dir, const std::string& name, const std::string& text);

/// The settings compress_isotropically is called with (recorded as inputs).
struct IsotropicSettings {
  double tolerance = 0.01;
  double unbalanced_max = 1e-2;
  long max_steps = 20'000'000;
};

}  // namespace demctl
