#pragma once
// Command line of demctl: `demctl run porosity-bounds|sample|triaxial` (the job flags, job_flags.hpp,
// plus the result folder) and the service commands (service_options.hpp). Parsing never throws for bad user input and touches the file system only to look at
// --out (exists? a folder? holds result.json?) and to read --packing.
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "job_flags.hpp"
#include "service_options.hpp"

namespace demctl {

/// Validated inputs of `demctl run ...`.
struct RunOptions {
  JobOptions job;
  std::filesystem::path out;      ///< result folder
  bool force = false;             ///< replace an existing result.json
  std::vector<std::string> argv;  ///< the command line, recorded with the results
};

/// Outcome of parsing: options to run, a service command, or an exit (help, version, usage error) with the text
/// to print on stdout / stderr.
struct ParseResult {
  std::optional<RunOptions> run;
  std::optional<ServiceCommand> service;
  int exit_code = 0;
  std::string out_text;  ///< for stdout (help, version)
  std::string err_text;  ///< for stderr: one line "demctl: ...\n" on a usage error
};

/// Parses and validates argv.
ParseResult parse_command_line(int argc, const char* const* argv);

}  // namespace demctl
