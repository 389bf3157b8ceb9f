#pragma once
// Store exceptions -> gRPC status, for the service handlers.
#include <grpcpp/grpcpp.h>

#include <exception>
#include <iostream>

#include "store.hpp"

namespace dem::server {

/// Runs `body` (returning grpc::Status) and turns what it throws into the status it means.
template <class Body>
grpc::Status guarded(const char* method, Body&& body) {
  try {
    return body();
  } catch (const RequestError& e) {
    switch (e.code()) {
      case RequestError::Code::InvalidArgument: return {grpc::StatusCode::INVALID_ARGUMENT, e.what()};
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

}  // namespace dem::server
