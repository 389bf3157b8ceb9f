#include "server_address.hpp"

#include <cctype>
#include <charconv>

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

}  // namespace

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
