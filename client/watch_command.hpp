#pragma once
// `demctl watch ID [--after-seq N] [--format text|json]`, also used by `submit --watch`: follows a
// job (WatchJob) until it ends. A dropped stream is re-attached with the last seq seen, with
// backoff, so no sample is missed or shown twice; after kReconnectFor without a stream: exit 3.
//
// text: the live progress line on stderr (ProgressLine: stage, eps1, q, eps_v, state), then one
// line "job ID succeeded (N samples)" on `summary`. json: one JSON object per event and line on stdout
// ({"event": "job"|"sample"|"progress", ...}), flushed as it comes.
// Exit 0 when the job succeeded; 1 when it failed or was cancelled (the error on stderr).
#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdint>
#include <cstdio>

#include "command.hpp"
#include "service_client.hpp"

namespace demctl {

inline constexpr std::chrono::seconds kReconnectFor{60};

struct WatchOptions {
  std::int64_t id = 0;
  std::int64_t after_seq = 0;
  bool json = false;  ///< --format json: one JSON object per event and line on stdout
};

Command add_watch_command(CLI::App& app);

int watch_command(ServiceClient& client, const WatchOptions& o, std::FILE* summary = stdout);

}  // namespace demctl
