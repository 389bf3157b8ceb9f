#include "listen_address.hpp"

#include <arpa/inet.h>

#include <stdexcept>

namespace dem::server {

bool loopback_only(const std::string& listen) {
  if (listen.rfind("unix:", 0) == 0 || listen.rfind("unix-abstract:", 0) == 0) return true;
  std::string host;
  if (!listen.empty() && listen[0] == '[') {
    host = listen.substr(1, listen.find(']') == std::string::npos ? std::string::npos : listen.find(']') - 1);
  } else {
    host = listen.substr(0, listen.rfind(':'));
  }
  if (host == "localhost") return true;
  in_addr v4{};
  if (::inet_pton(AF_INET, host.c_str(), &v4) == 1) return (ntohl(v4.s_addr) >> 24) == 127;
  in6_addr v6{};
  if (::inet_pton(AF_INET6, host.c_str(), &v6) == 1) return IN6_IS_ADDR_LOOPBACK(&v6);
  return false;  // 0.0.0.0, [::], a host name, an outside address
}

std::optional<std::string> open_listener_refusal(const std::string& flag, const std::string& address, bool has_tokens,
                                                 bool allow_unauthenticated) {
  if (has_tokens || allow_unauthenticated || loopback_only(address)) return std::nullopt;
  // The dashboard only reads; the gRPC port also writes.
  const std::string exposed =
      flag == "--http" ? "read every job, campaign and experiment" : "submit, cancel and lease jobs";
  return "refusing to listen on " + address + " without --tokens (" + flag + "): anyone who reaches it could " +
         exposed + ". Give --tokens FILE, listen on 127.0.0.1, or pass --allow-unauthenticated to run open anyway";
}

HttpAddress parse_http_address(const std::string& text) {
  const auto bad = [&](const std::string& why) {
    return std::invalid_argument("--http = \"" + text + "\": " + why +
                                 ": allowed HOST:PORT, [IPv6]:PORT, :PORT or PORT with PORT 0..65535 (0: any free port)");
  };
  HttpAddress a;
  std::string port = text;
  if (const std::size_t colon = text.rfind(':'); colon != std::string::npos) {
    std::string host = text.substr(0, colon);
    port = text.substr(colon + 1);
    if (!host.empty() && host.front() == '[') {
      if (host.size() < 3 || host.back() != ']') throw bad("unbalanced brackets");
      host = host.substr(1, host.size() - 2);
    } else if (host.find(':') != std::string::npos) {
      throw bad("an IPv6 address goes in brackets");
    }
    if (!host.empty()) a.host = host;
  }
  if (port.empty() || port.size() > 5 || port.find_first_not_of("0123456789") != std::string::npos)
    throw bad("port \"" + port + "\" is not a number");
  a.port = std::stoi(port);
  if (a.port > 65535) throw bad("port " + port + " out of range");
  return a;
}

}  // namespace dem::server
