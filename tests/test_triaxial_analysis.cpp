// Macro parameters of a triaxial test (paper 4.1) on synthetic curves with known answers.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <stdexcept>

#include "dem/triaxial_analysis.hpp"

namespace {

using dem::TriaxialCurve;

constexpr double kSigma3 = 100e3;  // [Pa]
constexpr double kDeg = 180.0 / std::numbers::pi;

// A curve sampled every `step` of axial strain up to `eps_max` (every `first_step` in the first 1%, as
// the triaxial protocol samples), with q(eps) and eps_v(eps) given.
template <class Q, class V>
TriaxialCurve make_curve(double eps_max, double step, Q q, V ev, double first_step = 0.0) {
  TriaxialCurve c;
  if (first_step <= 0.0) first_step = step;
  for (double e = 0.0; e <= eps_max + 1e-15; e += (e < 0.01 - 1e-15 ? first_step : step)) {
    c.eps1.push_back(e);
    c.eps_v.push_back(ev(e));
    c.sigma1.push_back(kSigma3 + q(e));
    c.sigma3.push_back(kSigma3);
  }
  return c;
}

// Deterministic noise in [-1, 1] (a fixed LCG, so the test is the same everywhere).
struct Noise {
  unsigned long long s = 12345;
  double operator()() {
    s = s * 6364136223846793005ULL + 1442695040888963407ULL;
    return static_cast<double>(s >> 11) / static_cast<double>(1ULL << 53) * 2.0 - 1.0;
  }
};

// A parabola rising to q_peak at eps_peak then flat; elastic contraction then dilation at rate d.
constexpr double kE0 = 80e6, kNu0 = 0.25, kQpeak = 300e3, kRate = 0.4;
const double kEpsPeak = 2.0 * kQpeak / kE0;  // 0.75%
double parabola_q(double e) {
  return e < kEpsPeak ? kE0 * e - kE0 * kE0 / (4.0 * kQpeak) * e * e : kQpeak;
}
double contract_then_dilate(double e) {
  const double e0 = 0.01;  // contraction until 1%, then dilation at d eps_v / d eps1 = kRate
  const double contract = -(1.0 - 2.0 * kNu0) * std::min(e, e0) + 10.0 * std::min(e, e0) * std::min(e, e0);
  return contract + (e > e0 ? kRate * (e - e0) : 0.0);
}

TEST(TriaxialAnalysis, InitialModulusAndPoissonRatioOfAQuadraticStartAreExact) {
  // Over the initial range (q <= 30% of the peak) q and eps_v are exact quadratics in eps1, which the
  // fit reproduces: E0 and nu0 to round-off (1e-9 relative).
  const TriaxialCurve c = make_curve(0.2, 1e-5, parabola_q, contract_then_dilate);
  const dem::MacroParameters m = dem::analyse_triaxial(c);
  EXPECT_NEAR(m.E0, kE0, 1e-9 * kE0);
  EXPECT_NEAR(m.nu0, kNu0, 1e-9);
}

TEST(TriaxialAnalysis, InitialModulusOfAHyperbolaWithinOnePercent) {
  // Duncan-Chang hyperbola q = eps / (1/E0 + eps/q_ult): the quadratic fit up to 10% of the peak
  // misses the cubic and higher terms (0.6% measured; 2.5% at a 20% range, 6% at 30%); bound 1%.
  const double qult = 400e3;
  const TriaxialCurve c = make_curve(
      0.2, 2e-5, [&](double e) { return e / (1.0 / kE0 + e / qult); }, [](double e) { return -0.5 * e; });
  const dem::MacroParameters m = dem::analyse_triaxial(c);
  std::printf("hyperbola: E0 = %.6g (exact %.6g), error %.3g\n", m.E0, kE0, m.E0 / kE0 - 1.0);
  EXPECT_NEAR(m.E0, kE0, 0.01 * kE0);
  EXPECT_NEAR(m.nu0, 0.25, 1e-9);  // eps_v = -0.5 eps1 -> nu0 = (1 - 0.5)/2
}

TEST(TriaxialAnalysis, PeakAndCriticalFrictionAngles) {
  // q rises to a peak of 300 kPa at 0.75% then softens linearly to 200 kPa at 10% and stays there:
  // phi_peak = asin(q_p / (q_p + 2 sigma3)), phi_c = asin(q_c / (q_c + 2 sigma3)), exactly on the flat
  // end (1e-9 deg); the peak through a 5-sample moving average sampled every 1e-5: within 0.01 deg.
  const double qc = 200e3;
  const auto q = [&](double e) {
    if (e < kEpsPeak) return parabola_q(e);
    if (e < 0.1) return kQpeak + (qc - kQpeak) * (e - kEpsPeak) / (0.1 - kEpsPeak);
    return qc;
  };
  const TriaxialCurve c = make_curve(0.2, 1e-5, q, contract_then_dilate);
  const dem::MacroParameters m = dem::analyse_triaxial(c);
  EXPECT_NEAR(m.phi_peak_deg, std::asin(kQpeak / (kQpeak + 2 * kSigma3)) * kDeg, 0.01);
  EXPECT_NEAR(m.eps1_at_peak, kEpsPeak, 1e-4);
  EXPECT_NEAR(m.phi_c_deg, std::asin(qc / (qc + 2 * kSigma3)) * kDeg, 1e-9);
  EXPECT_NEAR(dem::mobilised_friction_deg(3e5, 1e5), 30.0, 1e-12);  // sin 30 = 2/4
}

TEST(TriaxialAnalysis, DilatancyAngleFromTheLargestDilationRate) {
  // eps_v: contraction to 1%, then dilation at exactly 0.4 per unit eps1: sin psi = d / (2 + d).
  const TriaxialCurve c = make_curve(0.2, 1e-4, parabola_q, contract_then_dilate);
  const dem::MacroParameters m = dem::analyse_triaxial(c);
  EXPECT_NEAR(m.psi_deg, std::asin(kRate / (2.0 + kRate)) * kDeg, 1e-9);
  // A sample that only contracts has no dilatancy angle.
  const TriaxialCurve loose = make_curve(0.2, 1e-4, parabola_q, [](double e) { return -0.3 * e; });
  EXPECT_EQ(dem::analyse_triaxial(loose).psi_deg, 0.0);
}

TEST(TriaxialAnalysis, RobustToSampleNoise) {
  // 1% noise on q and 5e-6 on eps_v, samples every 1e-5 in the first 1% then every 1e-4: the angles
  // stay within 0.3 deg, E0 within 10% and nu0 within 0.05 (the initial fit spans ~38 samples).
  Noise noise;
  const double qc = 200e3;
  const auto q = [&](double e) {
    const double clean = e < kEpsPeak ? parabola_q(e) : (e < 0.1 ? kQpeak + (qc - kQpeak) * (e - kEpsPeak) / 0.0925 : qc);
    return clean * (1.0 + 0.01 * noise());
  };
  const TriaxialCurve c =
      make_curve(0.2, 1e-4, q, [&](double e) { return contract_then_dilate(e) + 5e-6 * noise(); }, 1e-5);
  const dem::MacroParameters m = dem::analyse_triaxial(c);
  std::printf("noisy: E0 %.4g nu0 %.4f phi_peak %.3f phi_c %.3f psi %.3f\n", m.E0, m.nu0, m.phi_peak_deg,
              m.phi_c_deg, m.psi_deg);
  EXPECT_NEAR(m.E0, kE0, 0.10 * kE0);
  EXPECT_NEAR(m.nu0, kNu0, 0.05);
  EXPECT_NEAR(m.phi_peak_deg, std::asin(kQpeak / (kQpeak + 2 * kSigma3)) * kDeg, 0.3);
  EXPECT_NEAR(m.phi_c_deg, std::asin(qc / (qc + 2 * kSigma3)) * kDeg, 0.3);
  EXPECT_NEAR(m.psi_deg, std::asin(kRate / (2.0 + kRate)) * kDeg, 0.3);
}

TEST(TriaxialAnalysis, BadCurvesAreRejectedWithTheFieldNamed) {
  const auto message = [](const TriaxialCurve& c) {
    try {
      dem::analyse_triaxial(c);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  TriaxialCurve c = make_curve(0.2, 1e-3, parabola_q, contract_then_dilate);
  TriaxialCurve shorter = c;
  shorter.eps_v.pop_back();
  EXPECT_NE(message(shorter).find("same length"), std::string::npos);
  TriaxialCurve nan = c;
  nan.sigma1[7] = std::nan("");
  EXPECT_NE(message(nan).find("sigma1 [Pa] at sample 7"), std::string::npos) << message(nan);
  TriaxialCurve tension = c;
  tension.sigma3[3] = -1.0;
  EXPECT_NE(message(tension).find("sigma3"), std::string::npos);
  TriaxialCurve tiny = make_curve(0.003, 1e-3, parabola_q, contract_then_dilate);
  EXPECT_NE(message(tiny).find("samples"), std::string::npos) << message(tiny);
  dem::AnalysisOptions even;
  even.smoothing_window = 4;
  EXPECT_THROW(dem::analyse_triaxial(c, even), std::invalid_argument);
}

}  // namespace
