#include "dem/material.hpp"

#include <cmath>
#include <numbers>

#include "validate.hpp"

namespace dem {

namespace {
constexpr double kMaxContactModulus = 1e13;  // [Pa]
constexpr double kMaxStiffnessRatio = 10.0;
constexpr double kMaxDensity = 1e6;  // [kg/m^3]
}  // namespace

void Material::validate() const {
  using detail::require;
  // Upper bounds far above any granular material (diamond: E ~ 1e12 Pa; osmium: 22,600 kg/m^3) but
  // low enough that stiffnesses, masses and time steps stay finite (1e308 would overflow to inf).
  require(std::isfinite(contact_modulus) && contact_modulus > 0.0 && contact_modulus <= kMaxContactModulus,
          "contact_modulus [Pa]", contact_modulus, "(0, 1e13]");
  require(std::isfinite(stiffness_ratio) && stiffness_ratio > 0.0 && stiffness_ratio <= kMaxStiffnessRatio,
          "stiffness_ratio (alpha)", stiffness_ratio, "(0, 10]");
  require(std::isfinite(friction_deg) && friction_deg >= 0.0 && friction_deg < 90.0, "friction_deg (phi_mu)",
          friction_deg, "[0, 90)");
  require(std::isfinite(density) && density > 0.0 && density <= kMaxDensity, "density [kg/m^3]", density,
          "(0, 1e6]");
  require(std::isfinite(local_damping) && local_damping >= 0.0 && local_damping < 1.0, "local_damping",
          local_damping, "[0, 1)");
}

double Material::friction_coefficient() const { return std::tan(friction_deg * std::numbers::pi / 180.0); }

}  // namespace dem
