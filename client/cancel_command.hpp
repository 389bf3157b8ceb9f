#pragma once
// `demctl cancel ID`: a waiting or queued job is cancelled at once; a running one when its worker
// next reports (then `watch` exits 1). An ended job: exit 1 with the server's reason.
#include <CLI/CLI.hpp>

#include "command.hpp"

namespace demctl {

Command add_cancel_command(CLI::App& app);

}  // namespace demctl
