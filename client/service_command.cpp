#include "service_command.hpp"

#include <cstdio>
#include <cstdlib>
#include <exception>
#include <optional>
#include <utility>

#include "job_flags.hpp"
#include "server_address.hpp"

namespace demctl {

ServiceLeaf::ServiceLeaf(CLI::App& parent, const std::string& name, const std::string& help)
    : app_(add_command(parent, name, help)),
      where_(command_path(app_)),
      server_(app_, "--server",
              std::string("dem-server address HOST:PORT (default: $DEMCTL_SERVER, else ") + kDefaultServer + ")",
              "HOST:PORT"),
      token_file_(app_, "--token-file",
                  "file holding the bearer token (default: $DEMCTL_TOKEN; no flag takes the token itself, a "
                  "command line is visible in ps)",
                  "FILE"),
      tls_ca_(app_, "--tls-ca", "connect with TLS, verifying the server against these PEM CAs", "FILE"),
      tls_cert_(app_, "--tls-cert", "TLS client certificate (PEM) for mutual TLS", "FILE"),
      tls_key_(app_, "--tls-key", "private key (PEM) of --tls-cert", "FILE") {}

void ServiceLeaf::reject_extras() const { demctl::reject_extras(app_); }

Run ServiceLeaf::run(std::function<int(ServiceClient&)> body) const {
  return run_lazily([body = std::move(body)](const std::function<ServiceClient&()>& client) { return body(client()); });
}

Run ServiceLeaf::run_lazily(std::function<int(const std::function<ServiceClient&()>&)> body) const {
  const auto given = [](const TextOption& o) { return o.given() ? &o.text : nullptr; };
  const std::string server = server_address(given(server_), std::getenv("DEMCTL_SERVER"));
  const ChannelSecurity security = channel_security(given(token_file_), std::getenv("DEMCTL_TOKEN"), given(tls_ca_),
                                                    given(tls_cert_), given(tls_key_));
  return [server, security, body = std::move(body)] {
    // Whatever was printed stays before the error line.
    const auto failed = [](const std::exception& e, int exit_code) {
      std::fflush(stdout);
      std::fprintf(stderr, "demctl: %s\n", e.what());
      return exit_code;
    };
    try {
      std::optional<ServiceClient> client;
      return body([&]() -> ServiceClient& {
        if (!client) client.emplace(server, security);
        return *client;
      });
    } catch (const ServiceError& e) {
      return failed(e, e.exit_code());
    } catch (const UsageError& e) {  // e.g. the report folder changed after the flags were checked
      return failed(e, kExitUsage);
    } catch (const std::exception& e) {
      return failed(e, kExitFailed);
    }
  };
}

namespace {

struct ListFlags {
  ListFlags(CLI::App& parent, const std::string& help, std::function<int(ServiceClient&, bool)> list)
      : leaf(parent, "list", help), format(leaf.app(), {"table", "json"}), list(std::move(list)) {}
  CLI::App* app() const { return leaf.app(); }

  Run check() const {
    leaf.reject_extras();
    const bool as_json = format.value() == "json";
    return leaf.run([as_json, list = list](ServiceClient& client) { return list(client, as_json); });
  }

  ServiceLeaf leaf;
  FormatFlag format;
  std::function<int(ServiceClient&, bool)> list;
};

}  // namespace

Command list_command(CLI::App& parent, const std::string& help, std::function<int(ServiceClient&, bool as_json)> list) {
  return make_command<ListFlags>(parent, help, std::move(list));
}

std::int64_t parse_id(const ServiceLeaf& leaf, const TextOption& id, const std::string& what) {
  const std::string& where = leaf.where();
  if (!id.given()) {
    throw UsageError(where + " needs a " + what + " ID: allowed 'demctl " + where + " ID' (see demctl " + where +
                     " --help)");
  }
  return parse_integer("ID", id.text, 1, "a " + what + " id, an integer >= 1");
}

}  // namespace demctl
