#include "channel.hpp"

#include <grpcpp/support/client_interceptor.h>

#include <vector>

namespace dem::wire {

namespace {

/// Adds "authorization: Bearer TOKEN" to every call of the channel, whichever ClientContext it
/// uses (plaintext channels too, where gRPC's call credentials are not sent).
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

}  // namespace

std::shared_ptr<grpc::Channel> make_service_channel(const std::string& target, const ChannelSecurity& security,
                                                    int max_reconnect_backoff_ms) {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(-1);  // a job's spec may carry a packing
  args.SetMaxSendMessageSize(-1);
  // gRPC's own reconnect backoff grows up to 120 s: a restarted server would be found that late.
  args.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 100);
  // gRPC takes this as the time one connection attempt may take (TCP, TLS handshake, HTTP/2
  // SETTINGS), and (gRPC 1.51) also waits this long after a refused attempt: 100 ms made TLS
  // handshakes on a busy machine fail as "connection failed"; 5 s kept a worker's report stream away
  // from a restarted server for 7-9 s, past its 5 s lease, and 1 s for up to 1.07 s after it listened
  // (dem-fault-load-bench, 2026-12-23). kMinConnectAttemptMs.
  args.SetInt(GRPC_ARG_MIN_RECONNECT_BACKOFF_MS, kMinConnectAttemptMs);
  args.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, max_reconnect_backoff_ms);
  std::vector<std::unique_ptr<grpc::experimental::ClientInterceptorFactoryInterface>> interceptors;
  if (!security.token.empty()) interceptors.push_back(std::make_unique<BearerInterceptorFactory>(security.token));
  return grpc::experimental::CreateCustomChannelWithInterceptors(target, channel_credentials(security), args,
                                                                 std::move(interceptors));
}

}  // namespace dem::wire
