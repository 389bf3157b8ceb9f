#pragma once
// `demctl results ID --format csv|json [--out FILE] [--snapshots DIR]`: csv = the samples as
// dem::samples_csv (the same bytes as `demctl run triaxial` writes in samples.csv); json = the
// result.json the worker made. Written atomically to FILE, else to stdout. --snapshots DIR: the job's
// VTK snapshots, as `demctl run --out` writes them. A job that has not succeeded: exit 1, naming its
// state.
#include <CLI/CLI.hpp>

#include "command.hpp"

namespace demctl {

Command add_results_command(CLI::App& app);

}  // namespace demctl
