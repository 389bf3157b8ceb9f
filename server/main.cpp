// dem-server: the JobService and WorkerService over a durable SQLite queue.
//   dem-server --listen 127.0.0.1:50051 --db ./demservice.db [--lease-timeout-ms 30000]
//              [--tokens FILE] [--tls-cert FILE --tls-key FILE [--tls-client-ca FILE]]
//              [--max-message-bytes N] [--allow-unauthenticated]
//              [--max-elements N] [--max-sweep-jobs N] [--max-unfinished-per-token N]
//              [--http HOST:PORT]
// Port 0 picks a free port; the line "dem-server listening on HOST:PORT" on stdout says which.
// --http serves the dashboard, its JSON API and /metrics (http_dashboard.hpp) with the same tokens
// and TLS files; "dem-server dashboard on http://HOST:PORT/" on stdout says where.
// Without --tokens every call is allowed, so a non-loopback --listen then needs --allow-unauthenticated.
// SIGTERM / SIGINT: open streams are ended, the database is closed, exit status 0.
//   dem-server backup --db DB --to FILE: an online copy of DB (SQLite's backup API, one commit's
//   state, verified) into the new FILE, also while a dem-server runs on DB; exit 2 for a bad flag.
#include <grpcpp/grpcpp.h>
#include <pthread.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <exception>
#include <fstream>
#include <iostream>
#include <memory>
#include <optional>
#include <sstream>
#include <string>

#include "auth.hpp"
#include "campaign.hpp"
#include "decode_error.hpp"
#include "http_dashboard.hpp"
#include "job_service.hpp"
#include "listen_address.hpp"
#include "log_limiter.hpp"
#include "metrics.hpp"
#include "sample_hub.hpp"
#include "store.hpp"
#include "worker_rates.hpp"
#include "worker_service.hpp"

namespace {

struct ServerConfig {
  std::string listen = "127.0.0.1:50051";
  std::string db = "./demservice.db";
  std::int64_t lease_timeout_ms = 30000;
  std::string tokens;                   ///< token file; empty: open
  std::string tls_cert, tls_key;        ///< PEM files; empty: plaintext
  std::string tls_client_ca;            ///< PEM file; set: clients must present a certificate it signed
  std::int64_t max_message_bytes = 16ll << 20;
  bool allow_unauthenticated = false;
  dem::server::SubmissionLimits limits;
  int max_lease_expiries = 5;
  std::int64_t max_checkpoint_bytes = 1ll << 30;
  std::string http;  ///< dashboard HOST:PORT; empty: none
};

/// A refusal at start-up that is the operator's to fix (exit status 2).
struct ConfigError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

std::string read_file(const std::string& path, const std::string& flag) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw ConfigError(flag + " = " + path + ": cannot be read");
  std::ostringstream s;
  s << in.rdbuf();
  if (s.str().empty()) throw ConfigError(flag + " = " + path + ": empty");
  return s.str();
}

int serve(const ServerConfig& config) {
  using namespace dem::server;
  const std::string& listen = config.listen;
  const std::string& db_path = config.db;
  const std::int64_t lease_timeout_ms = config.lease_timeout_ms;

  // Refusals first, before the database is touched.
  const bool local = loopback_only(listen);
  if (auto refusal = open_listener_refusal("--listen", listen, !config.tokens.empty(), config.allow_unauthenticated))
    throw ConfigError(*refusal);
  std::optional<HttpAddress> http;
  if (!config.http.empty()) {
    try {
      http = parse_http_address(config.http);
    } catch (const std::invalid_argument& e) {
      throw ConfigError(e.what());
    }
    // The dashboard shows every job and campaign: the same rule as for the gRPC port.
    if (auto refusal =
            open_listener_refusal("--http", http->text(), !config.tokens.empty(), config.allow_unauthenticated))
      throw ConfigError(*refusal);
  }
  if (config.tls_cert.empty() != config.tls_key.empty())
    throw ConfigError("--tls-cert and --tls-key go together: allowed both or neither");
  if (!config.tls_client_ca.empty() && config.tls_cert.empty())
    throw ConfigError("--tls-client-ca needs --tls-cert and --tls-key (mutual TLS is TLS)");
  std::shared_ptr<grpc::ServerCredentials> credentials = grpc::InsecureServerCredentials();
  const bool tls = !config.tls_cert.empty();
  if (tls) {
    grpc::SslServerCredentialsOptions ssl(config.tls_client_ca.empty()
                                              ? GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE
                                              : GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY);
    if (!config.tls_client_ca.empty()) ssl.pem_root_certs = read_file(config.tls_client_ca, "--tls-client-ca");
    ssl.pem_key_cert_pairs.push_back(
        {read_file(config.tls_key, "--tls-key"), read_file(config.tls_cert, "--tls-cert")});
    credentials = grpc::SslServerCredentials(ssl);
  }
  std::unique_ptr<Authorizer> auth;
  if (!config.tokens.empty()) {
    std::vector<TokenEntry> tokens;
    try {
      tokens = load_token_file(config.tokens, [](const std::string& w) { std::cerr << "dem-server: warning: " << w << std::endl; });
    } catch (const TokenFileError& e) {
      throw ConfigError(std::string("--tokens: ") + e.what());
    }
    std::string names;
    for (const TokenEntry& t : tokens) names += (names.empty() ? "" : ", ") + t.name + " (" + role_names(t.roles) + ")";
    std::cerr << "dem-server: " << tokens.size() << " tokens from " << config.tokens << ": " << names << std::endl;
    if (!tls && !local)
      std::cerr << "dem-server: warning: tokens without TLS on " << listen
                << ": they cross the network in clear text (give --tls-cert and --tls-key)" << std::endl;
    // Refused calls are logged, at most 20 at once and then one a second, with a count of the rest:
    // a flood of bad calls must not grow the log without bound.
    auto refusals = std::make_shared<LogLimiter>(
        [](const std::string& line) { std::cerr << "dem-server: " << line << std::endl; });
    auth = std::make_unique<Authorizer>(std::move(tokens), [refusals](const std::string& line) { refusals->log(line); });
  } else {
    std::cerr << "dem-server: no --tokens: every call is allowed" << std::endl;
  }

  // Signals are taken by sigwait() below; every thread started from here inherits the mask.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  if (pthread_sigmask(SIG_BLOCK, &signals, nullptr) != 0) throw std::runtime_error("pthread_sigmask failed");

  SampleHub hub;
  StoreOptions options;
  options.lease_timeout_ms = lease_timeout_ms;
  options.limits = config.limits;
  options.max_lease_expiries = config.max_lease_expiries;
  options.max_checkpoint_bytes = config.max_checkpoint_bytes;
  // Set once the driver exists (it needs the store); a job's change may end a campaign's round.
  std::atomic<CampaignDriver*> campaigns{nullptr};
  options.on_change = [&hub, &campaigns](const Change& change) {
    hub.notify(change.jobs);
    if (change.queued) hub.notify_queue();
    if (CampaignDriver* d = campaigns.load(); d && !change.jobs.empty()) d->wake();
  };
  Store store(db_path, options);
  CampaignDriver driver(store, [](const std::string& line) { std::cerr << "dem-server: " << line << std::endl; });
  campaigns.store(&driver);
  std::cerr << "dem-server: database " << db_path << " (schema version " << store.schema_version() << ", "
            << store.job_count() << " jobs)" << std::endl;

  JobService job_service(store, hub, auth.get(), &driver);
  WorkerRates rates;
  WorkerService worker_service(store, hub, auth.get(), &rates);
  grpc::ServerBuilder builder;
  int port = 0;
  // gRPC sets SO_REUSEPORT by default: two servers would then share a port (and split the calls).
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  builder.AddListeningPort(listen, credentials, &port);
  builder.RegisterService(&job_service);
  builder.RegisterService(&worker_service);
  // Every message a client sends (a spec with its packing, a checkpoint chunk, ...) is at most this
  // big; replies are not limited (a GetJob carries the whole spec).
  builder.SetMaxReceiveMessageSize(static_cast<int>(config.max_message_bytes));
  builder.experimental().SetInterceptorCreators(server_interceptors());
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  if (!server || port == 0)
    throw std::runtime_error("cannot listen on " + listen +
                             (tls ? " (with TLS: are --tls-cert and --tls-key a matching PEM certificate and key?)" : ""));
  // Expire leases a few times per timeout, at most once a second.
  LeaseReaper reaper(store, std::chrono::milliseconds(std::clamp<std::int64_t>(lease_timeout_ms / 4, 10, 1000)));

  std::unique_ptr<Dashboard> dashboard;
  if (http) {
    const double start_s = static_cast<double>(unix_ms()) / 1000.0;
    const auto metrics = [&store, &rates, &reaper, start_s] {
      MetricsSnapshot m;
      m.jobs = store.job_counts_by_state();
      m.campaigns = store.campaign_counts_by_state();
      m.worker_sphere_steps_per_second = rates.rates();
      m.leases_expired_total = reaper.expired_total();
      m.samples_received_total = store.samples_received();
      m.start_time_seconds = start_s;
      return m;
    };
    // A job from the page may carry a packing as big as one over gRPC.
    dashboard = std::make_unique<Dashboard>(
        store, hub, job_service, auth.get(), metrics,
        [](const std::string& line) { std::cerr << "dem-server: " << line << std::endl; },
        static_cast<std::size_t>(config.max_message_bytes));
    if (tls && !config.tls_client_ca.empty())
      std::cerr << "dem-server: warning: --tls-client-ca applies to the gRPC port only: the dashboard serves HTTPS "
                   "without client certificates (its API still needs the tokens)"
                << std::endl;
    try {
      http->port = dashboard->start(*http, config.tls_cert, config.tls_key);
    } catch (const std::runtime_error& e) {
      server->Shutdown();
      throw ConfigError(e.what());
    }
    if (!config.tokens.empty() && !tls && !loopback_only(http->text()))
      std::cerr << "dem-server: warning: tokens without TLS on the dashboard " << http->text()
                << ": browsers send them in clear text (give --tls-cert and --tls-key)" << std::endl;
  }

  const std::string host = listen.substr(0, listen.rfind(':'));
  std::cerr << "dem-server: " << (tls ? (config.tls_client_ca.empty() ? "TLS" : "mutual TLS") : "plaintext")
            << ", messages up to " << config.max_message_bytes << " bytes" << std::endl;
  std::printf("dem-server listening on %s:%d\n", host.c_str(), port);
  if (http) std::printf("dem-server dashboard on %s://%s/\n", tls ? "https" : "http", http->text().c_str());
  std::fflush(stdout);

  int sig = 0;
  while (sigwait(&signals, &sig) != 0) {
  }
  std::cerr << "dem-server: " << (sig == SIGTERM ? "SIGTERM" : "SIGINT") << ", shutting down" << std::endl;
  hub.shutdown();  // watchers and long polls (gRPC and HTTP) return now
  if (dashboard) dashboard->stop();
  server->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(2));
  server->Wait();
  reaper.stop();
  campaigns.store(nullptr);
  std::cerr << "dem-server: stopped" << std::endl;
  return 0;
}

/// `dem-server backup`: one line of what the copy holds; exit 2 for a flag's wrong value, 1 when SQLite fails.
int backup(const std::string& from, const std::string& to) {
  const auto start = std::chrono::steady_clock::now();
  try {
    const dem::server::BackupSummary b = dem::server::backup_database(from, to);
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    std::printf("dem-server backup: %s -> %s: schema %d, %lld jobs, %lld samples, %lld checkpoints, %lld bytes in %.2f s\n",
                from.c_str(), to.c_str(), b.schema_version, static_cast<long long>(b.jobs),
                static_cast<long long>(b.samples), static_cast<long long>(b.checkpoints),
                static_cast<long long>(b.bytes), s);
    return 0;
  } catch (const dem::server::BackupError& e) {
    std::cerr << "dem-server backup: " << e.what() << std::endl;
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "dem-server backup: " << e.what() << " (no backup written)" << std::endl;
    return 1;
  }
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"dem-server: DEM triaxial simulation service (JobService, WorkerService, SQLite queue)"};
  ServerConfig c;
  app.add_option("--listen", c.listen, "HOST:PORT to listen on (port 0: any free port)")->capture_default_str();
  app.add_option("--db", c.db, "SQLite database file (created if missing)")->capture_default_str();
  app.add_option("--lease-timeout-ms", c.lease_timeout_ms, "a worker that does not report for this long loses its job")
      ->capture_default_str()
      ->check(CLI::Range(static_cast<std::int64_t>(1), static_cast<std::int64_t>(24LL * 3600 * 1000)));
  app.add_option("--tokens", c.tokens,
                 "token file, one 'NAME ROLE[,ROLE...] TOKEN' per line (roles submit, read, worker, admin); "
                 "without it every call is allowed")
      ->type_name("FILE");
  app.add_option("--tls-cert", c.tls_cert, "PEM certificate (chain) of the server: serve TLS")->type_name("FILE");
  app.add_option("--tls-key", c.tls_key, "PEM private key of --tls-cert")->type_name("FILE");
  app.add_option("--tls-client-ca", c.tls_client_ca,
                 "PEM CA certificates: mutual TLS, every client must present a certificate signed by one")
      ->type_name("FILE");
  app.add_option("--max-message-bytes", c.max_message_bytes, "largest message a client may send [bytes]")
      ->capture_default_str()
      ->check(CLI::Range(static_cast<std::int64_t>(2) << 20, static_cast<std::int64_t>(0x7fffffff)));
  app.add_flag("--allow-unauthenticated", c.allow_unauthenticated,
               "listen on a non-loopback address without --tokens (anyone reaching it may do anything)");
  app.add_option("--max-elements", c.limits.max_elements, "elements per job at most")
      ->capture_default_str()
      ->check(CLI::Range(1, 100'000'000));
  app.add_option("--max-sweep-jobs", c.limits.max_sweep_jobs, "jobs in one sweep at most")
      ->capture_default_str()
      ->check(CLI::Range(static_cast<std::int64_t>(1), static_cast<std::int64_t>(100'000'000)));
  app.add_option("--max-unfinished-per-token", c.limits.max_unfinished_per_owner,
                 "waiting + queued + running jobs one token (owner) may have at most")
      ->capture_default_str()
      ->check(CLI::Range(static_cast<std::int64_t>(1), static_cast<std::int64_t>(100'000'000)));
  app.add_option("--max-lease-expiries", c.max_lease_expiries,
                 "a job whose lease expired this often (its workers died or lost the server) fails")
      ->capture_default_str()
      ->check(CLI::Range(1, 1000));
  app.add_option("--max-checkpoint-bytes", c.max_checkpoint_bytes, "largest checkpoint a worker may store [bytes]")
      ->capture_default_str()
      ->check(CLI::Range(static_cast<std::int64_t>(1) << 20, static_cast<std::int64_t>(1) << 40));
  app.add_option("--http", c.http,
                 "serve the web dashboard, its JSON API and /metrics on HOST:PORT (PORT or :PORT: 127.0.0.1; "
                 "port 0: any free port), with the same --tokens and --tls-cert/--tls-key")
      ->type_name("HOST:PORT");
  std::string backup_from = c.db, backup_to;
  CLI::App* backup_cmd = app.add_subcommand(
      "backup", "copy the database to a new file, consistent as of one commit, also while a dem-server runs on it");
  backup_cmd->add_option("--db", backup_from, "the database to copy")->capture_default_str();
  backup_cmd->add_option("--to", backup_to, "the new file (must not exist; written complete or not at all)")
      ->required()
      ->type_name("FILE");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int rc = app.exit(e);  // prints the help, or the flag's error
    return rc == 0 ? 0 : 2;      // a bad flag exits 2, as every other refusal at start
  }
  if (*backup_cmd) return backup(backup_from, backup_to);
  try {
    return serve(c);
  } catch (const ConfigError& e) {
    std::cerr << "dem-server: " << e.what() << std::endl;
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "dem-server: " << e.what() << std::endl;
    return 1;
  }
}
