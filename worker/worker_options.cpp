#include "worker_options.hpp"

#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <cctype>
#include <charconv>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "cli_parse.hpp"
#include "dem/text.hpp"
#include "dem/thread_team.hpp"

namespace dem::worker {

namespace {

struct UsageError {
  std::string message;
};



std::string quoted(const std::string& v) { return "'" + v + "'"; }

[[noreturn]] void fail(const std::string& flag, const std::string& value, const std::string& allowed) {
  throw UsageError{flag + " = " + quoted(value) + ": allowed " + allowed};
}

long long to_integer(const std::string& flag, const std::string& text, long long lo, long long hi) {
  const std::string allowed = "an integer " + std::to_string(lo) + ".." + std::to_string(hi);
  const std::string t = trimmed(text);
  long long v = 0;
  const auto [ptr, ec] = std::from_chars(t.data(), t.data() + t.size(), v);
  if (t.empty() || ec != std::errc() || ptr != t.data() + t.size() || v < lo || v > hi) fail(flag, text, allowed);
  return v;
}

std::string read_all(const std::string& flag, const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw UsageError{flag + " = " + quoted(path) + ": cannot be read: allowed a readable file"};
  std::ostringstream s;
  s << in.rdbuf();
  if (s.str().empty()) throw UsageError{flag + " = " + quoted(path) + ": empty: allowed a non-empty file"};
  return s.str();
}

/// The token without surrounding blanks; `where` names its source in errors (the token never).
std::string clean_token(const std::string& where, const std::string& text) {
  const std::string t = trimmed(text);
  if (t.empty()) throw UsageError{where + ": no token: allowed one token (printable, no blanks)"};
  for (unsigned char c : t) {
    if (c < 0x21 || c > 0x7e)
      throw UsageError{where + ": the token has blanks or control characters inside: allowed one token"};
  }
  return t;
}

}  // namespace

std::string default_worker_name() {
  char host[256] = {};
  if (gethostname(host, sizeof host - 1) != 0 || host[0] == '\0') std::snprintf(host, sizeof host, "localhost");
  return std::string(host) + ":" + std::to_string(static_cast<long>(getpid()));
}

int default_threads() { return std::clamp(dem::available_cpus(), 1, kMaxThreads); }

std::string check_server_target(const std::string& target) {
  if (target.empty()) return "empty";
  for (unsigned char c : target) {
    if (std::isspace(c) || !std::isprint(c)) return "contains a space or a control character";
  }
  // Targets with a scheme (unix:PATH, unix-abstract:NAME, dns:///HOST:PORT, ipv4:..., ...) go to
  // gRPC's resolver as they are.
  if (target.rfind("unix:", 0) == 0 || target.rfind("unix-abstract:", 0) == 0) {
    return target.find(':') + 1 < target.size() ? "" : "no path after unix:";
  }
  if (target.find("://") != std::string::npos || target.rfind("ipv4:", 0) == 0 || target.rfind("ipv6:", 0) == 0) {
    return "";
  }
  std::string host, port;
  if (target[0] == '[') {  // [IPv6]:PORT
    const std::size_t close = target.find(']');
    if (close == std::string::npos || close + 1 >= target.size() || target[close + 1] != ':') return "no :PORT";
    host = target.substr(1, close - 1);
    port = target.substr(close + 2);
  } else {
    const std::size_t colon = target.rfind(':');
    if (colon == std::string::npos) return "no :PORT";
    host = target.substr(0, colon);
    port = target.substr(colon + 1);
    if (host.find(':') != std::string::npos) return "an IPv6 address needs brackets, [ADDR]:PORT";
  }
  if (host.empty()) return "no HOST";
  long long p = 0;
  const auto [ptr, ec] = std::from_chars(port.data(), port.data() + port.size(), p);
  if (port.empty() || ec != std::errc() || ptr != port.data() + port.size() || p < 1 || p > 65535) {
    return "PORT not in 1..65535";
  }
  return "";
}

OptionsResult parse_worker_options(int argc, const char* const* argv, const char* env_server,
                                   const char* env_token) {
  const std::string server_default = env_server != nullptr && *env_server != '\0' ? env_server : kDefaultServer;
  const int threads_default = default_threads();

  CLI::App app{"dem-worker: leases DEM jobs from a dem-server, runs them and streams their samples back",
               "dem-worker"};
  app.set_version_flag("--version", std::string("dem-worker ") + DEM_VERSION);
  app.allow_extras();
  app.footer(
      "Stops on SIGTERM/SIGINT: a running job is checkpointed and handed back to the server, which "
      "queues it again at once (without checkpoints it is dropped and re-queued when its lease expires); "
      "a second signal exits at once. Logs go to stderr.");

  std::string server = server_default, threads = std::to_string(threads_default), name, wait = "10000", max_jobs = "0",
              checkpoint_interval = "60";
  app.add_option("--server", server, "dem-server address HOST:PORT (default: $DEM_SERVER, else " +
                                         std::string(kDefaultServer) + ")")
      ->type_name("HOST:PORT")
      ->default_str(server_default);
  app.add_option("--threads", threads, "OpenMP threads per job, 1.." + std::to_string(kMaxThreads) +
                                           " (default: the CPUs this process may use: affinity mask, cgroup CPU quota)")
      ->type_name("INT")
      ->default_str(std::to_string(threads_default));
  app.add_option("--name", name, "worker name, unique per process (default: <hostname>:<pid>)")
      ->type_name("NAME");
  app.add_option("--lease-wait-ms", wait,
                 "long poll of a Lease call [ms], 0.." + std::to_string(kMaxLeaseWaitMs))
      ->type_name("INT")
      ->default_str("10000");
  app.add_option("--max-jobs", max_jobs,
                 "exit (status 0) after this many jobs ended (succeeded, failed or cancelled; a dropped job does "
                 "not count); 0: run until stopped")
      ->type_name("INT")
      ->default_str("0");
  app.add_option("--checkpoint-interval", checkpoint_interval,
                 "seconds between checkpoints of a running job sent to the server (a job re-leased after a crash "
                 "resumes from the last one), 0.." + std::to_string(kMaxCheckpointIntervalS) + "; 0: none")
      ->type_name("SECONDS")
      ->default_str("60");
  std::string token_file, tls_ca, tls_cert, tls_key;
  app.add_option("--token-file", token_file,
                 "file holding the bearer token, a token with the worker role (default: $DEM_WORKER_TOKEN; no "
                 "flag takes the token itself, a command line is visible in ps)")
      ->type_name("FILE");
  app.add_option("--tls-ca", tls_ca, "connect with TLS, verifying the server against these PEM CAs")
      ->type_name("FILE");
  app.add_option("--tls-cert", tls_cert, "TLS client certificate (PEM) for mutual TLS")->type_name("FILE");
  app.add_option("--tls-key", tls_key, "private key (PEM) of --tls-cert")->type_name("FILE");

  OptionsResult r;
  if (!dem::cli::parse(app, argc, argv, "dem-worker", "dem-worker --help", r)) return r;  // help, version, usage error

  try {
    const std::vector<std::string> extras = app.remaining();
    if (!extras.empty()) {
      const std::string& a = extras.front();
      if (!a.empty() && a[0] == '-') {
        throw UsageError{"unknown flag " + a +
                         ": allowed --server, --threads, --name, --lease-wait-ms, --max-jobs, --checkpoint-interval, "
                         "--token-file, --tls-ca, --tls-cert, --tls-key (see dem-worker --help)"};
      }
      throw UsageError{"unexpected argument " + quoted(a) + ": allowed only flags (see dem-worker --help)"};
    }
    WorkerOptions o;
    const std::string server_t = trimmed(server);
    if (const std::string why = check_server_target(server_t); !why.empty()) {
      const bool from_env = app.count("--server") == 0 && server == server_default && server_default != kDefaultServer;
      fail(from_env ? "--server (from $DEM_SERVER)" : "--server", server,
           "HOST:PORT with PORT 1..65535, or a gRPC target such as unix:PATH (" + why + ")");
    }
    o.server = server_t;
    o.threads = static_cast<int>(to_integer("--threads", threads, 1, kMaxThreads));
    if (app.count("--name") > 0) {
      const std::string n = trimmed(name);
      bool printable = !n.empty() && n.size() <= kMaxNameLength;
      for (unsigned char c : n) printable = printable && std::isprint(c);
      if (!printable) fail("--name", name, "1.." + std::to_string(kMaxNameLength) + " printable characters");
      o.name = n;
    } else {
      o.name = default_worker_name();
    }
    o.lease_wait_ms = static_cast<int>(to_integer("--lease-wait-ms", wait, 0, kMaxLeaseWaitMs));
    o.max_jobs = static_cast<long>(to_integer("--max-jobs", max_jobs, 0, kMaxJobs));
    o.checkpoint_interval_s =
        static_cast<long>(to_integer("--checkpoint-interval", checkpoint_interval, 0, kMaxCheckpointIntervalS));
    if (app.count("--token-file") > 0) {
      o.security.token = clean_token("--token-file = " + dem::worker::quoted(token_file), read_all("--token-file", token_file));
    } else if (env_token != nullptr && *env_token != '\0') {
      o.security.token = clean_token("DEM_WORKER_TOKEN", env_token);
    }
    const bool cert = app.count("--tls-cert") > 0, key = app.count("--tls-key") > 0;
    if (cert != key) {
      throw UsageError{std::string(cert ? "--tls-cert" : "--tls-key") +
                       " alone: allowed --tls-cert FILE and --tls-key FILE together (a client certificate and its key)"};
    }
    o.security.tls = cert || app.count("--tls-ca") > 0;
    if (app.count("--tls-ca") > 0) o.security.ca_pem = read_all("--tls-ca", tls_ca);
    if (cert) {
      o.security.cert_pem = read_all("--tls-cert", tls_cert);
      o.security.key_pem = read_all("--tls-key", tls_key);
    }
    r.options = o;
  } catch (const UsageError& e) {
    r.exit_code = 2;
    r.err_text = "dem-worker: " + one_line(e.message) + "\n";
  }
  return r;
}

}  // namespace dem::worker
