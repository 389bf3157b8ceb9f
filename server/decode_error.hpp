#pragma once
// Request bytes that are not a message of the method's request type: gRPC's generated handlers answer
// INTERNAL with an empty message, which reads as a server bug and says nothing. This interceptor
// turns that answer into INVALID_ARGUMENT naming the method and why, as every other refusal does.
#include <grpcpp/support/server_interceptor.h>

#include <memory>
#include <string>
#include <vector>

namespace dem::server {

/// The status a refused undecodable request gets: INVALID_ARGUMENT naming `method`.
grpc::Status undecodable_request(const std::string& method);

class DecodeErrorInterceptorFactory : public grpc::experimental::ServerInterceptorFactoryInterface {
 public:
  grpc::experimental::Interceptor* CreateServerInterceptor(grpc::experimental::ServerRpcInfo* info) override;
};

/// The interceptor factories dem-server installs (ServerBuilder::experimental().SetInterceptorCreators).
std::vector<std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>> server_interceptors();

}  // namespace dem::server
