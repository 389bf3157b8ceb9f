#include "server_address.hpp"

#include <cctype>
#include <charconv>
#include <fstream>
#include <sstream>

#include "job_flags.hpp"

namespace demctl {

namespace {

/// HOST:PORT (PORT 1..65535) or unix:PATH, without spaces.
bool valid_address(const std::string& a) {
  if (a.empty()) return false;
  for (unsigned char c : a) {
    if (std::isspace(c) || !std::isprint(c)) return false;
  }
  if (a.rfind("unix:", 0) == 0) return a.size() > 5;
  const std::size_t colon = a.rfind(':');
  if (colon == std::string::npos || colon == 0) return false;
  const std::string port = a.substr(colon + 1);
  int p = 0;
  const auto [ptr, ec] = std::from_chars(port.data(), port.data() + port.size(), p);
  return !port.empty() && ec == std::errc() && ptr == port.data() + port.size() && p >= 1 && p <= 65535;
}

std::string read_all(const std::string& flag, const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw UsageError(flag + " = " + path + ": cannot be read: allowed a readable file");
  std::ostringstream s;
  s << in.rdbuf();
  if (s.str().empty()) throw UsageError(flag + " = " + path + ": empty: allowed a non-empty file");
  return s.str();
}

/// The token without surrounding blanks; `where` names its source in errors (the token never).
std::string clean_token(const std::string& where, const std::string& text) {
  std::size_t b = 0, e = text.size();
  while (b < e && std::isspace(static_cast<unsigned char>(text[b]))) ++b;
  while (e > b && std::isspace(static_cast<unsigned char>(text[e - 1]))) --e;
  const std::string t = text.substr(b, e - b);
  if (t.empty()) throw UsageError(where + ": no token: allowed one token (printable, no blanks)");
  for (unsigned char c : t) {
    if (c < 0x21 || c > 0x7e) throw UsageError(where + ": the token has blanks or control characters inside: allowed one token");
  }
  return t;
}

}  // namespace

ChannelSecurity channel_security(const std::string* token_file, const char* env_token, const std::string* tls_ca,
                                 const std::string* tls_cert, const std::string* tls_key) {
  ChannelSecurity s;
  if (token_file != nullptr) {
    s.token = clean_token("--token-file = " + *token_file, read_all("--token-file", *token_file));
  } else if (env_token != nullptr && *env_token != '\0') {
    s.token = clean_token("DEMCTL_TOKEN", env_token);
  }
  if ((tls_cert != nullptr) != (tls_key != nullptr))
    throw UsageError(std::string(tls_cert ? "--tls-cert" : "--tls-key") +
                     " alone: allowed --tls-cert FILE and --tls-key FILE together (a client certificate and its key)");
  s.tls = tls_ca != nullptr || tls_cert != nullptr;
  if (tls_ca != nullptr) s.ca_pem = read_all("--tls-ca", *tls_ca);
  if (tls_cert != nullptr) {
    s.cert_pem = read_all("--tls-cert", *tls_cert);
    s.key_pem = read_all("--tls-key", *tls_key);
  }
  return s;
}

std::string server_address(const std::string* flag, const char* env) {
  const std::string allowed = ": allowed HOST:PORT with PORT 1..65535 (or unix:PATH)";
  if (flag != nullptr) {
    if (!valid_address(*flag)) throw UsageError("--server = " + *flag + allowed);
    return *flag;
  }
  if (env != nullptr && *env != '\0') {
    if (!valid_address(env)) throw UsageError(std::string("DEMCTL_SERVER = ") + env + allowed);
    return env;
  }
  return kDefaultServer;
}

}  // namespace demctl
