#pragma once
// A request the server refuses, with the gRPC status it maps to (status.hpp).
#include <cstddef>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>

#include "dem/input_error.hpp"
#include "dem/text.hpp"

namespace dem::server {

/// The one field a refusal is about, as data (dem.v1.FieldViolation): the field's wire name, its
/// value as shown and what is allowed.
struct FieldViolation {
  std::string field, value, allowed;
};

/// A request the server refuses; `code` says which gRPC status it means. A refusal of one field
/// also carries it as data (violation()), which the status details send beside the message.
class RequestError : public std::runtime_error {
 public:
  enum class Code { InvalidArgument, NotFound, FailedPrecondition, ResourceExhausted, AlreadyExists, PermissionDenied };
  RequestError(Code code, const std::string& what, std::optional<FieldViolation> violation = std::nullopt)
      : std::runtime_error(what), code_(code), violation_(std::move(violation)) {}
  Code code() const { return code_; }
  const std::optional<FieldViolation>& violation() const { return violation_; }
  /// The same request may pass later without any change (a quota that frees as jobs end).
  bool passes_later() const { return passes_later_; }
  RequestError& may_pass_later() {
    passes_later_ = true;
    return *this;
  }

 private:
  Code code_;
  std::optional<FieldViolation> violation_;
  bool passes_later_ = false;
};

/// INVALID_ARGUMENT; `what` names the field, the value and the allowed range.
inline RequestError invalid_argument(const std::string& what) {
  return RequestError(RequestError::Code::InvalidArgument, what);
}

/// INVALID_ARGUMENT for one field: the message "FIELD = VALUE: allowed ALLOWED", and the three as data.
inline RequestError invalid_field(const std::string& field, const std::string& value, const std::string& allowed) {
  return RequestError(RequestError::Code::InvalidArgument, field + " = " + value + ": allowed " + allowed,
                      FieldViolation{field, value, allowed});
}

/// INVALID_ARGUMENT for core's refusal of an input: its message (after `prefix`) and its field, value
/// and allowed range as data.
inline RequestError invalid_input(const dem::InputError& e, const std::string& prefix = {}) {
  return RequestError(RequestError::Code::InvalidArgument, prefix + e.what(),
                      FieldViolation{e.field(), e.value(), e.allowed()});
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
