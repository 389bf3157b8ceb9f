#pragma once
// Macroscopic parameters of a drained triaxial compression test (paper 4.1), from its samples.
//
// Conventions (DESIGN.md 4): stresses and eps1 positive in compression; q = sigma1 - sigma3 (eq. 9);
// eps_v positive for DILATION. All strains are fractions, stresses in Pa, angles in degrees.
//
// Definitions, chosen to be robust to the noise of DEM samples:
//  - E0, initial modulus [Pa]: the tangent dq/deps1 at the first sample, from a least-squares
//    quadratic in eps1 fitted over the initial range: the samples from the start up to the first one
//    where q reaches `initial_fraction` (default 10%) of its peak (at least 4 samples). The quadratic
//    absorbs the curvature that a straight line would turn into a too-low modulus; at constant sigma3
//    this is the Young modulus dsigma1/deps1.
//  - nu0, initial Poisson ratio: from the tangent s = d eps_v / d eps1 at the first sample, fitted the
//    same way: with eps_v = -(eps1 + 2 eps3), nu0 = -d eps3/d eps1 = (1 + s) / 2.
//  - phi_peak: the largest mobilised friction angle asin(q / (sigma1 + sigma3)), the stress ratio first
//    smoothed by a centred moving average over `smoothing_window` samples.
//  - phi_c, critical-state friction angle: the mean mobilised angle over the last `critical_fraction`
//    (default 20%) of the axial strain range (the paper's critical state near eps1 = 20%).
//  - psi, dilatancy angle: sin psi = d / (2 + d) with d the largest dilation rate d eps_v / d eps1,
//    d estimated by least squares over a sliding window of `rate_window` of axial strain (default 1%).
//    (Triaxial form of sin psi = -deps_v^c / (2 deps1 - deps_v^c) with eps_v^c = -eps_v.)
#include <cstddef>
#include <string>
#include <vector>

namespace dem {

struct TriaxialCurve {
  std::vector<double> eps1;    ///< axial strain, compression positive [-]
  std::vector<double> eps_v;   ///< volumetric strain, DILATION positive [-]
  std::vector<double> sigma1;  ///< axial stress, compression positive [Pa]
  std::vector<double> sigma3;  ///< lateral stress, compression positive [Pa]
  /// Throws std::invalid_argument for unequal lengths, fewer than 5 samples, non-finite values,
  /// non-positive sigma3 or eps1 not increasing overall.
  void validate() const;
};

struct AnalysisOptions {
  double initial_fraction = 0.1;   ///< E0 / nu0 range: up to q = this fraction of the peak q
  int smoothing_window = 5;        ///< samples in the moving average for phi_peak (odd, >= 1)
  double critical_fraction = 0.2;  ///< phi_c: last fraction of the eps1 range
  double rate_window = 0.01;       ///< psi: axial-strain window of the dilation-rate fit [-]
};

struct MacroParameters {
  double E0 = 0.0;            ///< [Pa]
  double nu0 = 0.0;           ///< [-]
  double phi_peak_deg = 0.0;  ///< [deg]
  double phi_c_deg = 0.0;     ///< [deg]
  double psi_deg = 0.0;       ///< [deg]; 0 for a sample that never dilates
  double eps1_at_peak = 0.0;  ///< axial strain at phi_peak [-]
};

/// Mobilised friction angle asin(q / (sigma1 + sigma3)) [deg].
double mobilised_friction_deg(double sigma1, double sigma3);

/// The stress ratio q / (sigma1 + sigma3) at sample k, averaged over the centred window of `window`
/// samples (odd), clipped at the curve's ends: what phi_peak maximises. It depends only on the samples
/// k - window/2 .. k + window/2, so on a prefix of a curve that holds them it is already final
/// (the early-stop rule, dem/early_stop.hpp, relies on this).
double smoothed_stress_ratio(const TriaxialCurve& curve, std::size_t k, int window);

/// The five macro parameters of a test (definitions above).
MacroParameters analyse_triaxial(const TriaxialCurve& curve, const AnalysisOptions& options = {});

}  // namespace dem
