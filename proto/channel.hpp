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

/// The longest wait between two attempts to reach dem-server, of a channel (its reconnect backoff)
/// and of dem-worker's and demctl's own retries [ms]: after a server restart they are talking again
/// within about 1 s of it listening (issue 23; with 5 s the fault load bench saw workers come back
/// 8-10 s after a restart, after their leases had expired). While the server is down that is 2-3
/// connection attempts a second per client, which a server that comes back can take.
inline constexpr int kMaxReconnectBackoffMs = 400;
/// gRPC's minimum reconnect backoff [ms]: the time one connection attempt may take (TCP, TLS, HTTP/2
/// SETTINGS: 100 ms failed TLS handshakes on a busy machine) and, in gRPC 1.51, also the least wait
/// after a refused attempt, so the longest a channel stays away from a server that listens again.
inline constexpr int kMinConnectAttemptMs = 600;

/// Makes `ctx` a retry's: the call waits (within its deadline) for the channel to connect instead of
/// failing at once. Every call after one that could not reach dem-server takes it. Measured with
/// dem-fault-load-bench (gRPC 1.51): a worker whose report stream broke in a server restart retried
/// fail-fast every 0.1-0.4 s and kept failing with "tcp handshaker shutdown" for 2.4-2.8 s after the
/// server listened again (each failing call tore down the connection attempt it had started);
/// waiting for ready, it reported again 0.4 s after.
inline void wait_for_server(grpc::ClientContext& ctx) { ctx.set_wait_for_ready(true); }

/// A channel to `target` (HOST:PORT or another gRPC target). `max_reconnect_backoff_ms` caps the
/// wait between connection attempts: after a server restart the channel finds it again within it.
std::shared_ptr<grpc::Channel> make_service_channel(const std::string& target, const ChannelSecurity& security,
                                                    int max_reconnect_backoff_ms);

}  // namespace dem::wire
