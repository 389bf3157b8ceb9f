#pragma once
// Runs a parsed service command: connects, dispatches, and turns errors into one line on stderr
// ("demctl: ...") and the exit code (service_client.hpp).
#include "service_options.hpp"

namespace demctl {

int run_service_command(const ServiceCommand& command);

}  // namespace demctl
