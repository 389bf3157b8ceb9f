#pragma once
// Listening addresses of dem-server: which are reachable from this machine only (the rule that an
// open server, one without --tokens, stays on loopback unless the operator insists), and the
// dashboard's --http HOST:PORT.
#include <optional>
#include <string>

namespace dem::server {

/// True when `listen` (HOST:PORT, [V6]:PORT or unix:PATH) is reachable from this machine only.
bool loopback_only(const std::string& listen);

/// Why listening on `address` (given with `flag`) is refused, or nullopt when it is allowed: an open
/// server (no --tokens) listens on loopback only, unless --allow-unauthenticated.
std::optional<std::string> open_listener_refusal(const std::string& flag, const std::string& address, bool has_tokens,
                                                 bool allow_unauthenticated);

struct HttpAddress {
  std::string host = "127.0.0.1";
  int port = 0;  ///< 0: any free port
  /// HOST:PORT, an IPv6 host in brackets (what loopback_only takes).
  std::string text() const {
    return (host.find(':') != std::string::npos ? "[" + host + "]" : host) + ":" + std::to_string(port);
  }
};

/// Parses --http: HOST:PORT, [V6]:PORT, :PORT or PORT (the last two on 127.0.0.1); PORT 0..65535.
/// Throws std::invalid_argument naming the flag, the value and what is allowed.
HttpAddress parse_http_address(const std::string& text);

}  // namespace dem::server
