// dem-worker: leases DEM jobs from a dem-server, runs them on core/ and streams samples back.
#include <cstdio>
#include <cstdlib>
#include <exception>

#include "lease_loop.hpp"
#include "log.hpp"
#include "stop.hpp"
#include "worker_options.hpp"

int main(int argc, char** argv) {
  using namespace dem::worker;
  const OptionsResult parsed = parse_worker_options(argc, argv, std::getenv("DEM_SERVER"), std::getenv("DEM_WORKER_TOKEN"));
  if (!parsed.out_text.empty()) std::fputs(parsed.out_text.c_str(), stdout);
  if (!parsed.err_text.empty()) std::fputs(parsed.err_text.c_str(), stderr);
  if (!parsed.options) return parsed.exit_code;

  try {
    StopSource stop;
    // Before any other thread (gRPC's, OpenMP's): they all inherit the blocked SIGINT/SIGTERM.
    SignalWatcher signals(stop);
    auto stub = dem::v1::WorkerService::NewStub(make_channel(parsed.options->server, parsed.options->security));
    LeaseLoop loop(std::move(stub), *parsed.options, stop);
    return loop.run();
  } catch (const std::exception& e) {
    log_line(std::string("fatal: ") + e.what());
    return 1;
  }
}
