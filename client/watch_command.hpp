#pragma once
// `demctl watch ID [--after-seq N] [--format text|json]`, also used by `submit --watch`: follows a
// job (WatchJob) until it ends. A dropped stream is re-attached with the last seq seen, with
// backoff, so no sample is missed or shown twice; after kReconnectFor without a stream: exit 3.
//
// text: the live progress line on stderr (ProgressLine: stage, eps1, q, eps_v, state), then one
// line "job ID succeeded (N samples)" on `summary`. json: one JSON object per event and line on stdout
// ({"event": "job"|"sample"|"progress", ...}), flushed as it comes.
// Exit 0 when the job succeeded; 1 when it failed or was cancelled (the error on stderr).
#include <chrono>
#include <cstdio>

#include "service_client.hpp"
#include "service_options.hpp"

namespace demctl {

inline constexpr std::chrono::seconds kReconnectFor{60};

int watch_command(ServiceClient& client, const WatchOptions& o, std::FILE* summary = stdout);

}  // namespace demctl
