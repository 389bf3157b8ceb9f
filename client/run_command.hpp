#pragma once
// `demctl run porosity-bounds|sample|triaxial`: runs a job in this process (no server), with the same
// code a worker runs (dem::run_job), and writes DIR/result.json (and DIR/samples.csv for a triaxial
// test, DIR/snapshots with --snapshots). The job flags are job_flags.hpp's, in the paper's units; see
// `demctl run triaxial --help`. Checking the flags touches the file system only to look at --out
// (exists? a folder? holds result.json?) and to read --packing.
#include <CLI/CLI.hpp>
#include <filesystem>
#include <string>
#include <vector>

#include "command.hpp"
#include "job_flags.hpp"

namespace demctl {

/// Validated inputs of `demctl run ...`.
struct RunOptions {
  JobOptions job;
  std::filesystem::path out;      ///< result folder
  bool force = false;             ///< replace an existing result.json
  std::vector<std::string> argv;  ///< the command line, recorded with the results
};

/// `argv`: the whole command line, recorded in result.json.
Command add_run_command(CLI::App& app, std::vector<std::string> argv);

}  // namespace demctl
