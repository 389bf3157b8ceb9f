#pragma once
// `demctl cancel ID`: a waiting or queued job is cancelled at once; a running one when its worker
// next reports (then `watch` exits 1). An ended job: exit 1 with the server's reason.
#include "service_client.hpp"
#include "service_options.hpp"

namespace demctl {

int cancel_command(ServiceClient& client, const CancelOptions& o);

}  // namespace demctl
