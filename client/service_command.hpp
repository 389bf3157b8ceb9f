#pragma once
// What every command that talks to dem-server shares: the connection flags on its subcommand
// (--server, --token-file, --tls-ca, --tls-cert, --tls-key; server_address.hpp) and its run, which
// connects and turns any error into one line "demctl: ..." on stderr and the exit code
// (service_client.hpp).
#include <CLI/CLI.hpp>
#include <cstdint>
#include <functional>
#include <string>

#include "cli_support.hpp"
#include "command.hpp"
#include "service_client.hpp"

namespace demctl {

/// The subcommand of one service command (`demctl watch`, `demctl sweep show`) with the connection
/// flags.
class ServiceLeaf {
 public:
  /// Adds subcommand `name` to `parent` with the connection flags, before the command's own (--help
  /// lists them first).
  ServiceLeaf(CLI::App& parent, const std::string& name, const std::string& help);
  ServiceLeaf(const ServiceLeaf&) = delete;
  ServiceLeaf& operator=(const ServiceLeaf&) = delete;

  CLI::App* app() const { return app_; }
  /// The command in messages: "watch", "sweep show", ...
  const std::string& where() const { return where_; }
  /// After parsing: a UsageError for an argument the command does not take.
  void reject_extras() const;
  /// The command's run, once its own flags were checked: reads the connection flags (else
  /// $DEMCTL_SERVER, $DEMCTL_TOKEN; a UsageError now for a bad address or credentials), and when run
  /// connects, then `body`.
  Run run(std::function<int(ServiceClient&)> body) const;
  /// As run, connecting only when `body` first asks for the client (plot: run folders need no server).
  Run run_lazily(std::function<int(const std::function<ServiceClient&()>&)> body) const;

 private:
  CLI::App* app_;
  std::string where_;
  TextOption server_, token_file_, tls_ca_, tls_cert_, tls_key_;
};

/// `PARENT list [--format table|json]` (the sweeps, experiments, campaigns): runs `list(client, as_json)`.
Command list_command(CLI::App& parent, const std::string& help, std::function<int(ServiceClient&, bool as_json)> list);

/// The positional ID of `demctl watch ID`, `campaign show ID`, ... (`what`: "job", "campaign"), an
/// integer >= 1; otherwise a UsageError.
std::int64_t parse_id(const ServiceLeaf& leaf, const TextOption& id, const std::string& what);

}  // namespace demctl
