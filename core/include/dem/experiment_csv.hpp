#pragma once
// Import of a laboratory drained triaxial test from CSV text: axial strain eps1, deviator q and
// volumetric strain eps_v, converted to our units and signs (DESIGN.md 4: strains as fractions,
// stresses in Pa, eps1 and stresses positive in compression, eps_v positive for DILATION).
//
// Accepted format (the user-facing spec):
//  - Text in UTF-8 (a leading byte-order mark is skipped); lines end in LF or CRLF.
//  - Blank lines are ignored. A line whose first non-blank character is '#' is a comment, except
//    the volumetric sign directive, anywhere in the file (usually above the header):
//        # eps_v positive: contraction        (or: dilation)
//    case-insensitive, eps_v spelled as any of its header names below, ':' or '='. Other comments
//    ("# eps_v is positive in contraction") are only comments.
//    A directive whose value is neither "dilation" nor "contraction", or two directives that
//    disagree, are errors.
//  - The first other line is the header. Its separator decides the file's: a tab if it has one,
//    else ';' if it has one, else ',' if it has one, else runs of spaces. Fields are trimmed of
//    blanks and of one pair of surrounding double quotes (no separators inside quotes).
//  - Header names, case-insensitive, a space inside a name read as '_', in any order:
//        eps1:  eps1, eps_1, e1, epsilon1, epsilon_1, axial_strain, ε1, ε_1
//        q:     q, deviator, deviatoric_stress, deviator_stress
//        eps_v: epsv, eps_v, ev, volumetric_strain, εv, ε_v, epsilon_v, epsilonv
//    Other columns (time, stage, ..., or unnamed) are ignored, values and all. Two columns for the
//    same quantity are an error.
//  - A name may end in a unit in brackets or parentheses: "eps1 [%]", "q (kPa)", "epsv [-]".
//    Strain units: "%" or "percent", "-" or "fraction". Stress units (case-insensitive): Pa, kPa,
//    MPa. With space separators, a "[unit]" or "(unit)" field right after a name belongs to it.
//    eps1 and eps_v have one strain unit: given on one of the two it applies to both; given
//    differently on the two, an error.
//  - Resolution of each unit and of the sign: the option if set, else the header, else the default
//    (percent, kPa, dilation positive). An option and a header that disagree are an error (the
//    message names both, with the command-line flags --strain-units, --stress-units and
//    --epsv-positive).
//  - Data rows: as many fields as the header; the used columns hold numbers in the C locale
//    ("1.5", "-2e-3", "+4"; not "1,5", not "nan" or "inf"), nothing else in the field.
//  - After conversion: at least 5 rows; every strain in (-1, 1); the first eps1 in [0, 0.01) (the
//    test starts at the origin); the last eps1 greater than the first (unload-reload cycles in
//    between are fine).
// Every error is a std::invalid_argument with a one-line message naming the file line (1-based;
// none for a file without a header), the column, the value and what is allowed.
#include <optional>
#include <string_view>
#include <vector>

#include "dem/triaxial_analysis.hpp"

namespace dem {

/// Unit of the strain columns: names "fraction" (also "-") and "percent" (also "%").
enum class StrainUnit { Fraction, Percent };
/// Unit of the deviator column: names "Pa", "kPa", "MPa" (case-insensitive).
enum class StressUnit { Pa, kPa, MPa };
/// Which sign of eps_v the file uses: names "dilation" (ours) and "contraction" (usual in labs).
enum class VolumetricSign { DilationPositive, ContractionPositive };

/// Each unset field is taken from the header, else the default noted.
struct ExperimentCsvOptions {
  std::optional<StrainUnit> strain_unit;          ///< default Percent
  std::optional<StressUnit> stress_unit;          ///< default kPa
  std::optional<VolumetricSign> volumetric_sign;  ///< default DilationPositive
};

/// An imported test in our units and signs, one entry per data row.
struct ExperimentCurve {
  std::vector<double> eps1;   ///< axial strain, compression positive [-]
  std::vector<double> q;      ///< deviator sigma1 - sigma3 [Pa]
  std::vector<double> eps_v;  ///< volumetric strain, DILATION positive [-]
  // What the file used, after resolution of options, header and defaults.
  StrainUnit strain_unit = StrainUnit::Percent;
  StressUnit stress_unit = StressUnit::kPa;
  VolumetricSign volumetric_sign = VolumetricSign::DilationPositive;

  /// A compression test, as calibration needs one: the first eps1 in [0, 0.01) (the test starts at
  /// the origin), the last above the first (eps1 increases overall; cycles may go back between), and
  /// q > 0 at some point (a deviator that never rises carries no E0, no phi). Throws
  /// std::invalid_argument naming the point (points[k]) and the rule.
  void validate() const;
  /// The curve for analyse_triaxial at constant confining stress sigma3 [Pa] (> 0 and finite):
  /// sigma1 = q + sigma3. Throws std::invalid_argument for a bad sigma3 or an invalid curve
  /// (validate() and TriaxialCurve::validate()).
  TriaxialCurve to_triaxial(double sigma3) const;
};

/// Parses CSV text (format above). Throws std::invalid_argument.
ExperimentCurve parse_experiment_csv(std::string_view text, const ExperimentCsvOptions& options = {});

/// The conditions an experimental test was run at: sigma3 in (0, kMaxExperimentSigma3] Pa and rd in
/// [0, 1]. Throws InputError naming the field as the wire does ("experiment.sigma3_pa", "experiment.rd").
void validate_experiment_conditions(double sigma3_pa, double rd);
inline constexpr double kMaxExperimentSigma3 = 1e9;  ///< [Pa]

/// Unit and sign names (surrounding blanks ignored, case-insensitive); nullopt if unknown.
std::optional<StrainUnit> strain_unit_from_name(std::string_view name);
std::optional<StressUnit> stress_unit_from_name(std::string_view name);
std::optional<VolumetricSign> volumetric_sign_from_name(std::string_view name);

/// Canonical names: "fraction", "percent"; "Pa", "kPa", "MPa"; "dilation", "contraction".
std::string_view strain_unit_name(StrainUnit unit);
std::string_view stress_unit_name(StressUnit unit);
std::string_view volumetric_sign_name(VolumetricSign sign);

}  // namespace dem
