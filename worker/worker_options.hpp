#pragma once
// Command line of dem-worker. Parsing never throws for bad input: a usage error is one line naming
// the flag, the value and the allowed range (exit status 2).
#include <optional>
#include <string>

#include "channel.hpp"
#include "cli_parse.hpp"

namespace dem::worker {

inline constexpr const char* kDefaultServer = "127.0.0.1:50051";
inline constexpr int kMaxThreads = 1024;
inline constexpr int kMaxLeaseWaitMs = 30000;  // LeaseRequest.wait_ms: at most 30000
inline constexpr long kMaxJobs = 1'000'000'000;
inline constexpr std::size_t kMaxNameLength = 256;
inline constexpr long kMaxCheckpointIntervalS = 86400;

/// The credentials of the channel to dem-server (see README, Security).
using ChannelSecurity = dem::wire::ChannelSecurity;

struct WorkerOptions {
  std::string server = kDefaultServer;  ///< gRPC target HOST:PORT (or unix:PATH, dns:///HOST:PORT)
  int threads = 1;                      ///< OpenMP threads per job
  std::string name;                     ///< unique per process: "<hostname>:<pid>" by default
  int lease_wait_ms = 10000;            ///< long poll of Lease
  long max_jobs = 0;                    ///< exit after this many jobs; 0: run forever
  ChannelSecurity security;             ///< --token-file (else $DEM_WORKER_TOKEN), --tls-ca, --tls-cert, --tls-key
  long checkpoint_interval_s = 60;      ///< seconds between checkpoints of a running job; 0: none
};

/// The options, or an exit (help, version, a usage error "dem-worker: ...") with its text.
struct OptionsResult : dem::cli::EarlyExit {
  std::optional<WorkerOptions> options;
};

/// "<hostname>:<pid>".
std::string default_worker_name();
/// Threads of the machine (at least 1, at most kMaxThreads).
int default_threads();

/// Parses argv. `env_server` is $DEM_SERVER (nullptr or empty: unset), the default of --server;
/// `env_token` is $DEM_WORKER_TOKEN, the token when --token-file is not given. The token is taken
/// from a file or the environment only: a command line is visible to every user in ps. Files named
/// by --token-file, --tls-* are read here (a missing one is a usage error); no message shows a token.
OptionsResult parse_worker_options(int argc, const char* const* argv, const char* env_server,
                                   const char* env_token = nullptr);

/// Why `target` is not a usable --server value, or empty when it is.
std::string check_server_target(const std::string& target);

}  // namespace dem::worker
