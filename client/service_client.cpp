#include "service_client.hpp"

#include <grpcpp/support/client_interceptor.h>

#include "job_flags.hpp"

namespace demctl {

namespace {

/// Adds "authorization: Bearer TOKEN" to every call of the channel, whichever ClientContext it
/// uses (works on plaintext channels too, where gRPC's call credentials are not sent).
class BearerInterceptor : public grpc::experimental::Interceptor {
 public:
  explicit BearerInterceptor(std::shared_ptr<const std::string> value) : value_(std::move(value)) {}
  void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
    if (methods->QueryInterceptionHookPoint(grpc::experimental::InterceptionHookPoints::PRE_SEND_INITIAL_METADATA))
      methods->GetSendInitialMetadata()->emplace("authorization", *value_);
    methods->Proceed();
  }

 private:
  std::shared_ptr<const std::string> value_;
};

class BearerInterceptorFactory : public grpc::experimental::ClientInterceptorFactoryInterface {
 public:
  explicit BearerInterceptorFactory(const std::string& token)
      : value_(std::make_shared<const std::string>("Bearer " + token)) {}
  grpc::experimental::Interceptor* CreateClientInterceptor(grpc::experimental::ClientRpcInfo*) override {
    return new BearerInterceptor(value_);
  }

 private:
  std::shared_ptr<const std::string> value_;
};

std::shared_ptr<grpc::ChannelCredentials> channel_credentials(const ChannelSecurity& security) {
  if (!security.tls) return grpc::InsecureChannelCredentials();
  grpc::SslCredentialsOptions ssl;
  ssl.pem_root_certs = security.ca_pem;
  ssl.pem_cert_chain = security.cert_pem;
  ssl.pem_private_key = security.key_pem;
  return grpc::SslCredentials(ssl);
}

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
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(-1);  // a job's spec may carry a packing
  args.SetMaxSendMessageSize(-1);
  // gRPC's own reconnect backoff grows up to 120 s; a watcher waits for a restarted server far less.
  args.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 100);
  // gRPC takes this as the time one connection attempt may take (TCP, TLS handshake, HTTP/2
  // SETTINGS), not as a wait between attempts (that is the initial backoff): 100 ms made TLS
  // handshakes on a busy machine fail as "connection failed".
  args.SetInt(GRPC_ARG_MIN_RECONNECT_BACKOFF_MS, 5000);
  args.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, 2000);
  std::vector<std::unique_ptr<grpc::experimental::ClientInterceptorFactoryInterface>> interceptors;
  if (!security.token.empty()) interceptors.push_back(std::make_unique<BearerInterceptorFactory>(security.token));
  channel_ = grpc::experimental::CreateCustomChannelWithInterceptors(address_, channel_credentials(security), args,
                                                                     std::move(interceptors));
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
