#pragma once
// A request the server refuses, with the gRPC status it maps to (status.hpp).
#include <cstddef>
#include <stdexcept>
#include <string>

#include "dem/text.hpp"

namespace dem::server {

/// A request the server refuses; `code` says which gRPC status it means.
class RequestError : public std::runtime_error {
 public:
  enum class Code { InvalidArgument, NotFound, FailedPrecondition, ResourceExhausted, AlreadyExists, PermissionDenied };
  RequestError(Code code, const std::string& what) : std::runtime_error(what), code_(code) {}
  Code code() const { return code_; }

 private:
  Code code_;
};

/// INVALID_ARGUMENT; `what` names the field, the value and the allowed range.
inline RequestError invalid_argument(const std::string& what) {
  return RequestError(RequestError::Code::InvalidArgument, what);
}

/// Text from a request as a refusal may echo it: in double quotes, at most max_bytes of it, control
/// characters (and DEL) as '?', and its size when cut ("..." (7003 bytes)). Never the whole of a
/// huge input, never a byte that a log line or a terminal would act on.
inline std::string shown_text(const std::string& text, std::size_t max_bytes = 80) {
  std::string shown = "\"";
  for (unsigned char c : text.substr(0, max_bytes)) shown += (c < 0x20 || c == 0x7f) ? '?' : static_cast<char>(c);
  shown += '"';
  if (text.size() > max_bytes) shown += "... (" + std::to_string(text.size()) + " bytes)";
  return shown;
}

}  // namespace dem::server
