#include "dem/experiment_csv.hpp"

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <stdexcept>
#include <string>
#include <system_error>

#include "validate.hpp"

namespace dem {

namespace {

constexpr std::string_view kBlanks = " \t";
constexpr std::size_t kShown = 40;  // characters of a bad value quoted in a message: lines may be huge

std::string_view trim(std::string_view s) {
  const std::size_t b = s.find_first_not_of(kBlanks);
  if (b == std::string_view::npos) return {};
  return s.substr(b, s.find_last_not_of(kBlanks) - b + 1);
}

std::string lower_ascii(std::string_view s) {
  std::string out(s);
  for (char& c : out)
    if (c >= 'A' && c <= 'Z') c = static_cast<char>(c - 'A' + 'a');
  return out;
}

// "name" as a message shows it, cut short so that a megabyte line gives a one-line message.
std::string quoted(std::string_view s) {
  // Appended piece by piece: "\"" + std::string(...) trips a false -Wrestrict in GCC 12.
  std::string out(1, '"');
  out.append(s.substr(0, kShown));
  if (s.size() > kShown) out.append("...");
  out.push_back('"');
  return out;
}

std::string on_line(long line) { return "line " + std::to_string(line); }

// ---- the three quantities and their header names ----

enum Quantity : std::size_t { kEps1 = 0, kQ = 1, kEpsV = 2 };
constexpr std::size_t kQuantities = 3;
constexpr std::array<std::string_view, kQuantities> kQuantityName = {"eps1", "q", "eps_v"};

// The first names of each list are the ones the messages promise; order matters only for them.
constexpr std::array<std::string_view, 8> kEps1Names = {"eps1",      "eps_1",        "e1", "epsilon1",
                                                        "epsilon_1", "axial_strain", "ε1", "ε_1"};
constexpr std::array<std::string_view, 4> kQNames = {"q", "deviator", "deviatoric_stress", "deviator_stress"};
constexpr std::array<std::string_view, 8> kEpsVNames = {"epsv", "eps_v", "ev",        "volumetric_strain",
                                                        "εv",   "ε_v",   "epsilon_v", "epsilonv"};

template <std::size_t N>
bool one_of(const std::array<std::string_view, N>& names, std::string_view name) {
  for (std::string_view n : names)
    if (n == name) return true;
  return false;
}

template <std::size_t N>
std::string list(const std::array<std::string_view, N>& names) {
  std::string out;
  for (std::string_view n : names) out += (out.empty() ? "" : ", ") + std::string(n);
  return out;
}

std::string names_of(Quantity q) {
  if (q == kEps1) return list(kEps1Names);
  if (q == kQ) return list(kQNames);
  return list(kEpsVNames);
}

// Lower case, blanks inside read as '_', so "Axial strain" and "axial_strain" are one name.
std::string normalised_name(std::string_view s) {
  std::string out;
  bool blank = false;
  for (char c : lower_ascii(trim(s))) {
    if (c == ' ' || c == '\t') {
      blank = true;
      continue;
    }
    if (blank) out += '_';
    blank = false;
    out += c;
  }
  return out;
}

std::optional<Quantity> quantity_of(std::string_view base) {
  const std::string n = normalised_name(base);
  if (one_of(kEps1Names, n)) return kEps1;
  if (one_of(kQNames, n)) return kQ;
  if (one_of(kEpsVNames, n)) return kEpsV;
  return std::nullopt;
}

// ---- lines, separators, fields ----

struct Line {
  long number;            // 1-based, of the file
  std::string_view text;  // without the line end, trimmed
};

std::vector<Line> split_lines(std::string_view text) {
  constexpr std::string_view kBom = "\xEF\xBB\xBF";
  if (text.substr(0, kBom.size()) == kBom) text.remove_prefix(kBom.size());
  std::vector<Line> lines;
  long number = 0;
  while (!text.empty()) {
    const std::size_t end = text.find('\n');
    std::string_view line = text.substr(0, end);
    text = end == std::string_view::npos ? std::string_view{} : text.substr(end + 1);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    lines.push_back({++number, trim(line)});
  }
  return lines;
}

// ' ' stands for runs of blanks.
char detect_separator(std::string_view header) {
  for (char c : {'\t', ';', ','})
    if (header.find(c) != std::string_view::npos) return c;
  return ' ';
}

std::string describe(char separator) {
  if (separator == '\t') return "tab";
  if (separator == ' ') return "spaces";
  return std::string("'") + separator + "'";
}

std::string_view unquoted(std::string_view field) {
  field = trim(field);
  if (field.size() >= 2 && field.front() == '"' && field.back() == '"') field = trim(field.substr(1, field.size() - 2));
  return field;
}

std::vector<std::string_view> split_fields(std::string_view line, char separator) {
  std::vector<std::string_view> fields;
  if (separator == ' ') {
    std::size_t b = line.find_first_not_of(kBlanks);
    while (b != std::string_view::npos) {
      const std::size_t e = line.find_first_of(kBlanks, b);
      fields.push_back(unquoted(line.substr(b, e == std::string_view::npos ? e : e - b)));
      b = line.find_first_not_of(kBlanks, e);
    }
    return fields;
  }
  std::size_t b = 0;
  for (;;) {
    const std::size_t e = line.find(separator, b);
    fields.push_back(unquoted(line.substr(b, e == std::string_view::npos ? e : e - b)));
    if (e == std::string_view::npos) return fields;
    b = e + 1;
  }
}

// ---- numbers ----

enum class NumberError { None, NotANumber, NotFinite };

// Strict: the whole field is one number in the C locale (from_chars ignores the locale), so "1,5"
// or "0.1abc" are errors instead of silently read as 1 or 0.1.
NumberError parse_number(std::string_view s, double& value) {
  // from_chars refuses a leading '+', which some lab software writes.
  if (s.size() >= 2 && s.front() == '+' && s[1] != '+' && s[1] != '-') s.remove_prefix(1);
  if (s.empty()) return NumberError::NotANumber;
  const char* end = s.data() + s.size();
  const auto [ptr, ec] = std::from_chars(s.data(), end, value);
  if (ptr != end) return NumberError::NotANumber;
  if (ec == std::errc::result_out_of_range) return NumberError::NotFinite;
  if (ec != std::errc()) return NumberError::NotANumber;
  return std::isfinite(value) ? NumberError::None : NumberError::NotFinite;  // "inf", "nan"
}

// ---- header ----

struct Column {
  std::size_t field = 0;
  std::string label;                // as written, for messages
  std::optional<std::string> unit;  // inside [] or (), trimmed
};

struct Header {
  long line = 0;
  char separator = ',';
  std::size_t fields = 0;
  std::array<Column, kQuantities> columns;
};

// Splits "q [kPa]" into "q" and "kPa"; a name without a trailing bracket has no unit.
std::pair<std::string_view, std::optional<std::string>> split_unit(std::string_view label) {
  if (label.empty() || (label.back() != ']' && label.back() != ')')) return {label, std::nullopt};
  const std::size_t open = label.rfind(label.back() == ']' ? '[' : '(');
  if (open == std::string_view::npos) return {label, std::nullopt};
  return {trim(label.substr(0, open)), std::string(trim(label.substr(open + 1, label.size() - open - 2)))};
}

// With blank separators "eps1 [%]" arrives as two fields: the unit belongs to the name before it.
void join_units(std::vector<std::string_view>& fields, std::string_view line) {
  std::vector<std::string_view> joined;
  for (std::string_view f : fields) {
    if (!joined.empty() && !f.empty() && (f.front() == '[' || f.front() == '(')) {
      const char* b = joined.back().data();
      joined.back() = line.substr(static_cast<std::size_t>(b - line.data()),
                                  static_cast<std::size_t>(f.data() + f.size() - b));
    } else {
      joined.push_back(f);
    }
  }
  fields = joined;
}

Header parse_header(const Line& line) {
  Header h;
  h.line = line.number;
  h.separator = detect_separator(line.text);
  std::vector<std::string_view> fields = split_fields(line.text, h.separator);
  if (h.separator == ' ') join_units(fields, line.text);
  h.fields = fields.size();
  std::array<bool, kQuantities> found{};
  for (std::size_t i = 0; i < fields.size(); ++i) {
    auto [base, unit] = split_unit(fields[i]);
    const std::optional<Quantity> q = quantity_of(base);
    if (!q) continue;  // another column: ignored
    if (found[*q])
      throw std::invalid_argument(on_line(line.number) + ": duplicate column for " + std::string(kQuantityName[*q]) +
                                  ": " + quoted(h.columns[*q].label) + " (field " +
                                  std::to_string(h.columns[*q].field + 1) + ") and " + quoted(fields[i]) +
                                  " (field " + std::to_string(i + 1) + ")");
    found[*q] = true;
    h.columns[*q] = {i, std::string(fields[i]), unit};
  }
  for (std::size_t q = 0; q < kQuantities; ++q)
    if (!found[q]) {
      std::string seen;
      for (std::string_view f : fields) seen += (seen.empty() ? "" : ", ") + quoted(f);
      throw std::invalid_argument(on_line(line.number) + ": missing column for " + std::string(kQuantityName[q]) +
                                  " (one of: " + names_of(static_cast<Quantity>(q)) + "); header fields with " +
                                  describe(h.separator) + " as separator: " + seen);
    }
  return h;
}

// ---- units and signs: header, options, defaults ----

std::optional<StrainUnit> header_strain_unit(const Header& h, std::string& from) {
  std::optional<StrainUnit> unit;
  for (Quantity q : {kEps1, kEpsV}) {
    const Column& c = h.columns[q];
    if (!c.unit) continue;
    const std::optional<StrainUnit> u = strain_unit_from_name(*c.unit);
    if (!u)
      throw std::invalid_argument(on_line(h.line) + ", column " + quoted(c.label) + ": unit " + quoted(*c.unit) +
                                  " is not a strain unit (allowed: %, percent, -, fraction)");
    if (unit && *unit != *u)
      throw std::invalid_argument(on_line(h.line) + ": column " + quoted(h.columns[kEps1].label) + " is in " +
                                  std::string(strain_unit_name(*unit)) + " but column " + quoted(c.label) +
                                  " is in " + std::string(strain_unit_name(*u)) +
                                  ": eps1 and eps_v must have the same unit");
    if (!unit) from = kQuantityName[q];
    unit = u;
  }
  return unit;
}

std::optional<StressUnit> header_stress_unit(const Header& h) {
  const Column& c = h.columns[kQ];
  if (!c.unit) return std::nullopt;
  const std::optional<StressUnit> u = stress_unit_from_name(*c.unit);
  if (!u)
    throw std::invalid_argument(on_line(h.line) + ", column " + quoted(c.label) + ": unit " + quoted(*c.unit) +
                                " is not a stress unit (allowed: Pa, kPa, MPa)");
  return u;
}

// The option if set, else the header's, else the default; an option and a header that disagree
// are a mistake in one of them, which we cannot tell apart, so both are named.
template <class T, class Name>
T resolve(std::optional<T> option, std::optional<T> header, T fallback, Name name, const std::string& header_says,
          std::string_view flag) {
  if (option && header && *option != *header)
    throw std::invalid_argument(header_says + std::string(name(*header)) + " but " + std::string(flag) + " says " +
                                std::string(name(*option)));
  return option ? *option : header ? *header : fallback;
}

// The sign directive "# eps_v positive: contraction" of a comment line; nullopt for other comments.
std::optional<VolumetricSign> parse_directive(const Line& line) {
  const std::string body = lower_ascii(trim(line.text.substr(1)));
  const std::size_t colon = body.find_first_of(":=");
  if (colon == std::string::npos) return std::nullopt;
  const std::string_view left = trim(std::string_view(body).substr(0, colon));
  constexpr std::string_view kPositive = "positive";
  if (left.size() <= kPositive.size() || left.substr(left.size() - kPositive.size()) != kPositive) return std::nullopt;
  if (quantity_of(left.substr(0, left.size() - kPositive.size())) != kEpsV) return std::nullopt;
  const std::optional<VolumetricSign> sign = volumetric_sign_from_name(std::string_view(body).substr(colon + 1));
  if (!sign)
    throw std::invalid_argument(on_line(line.number) + ": " + quoted(line.text) +
                                ": allowed eps_v positive: dilation or contraction");
  return sign;
}

// ---- data ----

struct Row {
  long line = 0;
  std::array<double, kQuantities> value{};  // in our units; eps_v still in the file's sign
  std::string_view eps1_text;               // as written, for messages
};

double strain_factor(StrainUnit u) { return u == StrainUnit::Percent ? 100.0 : 1.0; }
double stress_factor(StressUnit u) { return u == StressUnit::MPa ? 1e6 : u == StressUnit::kPa ? 1e3 : 1.0; }

// A strain of 20 as a fraction is almost surely 20%: the message says how to read it so.
void check_strain(Quantity q, double strain, std::string_view text, long line, StrainUnit unit) {
  if (strain > -1.0 && strain < 1.0) return;
  std::string msg = std::string(kQuantityName[q]) + " = " + std::string(text.substr(0, kShown)) + " (" +
                    std::string(strain_unit_name(unit)) + ") on " + on_line(line);
  if (unit == StrainUnit::Fraction) {
    msg += ": allowed -1 < strain < 1";
    if (std::abs(strain) < 100.0) msg += "; is the file in percent (--strain-units percent)?";
  } else {
    msg += ": allowed -100 < strain < 100 (percent)";
  }
  throw std::invalid_argument(msg);
}

Row parse_row(const Line& line, const Header& h, StrainUnit strain_unit, StressUnit stress_unit) {
  const std::vector<std::string_view> fields = split_fields(line.text, h.separator);
  if (fields.size() != h.fields)
    throw std::invalid_argument(on_line(line.number) + ": " + std::to_string(fields.size()) +
                                " fields but the header (" + on_line(h.line) + ") has " + std::to_string(h.fields) +
                                ", separated by " + describe(h.separator));
  Row row;
  row.line = line.number;
  for (Quantity q : {kEps1, kQ, kEpsV}) {
    const std::string_view text = fields[h.columns[q].field];
    double v = 0.0;
    const NumberError err = parse_number(text, v);
    if (err != NumberError::None)
      throw std::invalid_argument(on_line(line.number) + ", column " + quoted(h.columns[q].label) + ": " +
                                  quoted(text) +
                                  (err == NumberError::NotANumber ? " is not a number" : " is not a finite number"));
    if (q == kQ) {
      row.value[q] = v * stress_factor(stress_unit);
    } else {
      // Division by 100 is correctly rounded (1.5 / 100 is the double nearest 0.015; 1.5 * 0.01 is not).
      row.value[q] = v / strain_factor(strain_unit);
      check_strain(q, row.value[q], text, line.number, strain_unit);
    }
    if (q == kEps1) row.eps1_text = text;
  }
  return row;
}

void check_rows(const std::vector<Row>& rows, const Header& h, StrainUnit unit) {
  if (rows.size() < 5)
    throw std::invalid_argument(
        (rows.empty() ? "no data rows after the header (" + on_line(h.line) + ")"
                      : std::to_string(rows.size()) + " data rows (" + on_line(rows.front().line) + " to " +
                            std::to_string(rows.back().line) + ")") +
        ": allowed at least 5");
  const std::string unit_name(strain_unit_name(unit));
  const Row& first = rows.front();
  const Row& last = rows.back();
  if (!(first.value[kEps1] >= 0.0 && first.value[kEps1] < 0.01))
    throw std::invalid_argument("eps1 = " + std::string(first.eps1_text.substr(0, kShown)) + " (" + unit_name +
                                ") on " + on_line(first.line) + ", the first data row: allowed 0 <= eps1 < " +
                                (unit == StrainUnit::Percent ? "1 (percent)" : "0.01 (fraction)") +
                                ", the test starts at the origin");
  if (!(last.value[kEps1] > first.value[kEps1]))
    throw std::invalid_argument("eps1 = " + std::string(last.eps1_text.substr(0, kShown)) + " (" + unit_name +
                                ") on " + on_line(last.line) + ", the last data row: allowed > eps1 = " +
                                std::string(first.eps1_text.substr(0, kShown)) + " on " + on_line(first.line) +
                                ", the first (eps1 must increase overall, compression positive)");
}

}  // namespace

ExperimentCurve parse_experiment_csv(std::string_view text, const ExperimentCsvOptions& options) {
  ExperimentCurve curve;
  std::optional<Header> header;
  std::optional<VolumetricSign> directive;
  long directive_line = 0;
  std::vector<Row> rows;
  for (const Line& line : split_lines(text)) {
    if (line.text.empty()) continue;
    if (line.text.front() == '#') {
      const std::optional<VolumetricSign> sign = parse_directive(line);
      if (sign && directive && *sign != *directive)
        throw std::invalid_argument(on_line(line.number) + ": eps_v positive: " +
                                    std::string(volumetric_sign_name(*sign)) + " but " + on_line(directive_line) +
                                    " says eps_v positive: " + std::string(volumetric_sign_name(*directive)));
      if (sign && !directive) directive_line = line.number;
      if (sign) directive = sign;
      continue;
    }
    if (!header) {
      header = parse_header(line);
      std::string strain_from = "eps1";
      const std::optional<StrainUnit> strain = header_strain_unit(*header, strain_from);
      const std::string says = on_line(header->line) + ": header says ";
      curve.strain_unit = resolve(options.strain_unit, strain, StrainUnit::Percent, strain_unit_name,
                                  says + strain_from + " in ", "--strain-units");
      curve.stress_unit = resolve(options.stress_unit, header_stress_unit(*header), StressUnit::kPa,
                                  stress_unit_name, says + "q in ", "--stress-units");
      continue;
    }
    rows.push_back(parse_row(line, *header, curve.strain_unit, curve.stress_unit));
  }
  if (!header)
    throw std::invalid_argument("no header line: expected one naming the columns eps1, q and eps_v (only " +
                                std::string(rows.empty() ? "comments or blank lines" : "data") + " found)");
  // The directive may come after the header, so the sign is resolved once the whole file is read.
  curve.volumetric_sign =
      resolve(options.volumetric_sign, directive, VolumetricSign::DilationPositive, volumetric_sign_name,
              on_line(directive_line) + ": header says eps_v positive: ", "--epsv-positive");
  check_rows(rows, *header, curve.strain_unit);

  const bool flip = curve.volumetric_sign == VolumetricSign::ContractionPositive;
  for (const Row& r : rows) {
    curve.eps1.push_back(r.value[kEps1]);
    curve.q.push_back(r.value[kQ]);
    // 0.0 - v rather than -v: a zero stays +0.0, so printed curves show no "-0".
    curve.eps_v.push_back(flip ? 0.0 - r.value[kEpsV] : r.value[kEpsV]);
  }
  return curve;
}

void ExperimentCurve::validate() const {
  if (eps1.empty()) throw std::invalid_argument("no points: allowed at least one");
  const std::size_t last = eps1.size() - 1;
  const auto at = [](std::size_t k) { return "points[" + std::to_string(k) + "]"; };
  if (!(eps1.front() >= 0.0 && eps1.front() < 0.01))
    throw std::invalid_argument(at(0) + ".eps1 = " + shown_number(eps1.front()) +
                                ", the first: allowed 0 <= eps1 < 0.01 (the test starts at the origin)");
  if (!(eps1[last] > eps1.front()))
    throw std::invalid_argument(at(last) + ".eps1 = " + shown_number(eps1[last]) +
                                ", the last: allowed > " + shown_number(eps1.front()) + " of " + at(0) +
                                " (eps1 must increase overall, compression positive)");
  if (std::none_of(q.begin(), q.end(), [](double v) { return v > 0.0; }))
    throw std::invalid_argument("q: <= 0 at every point: allowed a positive peak (a compression test)");
}

TriaxialCurve ExperimentCurve::to_triaxial(double sigma3) const {
  detail::require_positive("sigma3 [Pa]", sigma3);
  validate();
  TriaxialCurve c;
  c.eps1 = eps1;
  c.eps_v = eps_v;
  c.sigma1.reserve(q.size());
  for (double qk : q) c.sigma1.push_back(qk + sigma3);
  c.sigma3.assign(q.size(), sigma3);
  c.validate();
  return c;
}

std::optional<StrainUnit> strain_unit_from_name(std::string_view name) {
  const std::string n = lower_ascii(trim(name));
  if (n == "fraction" || n == "-") return StrainUnit::Fraction;
  if (n == "percent" || n == "%") return StrainUnit::Percent;
  return std::nullopt;
}

std::optional<StressUnit> stress_unit_from_name(std::string_view name) {
  const std::string n = lower_ascii(trim(name));
  if (n == "pa") return StressUnit::Pa;
  if (n == "kpa") return StressUnit::kPa;
  if (n == "mpa") return StressUnit::MPa;
  return std::nullopt;
}

std::optional<VolumetricSign> volumetric_sign_from_name(std::string_view name) {
  const std::string n = lower_ascii(trim(name));
  if (n == "dilation") return VolumetricSign::DilationPositive;
  if (n == "contraction") return VolumetricSign::ContractionPositive;
  return std::nullopt;
}

std::string_view strain_unit_name(StrainUnit unit) { return unit == StrainUnit::Percent ? "percent" : "fraction"; }

std::string_view stress_unit_name(StressUnit unit) {
  return unit == StressUnit::MPa ? "MPa" : unit == StressUnit::kPa ? "kPa" : "Pa";
}

std::string_view volumetric_sign_name(VolumetricSign sign) {
  return sign == VolumetricSign::ContractionPositive ? "contraction" : "dilation";
}

void validate_experiment_conditions(double sigma3_pa, double rd) {
  detail::require(std::isfinite(sigma3_pa) && sigma3_pa > 0.0 && sigma3_pa <= kMaxExperimentSigma3,
                  "experiment.sigma3_pa", sigma3_pa, "(0, 1e9] Pa");
  detail::require(std::isfinite(rd) && rd >= 0.0 && rd <= 1.0, "experiment.rd", rd, "0..1 (a fraction)");
}

}  // namespace dem
