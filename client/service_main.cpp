#include "service_main.hpp"

#include <cstdio>
#include <exception>
#include <optional>

#include "campaign_command.hpp"
#include "campaign_report.hpp"
#include "cancel_command.hpp"
#include "experiment_command.hpp"
#include "listing.hpp"
#include "plot_command.hpp"
#include "results_command.hpp"
#include "submit_command.hpp"
#include "watch_command.hpp"

namespace demctl {

namespace {

template <class... F>
struct Overloaded : F... {
  using F::operator()...;
};

}  // namespace

int run_service_command(const ServiceCommand& command) {
  try {
    if (const PlotOptions* plot = std::get_if<PlotOptions>(&command.action)) {
      // Run folders need no server: connect on the first job id only.
      std::optional<ServiceClient> lazy;
      return plot_command(
          [&]() -> ServiceClient& {
            if (!lazy) lazy.emplace(command.server, command.security);
            return *lazy;
          },
          *plot);
    }
    ServiceClient client(command.server, command.security);
    return std::visit(Overloaded{
                          [&](const SubmitOptions& o) { return submit_command(client, o); },
                          [&](const WatchOptions& o) { return watch_command(client, o); },
                          [&](const JobsOptions& o) { return jobs_command(client, o); },
                          [&](const ShowOptions& o) { return show_command(client, o); },
                          [&](const CancelOptions& o) { return cancel_command(client, o); },
                          [&](const ResultsOptions& o) { return results_command(client, o); },
                          [&](const SweepOptions& o) { return sweep_command(client, o); },
                          [&](const SweepShowOptions& o) { return sweep_show_command(client, o); },
                          [&](const SweepListOptions& o) { return sweep_list_command(client, o); },
                          [&](const PlotOptions&) { return kExitUsage; },  // handled above
                          [&](const ExperimentImportOptions& o) { return experiment_import_command(client, o); },
                          [&](const ExperimentListOptions& o) { return experiment_list_command(client, o); },
                          [&](const ExperimentShowOptions& o) { return experiment_show_command(client, o); },
                          [&](const CalibrateOptions& o) { return calibrate_command(client, o); },
                          [&](const CampaignListOptions& o) { return campaign_list_command(client, o); },
                          [&](const CampaignShowOptions& o) { return campaign_show_command(client, o); },
                          [&](const CampaignCancelOptions& o) { return campaign_cancel_command(client, o); },
                          [&](const CampaignReportOptions& o) { return campaign_report_command(client, o); },
                          [&](const PredictOptions& o) { return predict_command(client, o); },
                      },
                      command.action);
  } catch (const ServiceError& e) {
    std::fflush(stdout);
    std::fprintf(stderr, "demctl: %s\n", e.what());
    return e.exit_code();
  } catch (const UsageError& e) {  // e.g. the report folder changed after the flags were checked
    std::fflush(stdout);
    std::fprintf(stderr, "demctl: %s\n", e.what());
    return kExitUsage;
  } catch (const std::exception& e) {
    std::fflush(stdout);
    std::fprintf(stderr, "demctl: %s\n", e.what());
    return kExitFailed;
  }
}

}  // namespace demctl
