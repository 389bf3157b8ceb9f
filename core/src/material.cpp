#include "dem/material.hpp"

#include <cmath>
#include <numbers>

#include "validate.hpp"

namespace dem {

void Material::validate() const {
  using detail::require;
  require(std::isfinite(contact_modulus) && contact_modulus > 0.0 && contact_modulus <= kMaxContactModulus,
          "material.contact_modulus_pa", contact_modulus, "(0, 1e13]");
  require(std::isfinite(stiffness_ratio) && stiffness_ratio > 0.0 && stiffness_ratio <= kMaxStiffnessRatio,
          "material.stiffness_ratio", stiffness_ratio, "(0, " + shown_number(kMaxStiffnessRatio) + "]");
  require(std::isfinite(friction_deg) && friction_deg >= 0.0 && friction_deg < 90.0, "material.friction_deg",
          friction_deg, "[0, 90)");
  require(std::isfinite(density) && density > 0.0 && density <= kMaxDensity, "material.density_kg_per_m3", density,
          "(0, 1e6]");
  require(std::isfinite(local_damping) && local_damping >= 0.0 && local_damping < 1.0, "material.local_damping",
          local_damping, "[0, 1)");
}

double Material::friction_coefficient() const { return std::tan(friction_deg * std::numbers::pi / 180.0); }

}  // namespace dem
