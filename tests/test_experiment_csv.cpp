// Import of laboratory triaxial curves from CSV (units, signs, format, errors) and the macro
// parameters of an imported curve against hand-computed values.
#include <gtest/gtest.h>

#include <algorithm>

#include <cmath>
#include <cstdio>
#include <numbers>
#include <stdexcept>
#include <string>

#include "dem/experiment_csv.hpp"

namespace {

using dem::ExperimentCsvOptions;
using dem::ExperimentCurve;
using dem::StrainUnit;
using dem::StressUnit;
using dem::VolumetricSign;

constexpr double kDeg = 180.0 / std::numbers::pi;

// The message of the std::invalid_argument that parsing throws, or "" if it does not throw.
std::string error_of(const std::string& text, const ExperimentCsvOptions& options = {}) {
  try {
    dem::parse_experiment_csv(text, options);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

bool contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

// Five rows in the lab's usual units: %, kPa, eps_v positive in contraction.
const std::string kLabRows =
    "0,0,0\n"
    "0.5,120.5,0.2\n"
    "1,200,0.1\n"
    "2,250,-0.3\n"
    "4,260,-1.5\n";

void expect_lab_rows(const ExperimentCurve& c) {
  const std::vector<double> eps1 = {0.0, 0.005, 0.01, 0.02, 0.04};
  const std::vector<double> q = {0.0, 120.5e3, 200e3, 250e3, 260e3};
  const std::vector<double> eps_v = {0.0, -0.002, -0.001, 0.003, 0.015};  // dilation positive
  ASSERT_EQ(c.eps1.size(), eps1.size());
  ASSERT_EQ(c.q.size(), q.size());
  ASSERT_EQ(c.eps_v.size(), eps_v.size());
  for (std::size_t k = 0; k < eps1.size(); ++k) {
    EXPECT_NEAR(c.eps1[k], eps1[k], 1e-12) << "row " << k;
    EXPECT_NEAR(c.q[k], q[k], 1e-12 * 260e3) << "row " << k;
    EXPECT_NEAR(c.eps_v[k], eps_v[k], 1e-12) << "row " << k;
  }
}

TEST(ExperimentCsv, UnitsAndSignAreConvertedToOurs) {
  const ExperimentCurve c =
      dem::parse_experiment_csv("# eps_v positive: contraction\neps1 [%],q [kPa],epsv [%]\n" + kLabRows);
  expect_lab_rows(c);
  EXPECT_EQ(c.strain_unit, StrainUnit::Percent);
  EXPECT_EQ(c.stress_unit, StressUnit::kPa);
  EXPECT_EQ(c.volumetric_sign, VolumetricSign::ContractionPositive);

  // The same through options alone, and through the defaults (percent, kPa) with the sign option.
  ExperimentCsvOptions o;
  o.strain_unit = StrainUnit::Percent;
  o.stress_unit = StressUnit::kPa;
  o.volumetric_sign = VolumetricSign::ContractionPositive;
  expect_lab_rows(dem::parse_experiment_csv("eps1,q,epsv\n" + kLabRows, o));
  ExperimentCsvOptions sign_only;
  sign_only.volumetric_sign = VolumetricSign::ContractionPositive;
  expect_lab_rows(dem::parse_experiment_csv("eps1,q,epsv\n" + kLabRows, sign_only));

  // Fractions, MPa and our own sign pass through unchanged but for the stress factor.
  const ExperimentCurve f = dem::parse_experiment_csv(
      "e1 [-],q (MPa),ev [-]\n0,0,0\n0.005,0.1205,-0.002\n0.01,0.2,-0.001\n0.02,0.25,0.003\n0.04,0.26,0.015\n");
  expect_lab_rows(f);
  EXPECT_EQ(f.strain_unit, StrainUnit::Fraction);
  EXPECT_EQ(f.stress_unit, StressUnit::MPa);
  EXPECT_EQ(f.volumetric_sign, VolumetricSign::DilationPositive);

  // sigma1 = q + sigma3 at constant sigma3.
  const dem::TriaxialCurve t = c.to_triaxial(100e3);
  ASSERT_EQ(t.sigma1.size(), 5u);
  EXPECT_DOUBLE_EQ(t.sigma1[1], 220.5e3);
  EXPECT_DOUBLE_EQ(t.sigma3[4], 100e3);
  EXPECT_EQ(t.eps_v, c.eps_v);
  EXPECT_THROW(c.to_triaxial(0.0), std::invalid_argument);
}

TEST(ExperimentCsv, HeaderUnitsAgainstOptions) {
  // The header's unit when no option is set (not the default kPa: 250 Pa stays 250).
  const ExperimentCurve h = dem::parse_experiment_csv("eps1 [%],q [Pa],epsv\n0,0,0\n1,250,0\n2,3,0\n3,4,0\n4,5,0\n");
  EXPECT_EQ(h.strain_unit, StrainUnit::Percent);
  EXPECT_EQ(h.stress_unit, StressUnit::Pa);
  EXPECT_NEAR(h.eps1[1], 0.01, 1e-15);
  EXPECT_EQ(h.q[1], 250.0);

  // The option where the header has no unit (fraction instead of the default percent).
  ExperimentCsvOptions fraction;
  fraction.strain_unit = StrainUnit::Fraction;
  const ExperimentCurve o = dem::parse_experiment_csv("eps1,q,epsv\n0,0,0\n0.01,250,0\n0.02,3,0\n0.03,4,0\n0.04,5,0\n",
                                                      fraction);
  EXPECT_EQ(o.strain_unit, StrainUnit::Fraction);
  EXPECT_EQ(o.eps1[1], 0.01);
  EXPECT_EQ(o.q[1], 250e3);  // default kPa

  // A unit on one strain column applies to the other: epsv is in percent too.
  const ExperimentCurve one = dem::parse_experiment_csv("eps1,q,epsv (%)\n0,0,0\n1,1,0.5\n2,1,0\n3,1,0\n4,1,0\n");
  EXPECT_NEAR(one.eps_v[1], 0.005, 1e-15);

  // Agreement is fine; disagreement names both.
  ExperimentCsvOptions percent;
  percent.strain_unit = StrainUnit::Percent;
  EXPECT_EQ(error_of("eps1 [%],q,epsv\n" + kLabRows, percent), "");
  const std::string strain = error_of("eps1 [%],q,epsv\n" + kLabRows, fraction);
  EXPECT_TRUE(contains(strain, "header says eps1 in percent but --strain-units says fraction")) << strain;
  ExperimentCsvOptions kpa;
  kpa.stress_unit = StressUnit::kPa;
  const std::string stress = error_of("eps1,q (MPa),epsv\n" + kLabRows, kpa);
  EXPECT_TRUE(contains(stress, "line 1: header says q in MPa but --stress-units says kPa")) << stress;
  ExperimentCsvOptions dilation;
  dilation.volumetric_sign = VolumetricSign::DilationPositive;
  const std::string sign = error_of("# comment\n# EpsV Positive: Contraction\neps1,q,epsv\n" + kLabRows, dilation);
  EXPECT_TRUE(contains(sign, "line 2: header says eps_v positive: contraction but --epsv-positive says dilation"))
      << sign;

  // Strain units that disagree within the header, and units that are not units of the column.
  const std::string mixed = error_of("eps1 [%],q,epsv [-]\n" + kLabRows);
  EXPECT_TRUE(contains(mixed, "\"eps1 [%]\" is in percent but column \"epsv [-]\" is in fraction")) << mixed;
  const std::string mm = error_of("eps1 [mm],q,epsv\n" + kLabRows);
  EXPECT_TRUE(contains(mm, "line 1, column \"eps1 [mm]\": unit \"mm\" is not a strain unit")) << mm;
  const std::string pct = error_of("eps1,q [%],epsv\n" + kLabRows);
  EXPECT_TRUE(contains(pct, "column \"q [%]\": unit \"%\" is not a stress unit (allowed: Pa, kPa, MPa)")) << pct;

  // The names the command line uses, both ways.
  EXPECT_EQ(dem::strain_unit_from_name(" % "), StrainUnit::Percent);
  EXPECT_EQ(dem::strain_unit_from_name("Fraction"), StrainUnit::Fraction);
  EXPECT_EQ(dem::stress_unit_from_name("mpa"), StressUnit::MPa);
  EXPECT_EQ(dem::volumetric_sign_from_name("contraction"), VolumetricSign::ContractionPositive);
  EXPECT_EQ(dem::stress_unit_from_name("psi"), std::nullopt);
  for (StressUnit u : {StressUnit::Pa, StressUnit::kPa, StressUnit::MPa})
    EXPECT_EQ(dem::stress_unit_from_name(dem::stress_unit_name(u)), u);
  for (StrainUnit u : {StrainUnit::Fraction, StrainUnit::Percent})
    EXPECT_EQ(dem::strain_unit_from_name(dem::strain_unit_name(u)), u);
  for (VolumetricSign s : {VolumetricSign::DilationPositive, VolumetricSign::ContractionPositive})
    EXPECT_EQ(dem::volumetric_sign_from_name(dem::volumetric_sign_name(s)), s);
}

TEST(ExperimentCsv, SeparatorsCommentsLineEndsAndColumnOrder) {
  const std::string directive = "# eps_v positive: contraction\n";
  const std::string comma = directive + "eps1 [%],q [kPa],epsv [%]\n" + kLabRows;
  expect_lab_rows(dem::parse_experiment_csv(comma));

  const std::string semicolon = directive +
                                "eps1 [%]; q [kPa]; epsv [%]\n0;0;0\n0.5;120.5;0.2\n1;200;0.1\n"
                                "2;250;-0.3\n4;260;-1.5\n";
  expect_lab_rows(dem::parse_experiment_csv(semicolon));

  const std::string tab = directive +
                          "axial strain [%]\tdeviator (kPa)\tvolumetric_strain [%]\n0\t0\t0\n0.5\t120.5\t0.2\n"
                          "1\t200\t0.1\n2\t250\t-0.3\n4\t260\t-1.5\n";
  expect_lab_rows(dem::parse_experiment_csv(tab));

  // Runs of spaces, with each unit a separate field after its name.
  const std::string spaces = directive +
                             "  eps1 [%]   q (kPa)  epsv [%]\n0 0 0\n 0.5   120.5  0.2\n1 200 0.1\n"
                             "2 250 -0.3\n4    260\t-1.5  \n";
  expect_lab_rows(dem::parse_experiment_csv(spaces));

  // BOM, CRLF, blank lines, comments between rows, quoted names, '+' signs, an exponent, extra
  // columns (one with text), the columns in another order and the directive after the header.
  const std::string messy =
      "\xEF\xBB\xBF# exported by the lab software\r\n\r\n"
      "\"time [s]\",\"EV [%]\",stage,\"Q [kPa]\",\"Eps_1 [%]\"\r\n"
      "0,0,consolidated,0,0\r\n"
      "# shearing starts\r\n"
      "10,+0.2,shear,120.5,0.5\r\n"
      "   \r\n"
      "20,0.1,shear,2e2,1\r\n"
      "30,-0.3,shear,250,2\r\n"
      "#  ev  positive = CONTRACTION\r\n"
      "40,-1.5,shear,260,4.0\r\n";
  const ExperimentCurve m = dem::parse_experiment_csv(messy);
  expect_lab_rows(m);
  EXPECT_EQ(m.volumetric_sign, VolumetricSign::ContractionPositive);

  // Greek names and a trailing separator (an empty, ignored column), no final line end.
  ExperimentCsvOptions contraction;
  contraction.volumetric_sign = VolumetricSign::ContractionPositive;
  expect_lab_rows(dem::parse_experiment_csv(
      "ε1 [%];q [kPa];εv [%];\n0;0;0;\n0.5;120.5;0.2;\n1;200;0.1;\n2;250;-0.3;\n4;260;-1.5;", contraction));
}

TEST(ExperimentCsv, BadFilesAreRejectedWithLineColumnAndValue) {
  const std::string header = "eps1 [%];q [kPa];epsv [%]\n";
  const std::string rows = "0;0;0\n0.5;100;0.1\n1;150;0.2\n";

  const std::string nan = error_of(header + rows + "2;12,5;0.1\n3;200;0\n");
  EXPECT_TRUE(contains(nan, "line 5, column \"q [kPa]\": \"12,5\" is not a number")) << nan;
  const std::string garbage = error_of(header + rows + "2;125;0.1x\n3;200;0\n");
  EXPECT_TRUE(contains(garbage, "line 5, column \"epsv [%]\": \"0.1x\" is not a number")) << garbage;
  const std::string empty = error_of(header + rows + "2;;0.1\n3;200;0\n");
  EXPECT_TRUE(contains(empty, "line 5, column \"q [kPa]\": \"\" is not a number")) << empty;
  const std::string inf = error_of(header + rows + "2;inf;0.1\n3;200;0\n");
  EXPECT_TRUE(contains(inf, "line 5, column \"q [kPa]\": \"inf\" is not a finite number")) << inf;
  const std::string huge = error_of(header + rows + "2;1e999;0.1\n3;200;0\n");
  EXPECT_TRUE(contains(huge, "\"1e999\" is not a finite number")) << huge;

  const std::string count = error_of(header + rows + "2;125\n3;200;0\n");
  EXPECT_TRUE(contains(count, "line 5: 2 fields but the header (line 1) has 3")) << count;

  const std::string missing = error_of("eps1 [%];q [kPa];volume\n" + rows + "2;1;0\n3;1;0\n");
  EXPECT_TRUE(contains(missing, "line 1: missing column for eps_v (one of: epsv, eps_v, ev, volumetric_strain"))
      << missing;
  // A wrong separator guess shows up as one long field in that message.
  const std::string one_field = error_of("eps1|q|epsv\n0|0|0\n");
  EXPECT_TRUE(contains(one_field, "missing column for eps1")) << one_field;
  EXPECT_TRUE(contains(one_field, "\"eps1|q|epsv\"")) << one_field;

  const std::string duplicate = error_of("eps1;q;epsv;e1 [%]\n0;0;0;0\n");
  EXPECT_TRUE(contains(duplicate, "line 1: duplicate column for eps1: \"eps1\" (field 1) and \"e1 [%]\" (field 4)"))
      << duplicate;

  const std::string few = error_of("# a comment\n" + header + rows + "2;1;0\n");
  EXPECT_TRUE(contains(few, "4 data rows (line 3 to 6): allowed at least 5")) << few;
  EXPECT_TRUE(contains(error_of(header), "no data rows after the header (line 1)")) << error_of(header);
  EXPECT_TRUE(contains(error_of("# only a comment\n\n"), "no header line")) << error_of("# only a comment\n");

  const std::string back = error_of(header + rows + "0.5;1;0\n0;1;0\n");
  EXPECT_TRUE(contains(back, "eps1 = 0 (percent) on line 6, the last data row: allowed > eps1 = 0 on line 2"))
      << back;
  const std::string late = error_of(header + "1.5;0;0\n2;1;0\n3;1;0\n4;1;0\n5;1;0\n");
  EXPECT_TRUE(contains(late, "eps1 = 1.5 (percent) on line 2, the first data row: allowed 0 <= eps1 < 1 (percent)"))
      << late;
  // An unload-reload cycle is fine.
  EXPECT_EQ(error_of(header + rows + "0.8;50;0.1\n2;160;0.2\n"), "");

  ExperimentCsvOptions fraction;
  fraction.strain_unit = StrainUnit::Fraction;
  const std::string range = error_of("eps1,q,epsv\n0,0,0\n1,1,0\n2,1,0\n5,1,0\n25,1,0\n", fraction);
  EXPECT_TRUE(contains(range, "eps1 = 1 (fraction) on line 3: allowed -1 < strain < 1; "
                              "is the file in percent (--strain-units percent)?"))
      << range;
  const std::string range_v = error_of("eps1,q,epsv\n0,0,0\n0.01,1,-3\n", fraction);
  EXPECT_TRUE(contains(range_v, "eps_v = -3 (fraction) on line 3: allowed -1 < strain < 1")) << range_v;
  const std::string range_pct = error_of(header + "0;0;0\n150;1;0\n");
  EXPECT_TRUE(contains(range_pct, "eps1 = 150 (percent) on line 3: allowed -100 < strain < 100 (percent)"))
      << range_pct;

  const std::string directive = error_of("# eps_v positive: compression\n" + header + rows);
  EXPECT_TRUE(contains(directive, "line 1: \"# eps_v positive: compression\": allowed eps_v positive: dilation or "
                                  "contraction"))
      << directive;
  const std::string two = error_of("# epsv positive: dilation\n# ev positive: contraction\n" + header + rows);
  EXPECT_TRUE(contains(two, "line 2: eps_v positive: contraction but line 1 says eps_v positive: dilation")) << two;
  // Other comments that mention the sign in passing are only comments.
  EXPECT_EQ(error_of("# note: eps_v is positive in contraction in our lab\n" + header + rows + "2;1;0\n3;1;0\n"), "");
}

// ---- macro parameters of an imported curve ----

// An analytic test written as the lab would: eps1 and eps_v in %, q in kPa, eps_v positive in
// CONTRACTION (said by the directive), at sigma3 = 100 kPa.
constexpr double kSigma3 = 100e3;    // [Pa]
constexpr double kE0 = 80e6;         // initial modulus [Pa]
constexpr double kQpeak = 300e3;     // peak deviator [Pa], reached at eps1 = 2 q_peak / E0 = 0.75%
constexpr double kQc = 200e3;        // critical-state deviator [Pa], from eps1 = 10% to the end (20%)
constexpr double kContract = 0.5;    // initial lab slope d eps_v_lab / d eps1 (contraction positive)
constexpr double kCurvature = 10.0;  // lab eps_v = kContract e - kCurvature e^2 up to e = 1%
constexpr double kDilation = 0.3;    // then dilation: lab eps_v falls at this rate per unit eps1
const double kEpsPeak = 2.0 * kQpeak / kE0;

// Deviator [Pa]: a parabola with slope E0 at the origin up to its vertex (the peak), then linear
// softening to q_c at 10%, then flat.
double lab_q(double e) {
  if (e < kEpsPeak) return kE0 * e - kE0 * kE0 / (4.0 * kQpeak) * e * e;
  if (e < 0.1) return kQpeak + (kQc - kQpeak) * (e - kEpsPeak) / (0.1 - kEpsPeak);
  return kQc;
}

// Volumetric strain [-], lab sign (contraction positive).
double lab_eps_v(double e) {
  const double e0 = 0.01;
  const double c = std::min(e, e0);
  return kContract * c - kCurvature * c * c - (e > e0 ? kDilation * (e - e0) : 0.0);
}

// Samples every 1e-5 up to 1% (the initial range spans ~40 of them) and every 1e-4 to 20%.
std::string lab_csv(bool with_directive) {
  std::string text = "# analytic drained test, sigma3 = 100 kPa\n";
  if (with_directive) text += "# eps_v positive: contraction\n";
  text += "eps1 [%],q [kPa],epsv [%]\n";
  char row[128];
  const auto add = [&](double e) {
    std::snprintf(row, sizeof row, "%.17g,%.17g,%.17g\n", 100.0 * e, lab_q(e) / 1e3, 100.0 * lab_eps_v(e));
    text += row;
  };
  for (int k = 0; k < 1000; ++k) add(k * 1e-5);
  for (int k = 100; k <= 2000; ++k) add(k * 1e-4);
  return text;
}

// What calibration can use (issue 23): a compression test from the origin, eps1 increasing overall
// (an unload-reload cycle may go back between), a deviator that rises somewhere.
TEST(ExperimentCurve, ACurveRunningBackwardsOrWithoutDeviatorIsRefused) {
  dem::ExperimentCurve c;
  for (int i = 0; i <= 10; ++i) {
    c.eps1.push_back(0.01 * i);
    c.q.push_back(1e5 * std::min(1.0, 20.0 * 0.01 * i));
    c.eps_v.push_back(0.0);
  }
  EXPECT_NO_THROW(c.validate());
  dem::ExperimentCurve cycle = c;  // back from 5 % to 3 %, then on
  cycle.eps1[6] = 0.03;
  EXPECT_NO_THROW(cycle.validate());
  const auto message = [](const dem::ExperimentCurve& x) {
    try {
      x.to_triaxial(100e3);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  dem::ExperimentCurve backwards = c;
  std::reverse(backwards.eps1.begin(), backwards.eps1.end());
  EXPECT_EQ(message(backwards), "points[0].eps1 = 0.1, the first: allowed 0 <= eps1 < 0.01 (the test starts at the origin)");
  dem::ExperimentCurve shrinking = c;
  for (std::size_t k = 0; k < shrinking.eps1.size(); ++k) shrinking.eps1[k] = 0.005 * static_cast<double>(10 - k) / 10.0;
  EXPECT_EQ(message(shrinking),
            "points[10].eps1 = 0, the last: allowed > 0.005 of points[0] (eps1 must increase overall, compression positive)");
  dem::ExperimentCurve flat = c;
  std::fill(flat.q.begin(), flat.q.end(), 0.0);
  EXPECT_EQ(message(flat), "q: <= 0 at every point: allowed a positive peak (a compression test)");
}

TEST(ExperimentCsv, MacroParametersOfAnImportedCurveMatchHandComputedValues) {
  const ExperimentCurve curve = dem::parse_experiment_csv(lab_csv(true));
  ASSERT_EQ(curve.eps1.size(), 2901u);
  const dem::MacroParameters m = dem::analyse_triaxial(curve.to_triaxial(kSigma3));
  std::printf("imported: E0 %.12g nu0 %.12f phi_peak %.9f phi_c %.12f psi %.12f at peak %.9g\n", m.E0, m.nu0,
              m.phi_peak_deg, m.phi_c_deg, m.psi_deg, m.eps1_at_peak);

  // By hand, with the analysis's definitions (core/src/triaxial_analysis.cpp):
  // E0 = dq/deps1 at the origin of q = E0 e - E0^2/(4 q_peak) e^2, which is E0; an exact quadratic
  // over the initial range, so the fit has only the round-off of 17-digit text and of the / 100.
  EXPECT_NEAR(m.E0, kE0, 1e-9 * kE0);
  // nu0 = (1 + s) / 2 with s = d eps_v / d eps1 at the origin in OUR sign (dilation positive):
  // s = -kContract, so nu0 = (1 - 0.5) / 2 = 0.25. Read in the lab sign it would be 0.75.
  const double nu0 = (1.0 - kContract) / 2.0;
  EXPECT_NEAR(m.nu0, nu0, 1e-9);
  // phi = asin(q / (sigma1 + sigma3)) = asin(q / (q + 2 sigma3)): asin(0.6) = 36.87 deg at the peak,
  // through a 5-sample moving average (2e-4 deg low, measured: the softening side is steep, about
  // 10 Pa per sample); the smoothed peak sits a sample or two before the vertex (bound 1e-4, as in
  // test_triaxial_analysis).
  EXPECT_NEAR(m.phi_peak_deg, std::asin(kQpeak / (kQpeak + 2.0 * kSigma3)) * kDeg, 1e-3);
  EXPECT_NEAR(m.eps1_at_peak, kEpsPeak, 1e-4);
  // phi_c: the mean over the last 20% of eps1 (16% to 20%), all on the plateau: asin(0.5) = 30 deg.
  EXPECT_NEAR(m.phi_c_deg, std::asin(kQc / (kQc + 2.0 * kSigma3)) * kDeg, 1e-9);
  // psi: sin psi = d / (2 + d), d the largest dilation rate in our sign: +kDilation on the linear
  // stretch (the contracting start has negative rates, so it cannot be the largest).
  EXPECT_NEAR(m.psi_deg, std::asin(kDilation / (2.0 + kDilation)) * kDeg, 1e-9);

  // The same file without the directive is read dilation positive (our default): nu0 and psi then
  // come out wrong, which shows that the checks above do see the sign conversion.
  const ExperimentCurve unsigned_curve = dem::parse_experiment_csv(lab_csv(false));
  const dem::MacroParameters wrong = dem::analyse_triaxial(unsigned_curve.to_triaxial(kSigma3));
  EXPECT_GT(std::abs(wrong.nu0 - nu0), 0.4);
  EXPECT_GT(std::abs(wrong.psi_deg - m.psi_deg), 1.0);
}

}  // namespace
