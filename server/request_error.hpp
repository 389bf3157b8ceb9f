#pragma once
// A request the server refuses, with the gRPC status it maps to (status.hpp).
#include <cstdio>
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

/// INVALID_ARGUMENT; `what` names the field, the value and the allowed range.
inline RequestError invalid_argument(const std::string& what) {
  return RequestError(RequestError::Code::InvalidArgument, what);
}

/// A number as the server's messages show it (10 significant digits).
inline std::string shown_number(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.10g", v);
  return buf;
}

}  // namespace dem::server
