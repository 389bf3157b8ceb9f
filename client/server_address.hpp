#pragma once
// Where demctl finds dem-server: --server HOST:PORT, else $DEMCTL_SERVER, else 127.0.0.1:50051.
// How it proves who it is: a bearer token from --token-file FILE, else $DEMCTL_TOKEN (never a flag
// with the token itself: a command line is visible to every user in ps and lands in shell history),
// and TLS (--tls-ca, --tls-cert, --tls-key).
#include <string>

#include "channel.hpp"

namespace demctl {

inline constexpr const char* kDefaultServer = "127.0.0.1:50051";

/// The address to use. `flag` is --server's text when given (nullptr: not given), `env` is
/// $DEMCTL_SERVER (nullptr or empty: unset). Throws UsageError naming --server (or DEMCTL_SERVER) when
/// the address is not HOST:PORT with PORT 1..65535 (or unix:PATH).
std::string server_address(const std::string* flag, const char* env);

/// The credentials of the channel to dem-server.
using ChannelSecurity = dem::wire::ChannelSecurity;

/// Reads the token and PEM files; a nullptr flag was not given. `env_token` is $DEMCTL_TOKEN (used
/// without --token-file). Throws UsageError naming the flag (never the token) for an unreadable or
/// empty file, a token with blanks inside, or --tls-cert without --tls-key (or the reverse).
ChannelSecurity channel_security(const std::string* token_file, const char* env_token, const std::string* tls_ca,
                                 const std::string* tls_cert, const std::string* tls_key);

}  // namespace demctl
