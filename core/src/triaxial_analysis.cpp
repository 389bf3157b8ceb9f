#include "dem/triaxial_analysis.hpp"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>

#include "validate.hpp"

namespace dem {

namespace {

constexpr double kDeg = 180.0 / std::numbers::pi;

// Slope at x[b] of the least-squares quadratic through (x, y)[b, e) (at least 3 points), from the
// normal equations in u = (x - x[b]) / span, which keeps them well conditioned.
double tangent_at_start(const std::vector<double>& x, const std::vector<double>& y, std::size_t b, std::size_t e) {
  double span = 0.0;
  for (std::size_t k = b; k < e; ++k) span = std::max(span, std::abs(x[k] - x[b]));
  if (span <= 0.0) throw std::invalid_argument("eps1 does not change over the initial range of the curve");
  Eigen::Matrix3d a = Eigen::Matrix3d::Zero();
  Eigen::Vector3d rhs = Eigen::Vector3d::Zero();
  for (std::size_t k = b; k < e; ++k) {
    const double u = (x[k] - x[b]) / span;
    const Eigen::Vector3d row(1.0, u, u * u);
    a += row * row.transpose();
    rhs += y[k] * row;
  }
  return (a.inverse() * rhs)[1] / span;
}

// Least-squares slope of y against x over [b, e).
double slope(const std::vector<double>& x, const std::vector<double>& y, std::size_t b, std::size_t e) {
  double mx = 0.0, my = 0.0;
  for (std::size_t k = b; k < e; ++k) {
    mx += x[k];
    my += y[k];
  }
  const double n = static_cast<double>(e - b);
  mx /= n;
  my /= n;
  double sxy = 0.0, sxx = 0.0;
  for (std::size_t k = b; k < e; ++k) {
    sxy += (x[k] - mx) * (y[k] - my);
    sxx += (x[k] - mx) * (x[k] - mx);
  }
  return sxx > 0.0 ? sxy / sxx : 0.0;
}

}  // namespace

void TriaxialCurve::validate() const {
  const std::size_t n = eps1.size();
  if (eps_v.size() != n || sigma1.size() != n || sigma3.size() != n)
    throw std::invalid_argument("triaxial curve: eps1, eps_v, sigma1 and sigma3 must have the same length (" +
                                std::to_string(n) + ", " + std::to_string(eps_v.size()) + ", " +
                                std::to_string(sigma1.size()) + ", " + std::to_string(sigma3.size()) + ")");
  detail::require(n >= 5, "triaxial curve samples", static_cast<double>(n), ">= 5");
  for (std::size_t k = 0; k < n; ++k) {
    const std::string at = " at sample " + std::to_string(k);
    detail::require(std::isfinite(eps1[k]), "eps1" + at, eps1[k], "finite");
    detail::require(std::isfinite(eps_v[k]), "eps_v" + at, eps_v[k], "finite");
    detail::require(std::isfinite(sigma1[k]) && sigma1[k] >= 0.0, "sigma1 [Pa]" + at, sigma1[k], ">= 0 and finite");
    detail::require(std::isfinite(sigma3[k]) && sigma3[k] > 0.0, "sigma3 [Pa]" + at, sigma3[k], "> 0 and finite");
  }
  detail::require(eps1.back() > eps1.front(), "eps1 at the last sample", eps1.back(),
                  "> eps1 at the first sample (" + shown_number(eps1.front()) + ")");
}

double mobilised_friction_deg(double sigma1, double sigma3) {
  const double ratio = std::clamp((sigma1 - sigma3) / (sigma1 + sigma3), -1.0, 1.0);
  return std::asin(ratio) * kDeg;
}

double smoothed_stress_ratio(const TriaxialCurve& c, std::size_t k, int window) {
  const std::size_t n = c.eps1.size();
  const std::size_t half = static_cast<std::size_t>(window / 2);
  const std::size_t b = k >= half ? k - half : 0;
  const std::size_t e = std::min(n, k + half + 1);
  double ratio = 0.0;
  for (std::size_t j = b; j < e; ++j) ratio += (c.sigma1[j] - c.sigma3[j]) / (c.sigma1[j] + c.sigma3[j]);
  return ratio / static_cast<double>(e - b);
}

MacroParameters analyse_triaxial(const TriaxialCurve& c, const AnalysisOptions& o) {
  c.validate();
  detail::require(o.initial_fraction > 0.0 && o.initial_fraction <= 1.0, "initial_fraction", o.initial_fraction,
                  "(0, 1]");
  detail::require(o.smoothing_window >= 1 && o.smoothing_window % 2 == 1, "smoothing_window", o.smoothing_window,
                  "odd, >= 1");
  detail::require(o.critical_fraction > 0.0 && o.critical_fraction <= 1.0, "critical_fraction",
                  o.critical_fraction, "(0, 1]");
  detail::require(o.rate_window > 0.0 && std::isfinite(o.rate_window), "rate_window", o.rate_window, "> 0");
  const std::size_t n = c.eps1.size();
  MacroParameters m;

  std::vector<double> q(n);
  for (std::size_t k = 0; k < n; ++k) q[k] = c.sigma1[k] - c.sigma3[k];

  // E0 and nu0 over the initial range.
  const double q_peak = *std::max_element(q.begin(), q.end());
  std::size_t end = 0;
  while (end < n && q[end] < o.initial_fraction * q_peak) ++end;
  end = std::clamp<std::size_t>(end + 1, 4, n);
  m.E0 = tangent_at_start(c.eps1, q, 0, end);
  m.nu0 = 0.5 * (1.0 + tangent_at_start(c.eps1, c.eps_v, 0, end));

  // phi_peak from the smoothed stress ratio.
  double best = -1.0;
  for (std::size_t k = 0; k < n; ++k) {
    const double ratio = smoothed_stress_ratio(c, k, o.smoothing_window);
    if (ratio > best) {
      best = ratio;
      m.eps1_at_peak = c.eps1[k];
    }
  }
  m.phi_peak_deg = std::asin(std::clamp(best, -1.0, 1.0)) * kDeg;

  // phi_c over the last part of the strain range.
  const double threshold = c.eps1.back() - o.critical_fraction * (c.eps1.back() - c.eps1.front());
  double sum = 0.0;
  int count = 0;
  for (std::size_t k = 0; k < n; ++k)
    if (c.eps1[k] >= threshold) {
      sum += mobilised_friction_deg(c.sigma1[k], c.sigma3[k]);
      ++count;
    }
  m.phi_c_deg = sum / count;

  // psi from the largest dilation rate over sliding windows of axial strain.
  double max_rate = 0.0;
  for (std::size_t b = 0; b < n; ++b) {
    std::size_t e = b;
    while (e < n && c.eps1[e] - c.eps1[b] <= o.rate_window) ++e;
    if (e == n && c.eps1[n - 1] - c.eps1[b] < 0.99 * o.rate_window) break;  // windows cut by the end
    if (e - b < 3) continue;
    max_rate = std::max(max_rate, slope(c.eps1, c.eps_v, b, e));
  }
  m.psi_deg = std::asin(max_rate / (2.0 + max_rate)) * kDeg;
  return m;
}

}  // namespace dem
