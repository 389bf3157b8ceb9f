#pragma once
// A request the server refuses, with the gRPC status it maps to (status.hpp).
#include <stdexcept>
#include <string>

namespace dem::server {

/// A request the server refuses; `code` says which gRPC status it means.
class RequestError : public std::runtime_error {
 public:
  enum class Code { InvalidArgument, NotFound, FailedPrecondition, ResourceExhausted, AlreadyExists };
  RequestError(Code code, const std::string& what) : std::runtime_error(what), code_(code) {}
  Code code() const { return code_; }

 private:
  Code code_;
};

}  // namespace dem::server
