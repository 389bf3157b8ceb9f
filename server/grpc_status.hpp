#pragma once
// Store exceptions -> gRPC status, and the one way into a service handler (serve).
#include <grpcpp/grpcpp.h>

#include <exception>
#include <iostream>
#include <utility>

#include "auth.hpp"
#include "dem/v1/dem.pb.h"
#include "store.hpp"

namespace dem::server {

/// The status of a refusal: `code` and the message; a refusal of one field also carries it as data in
/// the status details (dem.v1.ErrorStatus, laid out like google.rpc.Status, holding one
/// dem.v1.FieldViolation), so that a client reads the field, value and allowed range without parsing
/// the message.
inline grpc::Status refusal_status(grpc::StatusCode code, const RequestError& e) {
  if (!e.violation()) return {code, e.what()};
  v1::FieldViolation v;
  v.set_field(e.violation()->field);
  v.set_value(e.violation()->value);
  v.set_allowed(e.violation()->allowed);
  v1::ErrorStatus details;
  details.set_code(static_cast<int>(code));
  details.set_message(e.what());
  details.add_details()->PackFrom(v);
  return {code, e.what(), details.SerializeAsString()};
}

/// Runs `body` (returning grpc::Status) and turns what it throws into the status it means.
template <class Body>
grpc::Status guarded(const char* method, Body&& body) {
  try {
    return body();
  } catch (const RequestError& e) {
    switch (e.code()) {
      case RequestError::Code::InvalidArgument: return refusal_status(grpc::StatusCode::INVALID_ARGUMENT, e);
      case RequestError::Code::NotFound: return {grpc::StatusCode::NOT_FOUND, e.what()};
      case RequestError::Code::FailedPrecondition: return {grpc::StatusCode::FAILED_PRECONDITION, e.what()};
      case RequestError::Code::ResourceExhausted: return {grpc::StatusCode::RESOURCE_EXHAUSTED, e.what()};
      case RequestError::Code::AlreadyExists: return {grpc::StatusCode::ALREADY_EXISTS, e.what()};
      case RequestError::Code::PermissionDenied: return {grpc::StatusCode::PERMISSION_DENIED, e.what()};
    }
    return {grpc::StatusCode::UNKNOWN, e.what()};
  } catch (const std::exception& e) {
    std::cerr << "dem-server: " << method << ": internal error: " << e.what() << std::endl;
    return {grpc::StatusCode::INTERNAL, e.what()};
  }
}

/// The one way into a gRPC handler: the call needs `method`'s role (authorize: its row of the role
/// table), then `body(caller)` runs guarded. A refused call gets authorize's status; body does not run.
template <class Body>
grpc::Status serve(const Authorizer* auth, const grpc::ServerContext* context, const RpcMethod& method, Body&& body) {
  Caller caller;
  if (grpc::Status denied = authorize(auth, context, method, &caller); !denied.ok()) return denied;
  return guarded(method.name, [&] { return body(std::as_const(caller)); });
}

}  // namespace dem::server
