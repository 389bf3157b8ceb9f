#pragma once
// Input checks that throw dem::InputError naming the field (its wire name), the value and the
// allowed range.
#include <cmath>
#include <string>

#include "dem/input_error.hpp"
#include "dem/text.hpp"

namespace dem::detail {

/// Throws InputError(field, VALUE, range) unless ok: "FIELD = VALUE: allowed RANGE".
inline void require(bool ok, const std::string& field, double value, const std::string& range) {
  if (!ok) throw InputError(field, shown_number(value), range);
}

inline void require_positive(const std::string& field, double v) {
  require(std::isfinite(v) && v > 0.0, field, v, "> 0 and finite");
}
inline void require_non_negative(const std::string& field, double v) {
  require(std::isfinite(v) && v >= 0.0, field, v, ">= 0 and finite");
}
/// A count of things (cycles, snapshots, path points): "FIELD = N WHAT: allowed at most MAX".
inline void require_count(const std::string& field, std::size_t n, const std::string& what, std::size_t max) {
  if (n > max) throw InputError(field, std::to_string(n) + " " + what, "at most " + std::to_string(max));
}

}  // namespace dem::detail
