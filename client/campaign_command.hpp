#pragma once
// `demctl campaign list|show ID|cancel ID|report ID --out DIR`: the calibration campaigns on the
// server (started by `demctl calibrate`, calibrate_command.hpp), shown as campaign_listing.hpp does;
// `report` writes the campaign's record into a folder (campaign_report.hpp).
#include <CLI/CLI.hpp>

#include "command.hpp"

namespace demctl {

Command add_campaign_command(CLI::App& app);

}  // namespace demctl
