#include "dem/material.hpp"

#include <cmath>
#include <numbers>

#include "validate.hpp"

namespace dem {

void Material::validate() const {
  using detail::require;
  detail::require_positive("contact_modulus [Pa]", contact_modulus);
  detail::require_positive("stiffness_ratio (alpha)", stiffness_ratio);
  require(std::isfinite(friction_deg) && friction_deg >= 0.0 && friction_deg < 90.0, "friction_deg (phi_mu)",
          friction_deg, "[0, 90)");
  detail::require_positive("density [kg/m^3]", density);
  require(std::isfinite(local_damping) && local_damping >= 0.0 && local_damping < 1.0, "local_damping",
          local_damping, "[0, 1)");
}

double Material::friction_coefficient() const { return std::tan(friction_deg * std::numbers::pi / 180.0); }

}  // namespace dem
