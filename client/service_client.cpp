#include "service_client.hpp"

#include "job_flags.hpp"

namespace demctl {

namespace {

/// Waits for the channel to be READY until `deadline`; false when it is not. A failed attempt
/// (TRANSIENT_FAILURE) is retried by gRPC after its backoff (100 ms growing to 1 s), so one refused or
/// slow handshake on a loaded machine does not end the command.
bool wait_ready(grpc::Channel& channel, std::chrono::system_clock::time_point deadline) {
  grpc_connectivity_state state = channel.GetState(true);
  while (state != GRPC_CHANNEL_READY) {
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
  channel_ = dem::wire::make_service_channel(address_, security, dem::wire::kMaxReconnectBackoffMs);
  stub_ = dem::v1::JobService::NewStub(channel_);
  if (wait_ready(*channel_, std::chrono::system_clock::now() + kConnectTimeout)) return;
  // gRPC keeps the reason of the last failed attempt for calls: a fail-fast call on the unconnected
  // channel returns it ("Connection refused", "Handshake failed", ...). Should the channel connect
  // meanwhile, the server answers this (unknown) job and the client goes on.
  auto context = std::make_unique<grpc::ClientContext>();
  context->set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(1));
  dem::v1::GetJobRequest probe;
  dem::v1::Job ignored;
  const grpc::Status status = stub_->GetJob(context.get(), probe, &ignored);
  if (status.error_code() != grpc::StatusCode::UNAVAILABLE &&
      status.error_code() != grpc::StatusCode::DEADLINE_EXCEEDED)
    return;
  const bool failed = channel_->GetState(false) == GRPC_CHANNEL_TRANSIENT_FAILURE;
  std::string why = failed ? "connection failed" : "no connection within " + std::to_string(kConnectTimeout.count()) + " s";
  if (!status.error_message().empty() && status.error_code() == grpc::StatusCode::UNAVAILABLE)
    why += ": " + one_line(status.error_message());
  if (failed) why += tls_ ? "; TLS: does --tls-ca hold the CA of the server's certificate, does it need --tls-cert?"
                          : "; if the server uses TLS: --tls-ca FILE";
  throw ServiceError(kExitUnreachable, unreachable(why));
}

bool ServiceClient::reconnect(std::chrono::milliseconds timeout) {
  return wait_ready(*channel_, std::chrono::system_clock::now() + timeout);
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
