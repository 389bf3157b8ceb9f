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
  bool format = true;  ///< --format given: print or write the samples/result.json
  bool csv = false;  ///< else json
  std::optional<std::filesystem::path> out;
  std::optional<std::filesystem::path> snapshots;  ///< --snapshots DIR: the job's VTK snapshots there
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
struct SweepListOptions {
  bool json = false;
};

// `demctl plot` (plot_command.hpp).
struct PlotSource {
  std::int64_t job_id = 0;    ///< a job on the server, or 0 ...
  std::filesystem::path dir;  ///< ... a `demctl run triaxial --out` folder
  std::string text;           ///< the argument as given
};
struct PlotOptions {
  std::vector<PlotSource> sources;
  std::filesystem::path out;
  bool png = false;  ///< else svg (from the extension of --out)
  bool force = false;
  int width = 1100, height = 450;  ///< --size [px]
  std::filesystem::path rsvg;      ///< rsvg-convert (png only)
};

// Experiments and calibration campaigns (issue 7; experiment_command.hpp, campaign_command.hpp).
struct ExperimentImportOptions {
  std::string file;                 ///< the CSV file, for messages
  dem::v1::Experiment experiment;   ///< name, sigma3, rd, points, source: parsed and validated
  bool json = false;                ///< --format json: the stored experiment as `experiment show` (without points)
};
struct ExperimentListOptions {
  bool json = false;
};
struct ExperimentShowOptions {
  std::string name;
  bool json = false;
};
struct CalibrateOptions {
  dem::v1::CampaignSpec spec;  ///< experiment, base (rd, sigma3 0: the server's), settings (all filled)
};
struct CampaignListOptions {
  bool json = false;
};
struct CampaignShowOptions {
  std::int64_t id = 0;
  bool json = false;
};
struct CampaignCancelOptions {
  std::int64_t id = 0;
};
struct CampaignReportOptions {
  std::int64_t id = 0;
  std::filesystem::path out;
  bool force = false;
};
struct PredictOptions {
  std::int64_t campaign = 0;
  double rd_percent = 0.0;
  std::vector<double> sigma3_kpa;     ///< one job each, in the order given
  double final_strain_percent = 20.0;
  std::string name;                   ///< sweep name, default predict-<id>-<UTC yyyymmdd-hhmmss>
  bool watch = false;                 ///< then follow each job in turn (summaries on stderr)
};

using ServiceAction = std::variant<SubmitOptions, WatchOptions, JobsOptions, ShowOptions, CancelOptions,
                                   ResultsOptions, SweepOptions, SweepShowOptions, ExperimentImportOptions,
                                   ExperimentListOptions, ExperimentShowOptions, CalibrateOptions,
                                   CampaignListOptions, CampaignShowOptions, CampaignCancelOptions,
                                   CampaignReportOptions, PredictOptions, SweepListOptions, PlotOptions>;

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

  /// "submit, watch, jobs, show, cancel, results, sweep, plot, experiment, calibrate, campaign, predict"
  static const char* names();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// sweep-<UTC yyyymmdd-hhmmss> of now.
std::string default_sweep_name();
/// <prefix><UTC yyyymmdd-hhmmss> of now.
std::string utc_stamp_name(const std::string& prefix);

}  // namespace demctl
