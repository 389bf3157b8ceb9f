#include "dem/input_error.hpp"

#include <utility>

namespace dem {

InputError::InputError(std::string field, std::string value, std::string allowed, const std::string& message)
    : std::invalid_argument(message), field_(std::move(field)), value_(std::move(value)), allowed_(std::move(allowed)) {}

InputError::InputError(std::string field, std::string value, std::string allowed)
    : InputError(field, value, allowed, field + " = " + value + ": allowed " + allowed) {}

InputError InputError::described(std::string field, std::string what, std::string allowed) {
  const std::string message = field + ": " + what + ": allowed " + allowed;
  return InputError(std::move(field), std::move(what), std::move(allowed), message);
}

}  // namespace dem
