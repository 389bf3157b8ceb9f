#include "decode_error.hpp"

namespace dem::server {
namespace {

using grpc::experimental::InterceptionHookPoints;

class DecodeErrorInterceptor : public grpc::experimental::Interceptor {
 public:
  explicit DecodeErrorInterceptor(std::string method) : method_(std::move(method)) {}

  void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
    // The handlers never answer INTERNAL without a message (status.hpp's guarded gives what() of
    // what they throw): an empty INTERNAL is the generated code's failed decoding of the request.
    if (methods->QueryInterceptionHookPoint(InterceptionHookPoints::PRE_SEND_STATUS)) {
      const grpc::Status status = methods->GetSendStatus();
      if (status.error_code() == grpc::StatusCode::INTERNAL && status.error_message().empty())
        methods->ModifySendStatus(undecodable_request(method_));
    }
    methods->Proceed();
  }

 private:
  std::string method_;
};

}  // namespace

grpc::Status undecodable_request(const std::string& method) {
  return {grpc::StatusCode::INVALID_ARGUMENT,
          method + ": the request's bytes are not a message of its request type (protobuf decoding failed): "
                   "allowed a message serialized from proto/dem/v1/dem.proto"};
}

grpc::experimental::Interceptor* DecodeErrorInterceptorFactory::CreateServerInterceptor(
    grpc::experimental::ServerRpcInfo* info) {
  return new DecodeErrorInterceptor(info->method() ? info->method() : "");
}

std::vector<std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>> server_interceptors() {
  std::vector<std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>> out;
  out.push_back(std::make_unique<DecodeErrorInterceptorFactory>());
  return out;
}

}  // namespace dem::server
