#pragma once
// Command line of `demctl`: parsing (CLI11) and validation of the `run` flags, given in the paper's
// units (MPa, kPa, deg, %), converted to SI (dem::Material, dem::SampleSpec, dem::RefdParams).
//
// Every flag is read as text and converted here, so that a bad value gives ONE line naming the flag,
// the value and the allowed range ("--rd = 120: allowed 0..100 (%)"), before any computation and
// before anything is written.
#include <cstdint>
#include <filesystem>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "dem/material.hpp"
#include "dem/sample_preparation.hpp"

namespace demctl {

/// A bad command line. what() is one line without the "demctl: " prefix.
class UsageError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

enum class Command { PorosityBounds, Sample };
const char* command_name(Command c);  ///< "porosity-bounds" | "sample"

/// Validated inputs of `demctl run ...`, in the paper's units as given on the command line.
struct RunOptions {
  Command command = Command::PorosityBounds;

  // Material and sample (defaults: the paper's calibrated Ticino 3R model).
  std::string model = "3R";     ///< 1R..4R
  int spheres_per_element = 3;  ///< from model
  double ang = 1.3;             ///< angularity d/(2R), eq. 7 [-]
  double ec_mpa = 800.0;        ///< E_c [MPa]
  double alpha = 0.1;           ///< k_s/k_n [-]
  double phi_deg = 19.0;        ///< phi_mu [deg]
  double density = 2650.0;      ///< rho [kg/m^3]
  double damping = 0.2;         ///< Cundall local damping [-]
  int elements = 8000;
  double rmax_rmin = 2.0;                              ///< R_max/R_min [-]
  double sigma0_kpa = 1.0;                             ///< REFD stress sigma_0 [kPa]
  double growth_rate = dem::RefdParams{}.growth_rate;  ///< relative radius growth per step [-]
  std::uint64_t seed = 1;
  int threads = 1;

  // `run sample` only.
  double rd_percent = 0.0;      ///< target relative density [%]
  double sigma3_kpa = 0.0;      ///< isotropic confining stress sigma_3 [kPa]
  std::optional<double> n_min;  ///< given porosity bounds (both or neither)
  std::optional<double> n_max;

  std::filesystem::path out;  ///< result folder
  bool force = false;         ///< replace an existing result.json

  std::vector<std::string> argv;  ///< the command line, recorded with the results

  // Conversions to the core's SI inputs.
  dem::Material material() const;
  dem::SampleSpec sample_spec() const;
  dem::RefdParams refd_params() const;
  double sigma3_pa() const { return sigma3_kpa * 1e3; }
};

/// Outcome of parsing: either options to run, or an exit (help, version, usage error) with the text
/// to print on stdout / stderr.
struct ParseResult {
  std::optional<RunOptions> run;
  int exit_code = 0;
  std::string out_text;  ///< for stdout (help, version)
  std::string err_text;  ///< for stderr: one line "demctl: ...\n" on a usage error
};

/// Parses and validates argv. Never throws for bad user input; never touches the file system
/// except to look at --out (exists? a directory? holds result.json?).
ParseResult parse_command_line(int argc, const char* const* argv);

/// Number of OpenMP threads used when --threads is not given (hardware concurrency, at least 1).
int default_threads();

}  // namespace demctl
