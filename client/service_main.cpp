#include "service_main.hpp"

#include <cstdio>
#include <exception>

#include "cancel_command.hpp"
#include "listing.hpp"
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
                      },
                      command.action);
  } catch (const ServiceError& e) {
    std::fflush(stdout);
    std::fprintf(stderr, "demctl: %s\n", e.what());
    return e.exit_code();
  } catch (const std::exception& e) {
    std::fflush(stdout);
    std::fprintf(stderr, "demctl: %s\n", e.what());
    return kExitFailed;
  }
}

}  // namespace demctl
