#pragma once
// A job input outside what is allowed, as data: which field (the wire's name, "refd.sigma0_pa",
// "triaxial.cycles[0].at_strain", the same in every message), its value as shown and what is
// allowed. dem-server maps it to INVALID_ARGUMENT and demctl to its flag without reading the text.
#include <stdexcept>
#include <string>

namespace dem {

class InputError : public std::invalid_argument {
 public:
  /// what(): "FIELD = VALUE: allowed ALLOWED".
  InputError(std::string field, std::string value, std::string allowed);
  /// A refusal that is a description rather than a value: what() "FIELD: WHAT: allowed ALLOWED"
  /// ("packing: given for a sample job: allowed only for a triaxial job").
  static InputError described(std::string field, std::string what, std::string allowed);
  /// Any other wording, `message` whole (value and allowed still given for those who map them).
  InputError(std::string field, std::string value, std::string allowed, const std::string& message);

  const std::string& field() const noexcept { return field_; }
  const std::string& value() const noexcept { return value_; }
  const std::string& allowed() const noexcept { return allowed_; }

 private:
  std::string field_, value_, allowed_;
};

}  // namespace dem
