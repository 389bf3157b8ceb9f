#pragma once
// Material and numerical parameters of a DEM run, in SI units (DESIGN.md 3).
#include <string>

namespace dem {

struct Material {
  double contact_modulus = 800e6;  ///< E_c [Pa]: sphere normal stiffness k_n = E_c R (eq. 1)
  double stiffness_ratio = 0.1;    ///< alpha [-]: k_s = alpha k_n (eq. 2)
  double friction_deg = 19.0;      ///< phi_mu [deg]: Coulomb cap |F_s| <= tan(phi_mu) F_n (eq. 5)
  double density = 2650.0;         ///< rho [kg/m^3]
  double local_damping = 0.2;      ///< Cundall local non-viscous damping coefficient lambda [-], in [0, 1)

  // Upper bounds far above any granular material (diamond: E ~ 1e12 Pa; osmium: 22,600 kg/m^3) but
  // low enough that stiffnesses, masses and time steps stay finite (1e308 would overflow to inf).
  static constexpr double kMaxContactModulus = 1e13;  ///< [Pa]
  static constexpr double kMaxStiffnessRatio = 10.0;
  static constexpr double kMaxDensity = 1e6;  ///< [kg/m^3]
  /// Throws InputError naming the field ("material.contact_modulus_pa"), the value and the range.
  void validate() const;
  double friction_coefficient() const;  ///< tan(phi_mu)
};

}  // namespace dem
