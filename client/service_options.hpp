#pragma once
// Command lines of the service commands (submit, watch, jobs, show, cancel, results, sweep): their
// CLI11 registration and validation into one ServiceCommand. Bad input is a UsageError (one line,
// exit 2) before anything is sent.
#include <CLI/CLI.hpp>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <variant>
#include <vector>

#include "dem/v1/dem.pb.h"
#include "job_flags.hpp"
#include "server_address.hpp"

namespace demctl {

struct SubmitOptions {
  JobOptions job;
  std::string sweep;  ///< --sweep NAME, or empty
  bool watch = false;
};
struct WatchOptions {
  std::int64_t id = 0;
  std::int64_t after_seq = 0;
  bool json = false;  ///< --format json: one JSON object per event and line on stdout
};
struct JobsOptions {
  dem::v1::JobState state = dem::v1::JOB_STATE_UNSPECIFIED;
  dem::v1::JobKind kind = dem::v1::JOB_KIND_UNSPECIFIED;
  std::string sweep;
  bool json = false;
};
struct ShowOptions {
  std::int64_t id = 0;
  bool json = false;
};
struct CancelOptions {
  std::int64_t id = 0;
};
struct ResultsOptions {
  std::int64_t id = 0;
  bool csv = false;  ///< else json
  std::optional<std::filesystem::path> out;
};
struct SweepOptions {
  dem::JobKind kind = dem::JobKind::Triaxial;
  std::vector<JobOptions> jobs;  ///< every combination, validated
  std::string name;              ///< --name, or sweep-<UTC yyyymmdd-hhmmss>
};
struct SweepShowOptions {
  std::string name;
  bool json = false;
};

using ServiceAction = std::variant<SubmitOptions, WatchOptions, JobsOptions, ShowOptions, CancelOptions,
                                   ResultsOptions, SweepOptions, SweepShowOptions>;

struct ServiceCommand {
  std::string server;  ///< HOST:PORT
  ChannelSecurity security;  ///< token and TLS (--token-file / $DEMCTL_TOKEN, --tls-ca, --tls-cert, --tls-key)
  ServiceAction action;
};

/// The service subcommands registered on demctl's CLI11 app.
class ServiceCommands {
 public:
  explicit ServiceCommands(CLI::App& app);
  ~ServiceCommands();
  ServiceCommands(const ServiceCommands&) = delete;
  ServiceCommands& operator=(const ServiceCommands&) = delete;

  /// After parsing: was one of them on the command line?
  bool parsed() const;
  /// After parsing: the validated command. `env_server` is $DEMCTL_SERVER. Throws UsageError.
  ServiceCommand command(const char* env_server) const;

  /// "submit, watch, jobs, show, cancel, results, sweep"
  static const char* names();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// sweep-<UTC yyyymmdd-hhmmss> of now.
std::string default_sweep_name();

}  // namespace demctl
