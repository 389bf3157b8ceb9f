#pragma once
// `demctl jobs [--state S] [--kind K] [--sweep NAME] [--format table|json]`: every job matching the
// filters (ListJobs, page by page), as a table for people or JSON for scripts (listing.hpp).
#include <CLI/CLI.hpp>

#include "command.hpp"

namespace demctl {

Command add_jobs_command(CLI::App& app);

}  // namespace demctl
