#pragma once
// `demctl show ID [--format table|json]`: one job (GetJob), "key: value" lines for people or JSON for
// scripts (listing.hpp).
#include <CLI/CLI.hpp>

#include "command.hpp"

namespace demctl {

Command add_show_command(CLI::App& app);

}  // namespace demctl
