#pragma once
// The flags of a job (material, sample, REFD, triaxial), in the paper's units (MPa, kPa, deg, %),
// shared by `demctl run`, `demctl submit` and `demctl sweep`: registration on a CLI11 command, and
// validation into a dem::JobSpec (SI).
//
// Every flag is read as text and converted here, so that a bad value gives ONE line naming the flag,
// the value and the allowed range ("--rd = 120: allowed 0..100 (%)"), before any computation and
// before anything is written. A sweep gives each flag as a list and validates every combination with
// the same function.
#include <CLI/CLI.hpp>
#include <cstdint>
#include <map>
#include <optional>
#include <set>
#include <stdexcept>
#include <string>

#include "dem/job.hpp"
#include "dem/text.hpp"

namespace demctl {

/// A bad command line. what() is one line without the "demctl: " prefix.
class UsageError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Validated job inputs, in the paper's units as given, and the SI spec they make.
struct JobOptions {
  dem::JobKind kind = dem::JobKind::PorosityBounds;
  std::string model = "3R";  ///< 1R..4R
  double rd_percent = 0.0;   ///< target RD [%]
  double sigma3_kpa = 0.0;   ///< [kPa]
  std::optional<double> n_min, n_max;
  std::string packing_path;  ///< --packing FILE (triaxial)
  dem::JobSpec spec;         ///< everything in SI, validated by dem::JobSpec::validate
};

/// The flag texts of one command line: name -> text (defaults filled in) and which were given.
struct FlagTexts {
  std::map<std::string, std::string> text;
  std::set<std::string> given;
};

/// The flags of a job of `kind` registered on a CLI11 command; values are read as text.
class JobFlagSet {
 public:
  /// `with_threads`: register --threads (run); submitted jobs run with their worker's --threads.
  JobFlagSet(CLI::App* app, dem::JobKind kind, bool with_threads = true);
  JobFlagSet(const JobFlagSet&) = delete;
  JobFlagSet& operator=(const JobFlagSet&) = delete;
  dem::JobKind kind() const { return kind_; }
  /// After parsing: the texts and which flags were given.
  FlagTexts texts() const;
  /// Names of the registered flags.
  std::set<std::string> names() const;

 private:
  struct Flag {
    std::string text;
    CLI::Option* opt = nullptr;
  };
  void add(CLI::App* app, const std::string& name, const std::string& default_text, const std::string& help);
  dem::JobKind kind_;
  std::map<std::string, Flag> flags_;
};

/// Converts every flag to SI and has core check the spec (JobSpec::validate: the ranges live there);
/// throws UsageError with one line naming the flag, the value and the allowed range in the flag's
/// unit. Reads the --packing file. `where` names the command in messages
/// ("run triaxial").
/// What the flags make: a job, or a calibration campaign's base job, whose rd and sigma3 (and the
/// final strain, unless --final-strain is given) the server takes from the experiment: they are then
/// neither required nor read, and core checks the rest (JobSpec::validate_campaign_base).
enum class FlagsMake { Job, CampaignBase };

JobOptions validate_job_flags(dem::JobKind kind, const FlagTexts& flags, const std::string& where,
                              FlagsMake make = FlagsMake::Job);

/// Threads used when --threads is not given: the CPUs this process may use (dem::available_cpus).
int default_threads();

/// The one-line message of a rejected flag: "FLAG = VALUE: allowed RANGE".
std::string bad_flag(const std::string& flag, const std::string& value, const std::string& allowed);

using dem::one_line;  // dem/text.hpp

}  // namespace demctl
