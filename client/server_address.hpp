#pragma once
// Where demctl finds dem-server: --server HOST:PORT, else $DEMCTL_SERVER, else 127.0.0.1:50051.
#include <string>

namespace demctl {

inline constexpr const char* kDefaultServer = "127.0.0.1:50051";

/// The address to use. `flag` is --server's text when given (nullptr: not given), `env` is
/// $DEMCTL_SERVER (nullptr or empty: unset). Throws UsageError naming --server (or DEMCTL_SERVER) when
/// the address is not HOST:PORT with PORT 1..65535 (or unix:PATH).
std::string server_address(const std::string* flag, const char* env);

}  // namespace demctl
