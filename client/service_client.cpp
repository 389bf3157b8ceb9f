#include "service_client.hpp"

#include "job_flags.hpp"

namespace demctl {

namespace {

/// Waits for the channel to be READY until `deadline`; false when it is not, or when a connection
/// attempt has failed (TRANSIENT_FAILURE) and `fail_fast`.
bool wait_ready(grpc::Channel& channel, std::chrono::system_clock::time_point deadline, bool fail_fast) {
  grpc_connectivity_state state = channel.GetState(true);
  while (state != GRPC_CHANNEL_READY) {
    if (fail_fast && state == GRPC_CHANNEL_TRANSIENT_FAILURE) return false;
    if (state == GRPC_CHANNEL_IDLE) channel.GetState(true);  // start (again) to connect
    if (!channel.WaitForStateChange(state, deadline)) return false;
    state = channel.GetState(true);
  }
  return true;
}

}  // namespace

ServiceClient::ServiceClient(std::string address, const ChannelSecurity& security)
    : address_(std::move(address)), tls_(security.tls) {
  // A watcher waits for a restarted server at most 1 s between attempts.
  channel_ = dem::wire::make_service_channel(address_, security, 1000);
  stub_ = dem::v1::JobService::NewStub(channel_);
  if (!wait_ready(*channel_, std::chrono::system_clock::now() + kConnectTimeout, true)) {
    const bool failed = channel_->GetState(false) == GRPC_CHANNEL_TRANSIENT_FAILURE;
    throw ServiceError(kExitUnreachable,
                       unreachable(failed ? std::string(tls_ ? "connection failed; TLS: does --tls-ca hold the CA of "
                                                                "the server's certificate, does it need --tls-cert?"
                                                              : "connection failed; if the server uses TLS: --tls-ca FILE")
                                          : "no connection within " +
                                                                      std::to_string(kConnectTimeout.count()) + " s"));
  }
}

bool ServiceClient::reconnect(std::chrono::milliseconds timeout) {
  return wait_ready(*channel_, std::chrono::system_clock::now() + timeout, false);
}

std::unique_ptr<grpc::ClientContext> ServiceClient::call_context() {
  auto context = std::make_unique<grpc::ClientContext>();
  context->set_deadline(std::chrono::system_clock::now() + kCallTimeout);
  return context;
}

std::string ServiceClient::unreachable(const std::string& why) const {
  return "cannot reach the server at " + address_ + " (" + why + ")";
}

void ServiceClient::check(const grpc::Status& status) const {
  if (status.ok()) return;
  const std::string message = one_line(status.error_message());
  switch (status.error_code()) {
    case grpc::StatusCode::UNAVAILABLE:
      throw ServiceError(kExitUnreachable, unreachable(message.empty() ? "unavailable" : message));
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      throw ServiceError(kExitUnreachable, unreachable("no answer within the deadline"));
    case grpc::StatusCode::NOT_FOUND: throw ServiceError(kExitNotFound, message);
    case grpc::StatusCode::INVALID_ARGUMENT: throw ServiceError(kExitUsage, message);
    case grpc::StatusCode::UNAUTHENTICATED:
      throw ServiceError(kExitFailed, "not allowed: " + message + " (a token: --token-file FILE or $DEMCTL_TOKEN)");
    case grpc::StatusCode::PERMISSION_DENIED: throw ServiceError(kExitFailed, "not allowed: " + message);
    default: throw ServiceError(kExitFailed, message.empty() ? "the server answered with an error" : message);
  }
}

}  // namespace demctl
