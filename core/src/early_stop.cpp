// The early-stop rule (dem/early_stop.hpp has the reasoning per step).
#include "dem/early_stop.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <stdexcept>

namespace dem::calibration {

namespace {

constexpr double kDeg = 180.0 / std::numbers::pi;

std::string fixed(double v, int digits) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.*f", digits, v);
  return buf;
}

/// Step (d): the first sample whose smoothed stress ratio is final on this prefix and above the
/// limit. The angle is computed as analyse_triaxial computes phi_peak (asin of the clamped ratio), so
/// the final phi_peak, the largest of these, is at least this bound exactly.
std::optional<EarlyStop> friction_stop(double limit, const TriaxialCurve& c, const AnalysisOptions& o) {
  const std::size_t n = c.eps1.size();
  const std::size_t half = static_cast<std::size_t>(o.smoothing_window / 2);
  for (std::size_t k = 0; k + half < n; ++k) {  // k + half < n: the window is inside the prefix
    const double phi = std::asin(std::clamp(smoothed_stress_ratio(c, k, o.smoothing_window), -1.0, 1.0)) * kDeg;
    if (phi > limit) {
      EarlyStop s;
      s.step = Step::Friction;
      s.bound = phi;
      s.limit = limit;
      s.samples = k + half + 1;
      s.eps1 = c.eps1[k + half];
      return s;
    }
  }
  return std::nullopt;
}

}  // namespace

std::string describe(const EarlyStop& s) {
  const std::string what = s.replicates > 1 ? "the mean phi_peak of " + std::to_string(s.replicates) + " replicates"
                                            : std::string("phi_peak");
  return what + " >= " + fixed(s.bound, 2) + " deg by eps1 = " + fixed(100.0 * s.eps1, 2) +
         " %: above target + tolerance " + fixed(s.limit, 2) + " deg";
}

bool can_stop_early(Step step) { return step == Step::Friction; }

std::optional<EarlyStop> early_stop(Step step, const Targets& targets, const Settings& settings,
                                    const TriaxialCurve& c, const AnalysisOptions& options) {
  const std::size_t n = c.eps1.size();
  if (c.eps_v.size() != n || c.sigma1.size() != n || c.sigma3.size() != n)
    throw std::invalid_argument("early stop: the partial curve's eps1, eps_v, sigma1 and sigma3 differ in length (" +
                                std::to_string(n) + ", " + std::to_string(c.eps_v.size()) + ", " +
                                std::to_string(c.sigma1.size()) + ", " + std::to_string(c.sigma3.size()) + ")");
  switch (step) {
    case Step::Friction:
      return friction_stop(targets.phi_peak_deg + settings.tolerance_phi_peak_deg, c, options);
    case Step::Angularity:      // phi_c: the end of the curve
    case Step::StiffnessRatio:  // nu0, E0: a window that the final peak of q sets
    case Step::ContactModulus:
      return std::nullopt;
  }
  return std::nullopt;
}

std::optional<EarlyStop> candidate_early_stop(const std::vector<ReplicateProgress>& replicates) {
  std::optional<EarlyStop> out;
  double sum = 0.0;
  int fired = 0;
  for (const ReplicateProgress& r : replicates) {
    if (r.ended_without_result) continue;
    if (!r.verdict) return std::nullopt;  // still running below the limit, or done without firing
    if (!out) out = *r.verdict;
    sum += r.verdict->bound;
    ++fired;
    out->eps1 = std::max(out->eps1, r.verdict->eps1);
    out->samples = std::max(out->samples, r.verdict->samples);
  }
  if (!out) return std::nullopt;
  out->bound = sum / fired;
  out->replicates = fired;
  return out;
}

}  // namespace dem::calibration
