#pragma once
// The client side of a connection to dem-server, shared by demctl and dem-worker: TLS or plaintext
// credentials, the bearer token on every call, unlimited message sizes and a reconnect backoff short
// enough that a restarted server is found again within seconds.
#include <grpcpp/grpcpp.h>

#include <memory>
#include <string>

namespace dem::wire {

/// The credentials of the channel to dem-server (README, Security).
struct ChannelSecurity {
  std::string token;     ///< sent as "authorization: Bearer TOKEN" on every call; empty: none
  bool tls = false;      ///< TLS when any of --tls-ca, --tls-cert, --tls-key is given
  std::string ca_pem;    ///< roots that must have signed the server's certificate; empty: the system's
  std::string cert_pem;  ///< client certificate (mutual TLS); empty: none
  std::string key_pem;   ///< its private key
};

/// A channel to `target` (HOST:PORT or another gRPC target). `max_reconnect_backoff_ms` caps the
/// wait between connection attempts: after a server restart the channel finds it again within it
/// (the fault load bench saw workers come back 8-10 s after a restart with 5 s).
std::shared_ptr<grpc::Channel> make_service_channel(const std::string& target, const ChannelSecurity& security,
                                                    int max_reconnect_backoff_ms);

}  // namespace dem::wire
