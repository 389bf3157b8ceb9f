#pragma once
// Input checks that name the field, the value and the allowed range in the exception message.
#include <cmath>
#include <stdexcept>
#include <string>

#include "dem/text.hpp"

namespace dem::detail {

/// Throws std::invalid_argument("FIELD = VALUE: allowed RANGE") unless ok.
inline void require(bool ok, const std::string& field, double value, const std::string& range) {
  if (!ok) throw std::invalid_argument(field + " = " + shown_number(value) + ": allowed " + range);
}

inline void require_positive(const std::string& field, double v) {
  require(std::isfinite(v) && v > 0.0, field, v, "> 0 and finite");
}
inline void require_non_negative(const std::string& field, double v) {
  require(std::isfinite(v) && v >= 0.0, field, v, ">= 0 and finite");
}

}  // namespace dem::detail
