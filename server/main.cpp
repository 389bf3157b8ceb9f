// dem-server: the JobService and WorkerService over a durable SQLite queue.
//   dem-server --listen 127.0.0.1:50051 --db ./demservice.db [--lease-timeout-ms 30000]
// Port 0 picks a free port; the line "dem-server listening on HOST:PORT" on stdout says which.
// SIGTERM / SIGINT: open streams are ended, the database is closed, exit status 0.
#include <grpcpp/grpcpp.h>
#include <pthread.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <exception>
#include <iostream>
#include <memory>
#include <string>

#include "job_service.hpp"
#include "sample_hub.hpp"
#include "store.hpp"
#include "worker_service.hpp"

namespace {

int serve(const std::string& listen, const std::string& db_path, std::int64_t lease_timeout_ms) {
  using namespace dem::server;

  // Signals are taken by sigwait() below; every thread started from here inherits the mask.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  if (pthread_sigmask(SIG_BLOCK, &signals, nullptr) != 0) throw std::runtime_error("pthread_sigmask failed");

  SampleHub hub;
  StoreOptions options;
  options.lease_timeout_ms = lease_timeout_ms;
  options.on_change = [&hub](const Change& change) {
    hub.notify(change.jobs);
    if (change.queued) hub.notify_queue();
  };
  Store store(db_path, options);
  std::cerr << "dem-server: database " << db_path << " (schema version " << store.schema_version() << ", "
            << store.job_count() << " jobs)" << std::endl;

  JobService job_service(store, hub);
  WorkerService worker_service(store, hub);
  grpc::ServerBuilder builder;
  int port = 0;
  // gRPC sets SO_REUSEPORT by default: two servers would then share a port (and split the calls).
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  builder.AddListeningPort(listen, grpc::InsecureServerCredentials(), &port);
  builder.RegisterService(&job_service);
  builder.RegisterService(&worker_service);
  // Specs may carry a packing (up to 256 MiB, see JobSpec::validate).
  builder.SetMaxReceiveMessageSize(320 << 20);
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  if (!server || port == 0) throw std::runtime_error("cannot listen on " + listen);
  // Expire leases a few times per timeout, at most once a second.
  LeaseReaper reaper(store, std::chrono::milliseconds(std::clamp<std::int64_t>(lease_timeout_ms / 4, 10, 1000)));

  const std::string host = listen.substr(0, listen.rfind(':'));
  std::printf("dem-server listening on %s:%d\n", host.c_str(), port);
  std::fflush(stdout);

  int sig = 0;
  while (sigwait(&signals, &sig) != 0) {
  }
  std::cerr << "dem-server: " << (sig == SIGTERM ? "SIGTERM" : "SIGINT") << ", shutting down" << std::endl;
  hub.shutdown();  // watchers and long polls return now
  server->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(2));
  server->Wait();
  reaper.stop();
  std::cerr << "dem-server: stopped" << std::endl;
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"dem-server: DEM triaxial simulation service (JobService, WorkerService, SQLite queue)"};
  std::string listen = "127.0.0.1:50051";
  std::string db = "./demservice.db";
  std::int64_t lease_timeout_ms = 30000;
  app.add_option("--listen", listen, "HOST:PORT to listen on (port 0: any free port)")->capture_default_str();
  app.add_option("--db", db, "SQLite database file (created if missing)")->capture_default_str();
  app.add_option("--lease-timeout-ms", lease_timeout_ms, "a worker that does not report for this long loses its job")
      ->capture_default_str()
      ->check(CLI::Range(static_cast<std::int64_t>(1), static_cast<std::int64_t>(24LL * 3600 * 1000)));
  CLI11_PARSE(app, argc, argv);
  try {
    return serve(listen, db, lease_timeout_ms);
  } catch (const std::exception& e) {
    std::cerr << "dem-server: " << e.what() << std::endl;
    return 1;
  }
}
