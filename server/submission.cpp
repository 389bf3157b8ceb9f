#include "submission.hpp"

#include <cmath>
#include <stdexcept>

#include <nlohmann/json.hpp>

#include "convert.hpp"

namespace dem::server {

namespace {

RequestError invalid(const std::string& what) { return invalid_argument(what); }

/// Runs a core check: its InputError (which names the field as the wire does, dem/input_error.hpp),
/// or the wire conversion's refusal, is the request's error, as it is.
template <class F>
void core_check(F&& check) {
  try {
    check();
  } catch (const InputError& e) {
    throw invalid_input(e);
  } catch (const std::invalid_argument& e) {
    throw invalid(e.what());
  }
}

void require_finite(const std::string& field, double v) {
  if (!std::isfinite(v)) throw invalid(field + " = " + shown_number(v) + ": allowed a finite number");
}

void require_non_negative(const std::string& field, double v) {
  if (!(std::isfinite(v) && v >= 0.0)) throw invalid(field + " = " + shown_number(v) + ": allowed >= 0 and finite");
}

void require_porosity(const std::string& field, double v) {
  if (!(std::isfinite(v) && v >= 0.0 && v < 1.0)) throw invalid(field + " = " + shown_number(v) + ": allowed [0, 1)");
}

}  // namespace

void validate_bounds(const v1::PorosityBounds& b) {
  // The message is already decoded (and bounded by the server's message size): converting it only
  // copies, so core's rules run on the copy.
  core_check([&] { wire::from_proto(b).validate(); });
}

namespace {

void require_short_text(const std::string& field, const std::string& text) {
  validate_outside_text(field, text, kMaxWorkerTextBytes);
}

}  // namespace

void validate_outside_text(const std::string& field, const std::string& text, std::size_t max_bytes) {
  if (text.size() > max_bytes || !printable(text))
    throw invalid(field + " = " + std::to_string(text.size()) + " bytes" +
                  (printable(text) ? "" : " with control characters") + ": allowed at most " +
                  std::to_string(max_bytes) + " bytes without control characters");
}

void validate_upload(const v1::CompleteRequest& request, v1::JobKind kind) {
  if (kind == v1::JOB_KIND_POROSITY_BOUNDS && !request.has_bounds())
    throw invalid("bounds: unset: allowed only set in the result of a porosity-bounds job");
  if (request.has_bounds()) validate_bounds(request.bounds());
  const double n = request.porosity();
  if (!(std::isfinite(n) && n >= 0.0 && n < 1.0)) throw invalid("porosity = " + shown_number(n) + ": allowed [0, 1) (0: none)");
  require_finite("rd_reached", request.rd_reached());
  require_finite("rd_prepared", request.rd_prepared());
  require_finite("rd_at_sigma3", request.rd_at_sigma3());
  if (request.rd_attempts_size() > dem::kRdAtSigma3MaxAttempts + 1)
    throw invalid("rd_attempts: " + std::to_string(request.rd_attempts_size()) + ": allowed at most " +
                  std::to_string(dem::kRdAtSigma3MaxAttempts + 1));
  for (int k = 0; k < request.rd_attempts_size(); ++k) {
    const v1::RdAttempt& a = request.rd_attempts(k);
    const std::string at = "rd_attempts[" + std::to_string(k) + "].";
    require_finite(at + "target_rd", a.target_rd());
    require_finite(at + "rd_prepared", a.rd_prepared());
    require_finite(at + "rd_at_sigma3", a.rd_at_sigma3());
    if (a.steps() < 0) throw invalid(at + "steps = " + std::to_string(a.steps()) + ": allowed >= 0");
  }
  if (request.warnings_size() > kMaxWarnings)
    throw invalid("warnings: " + std::to_string(request.warnings_size()) + ": allowed at most " +
                  std::to_string(kMaxWarnings));
  for (int k = 0; k < request.warnings_size(); ++k)
    validate_outside_text("warnings[" + std::to_string(k) + "]", request.warnings(k), kMaxWarningBytes);
  if (request.has_macro()) {
    const v1::MacroParameters& m = request.macro();
    require_finite("macro.e0_pa", m.e0_pa());
    require_finite("macro.nu0", m.nu0());
    require_finite("macro.phi_peak_deg", m.phi_peak_deg());
    require_finite("macro.phi_c_deg", m.phi_c_deg());
    require_finite("macro.psi_deg", m.psi_deg());
    require_finite("macro.mean_rotation_rad", m.mean_rotation_rad());
    require_finite("macro.mean_rotation_path_rad", m.mean_rotation_path_rad());
  }
  // JSON has no NaN or infinity, and the parser refuses a number beyond a double's range: a parsed
  // result holds finite numbers only.
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(request.result_json());
  } catch (const nlohmann::json::parse_error& e) {
    throw invalid("result_json: not JSON (byte " + std::to_string(e.byte) + " of " +
                  std::to_string(request.result_json().size()) + "): allowed one JSON object");
  } catch (const nlohmann::json::out_of_range&) {
    throw invalid("result_json: a number beyond the range of a double: allowed finite numbers only");
  }
  if (!j.is_object()) throw invalid(std::string("result_json: a JSON ") + j.type_name() + ": allowed one JSON object");
}

void validate_sample(const v1::Sample& w, int k, std::int64_t previous_step) {
  const std::string at = "samples[" + std::to_string(k) + "].";
  if (w.step() < 0 || w.step() <= previous_step)
    throw invalid(at + "step = " + std::to_string(w.step()) + ": allowed >= 0 and after the sample before it (step " +
                  std::to_string(previous_step) + ")");
  require_non_negative(at + "time_s", w.time_s());
  for (const auto& [field, v] : {std::pair{"eps1", w.eps1()}, {"eps3", w.eps3()}, {"eps_v", w.eps_v()},
                                 {"sigma1_pa", w.sigma1_pa()}, {"sigma3_pa", w.sigma3_pa()}, {"q_pa", w.q_pa()},
                                 {"p_pa", w.p_pa()}})
    require_finite(at + field, v);
  require_porosity(at + "porosity", w.porosity());
  require_non_negative(at + "coordination", w.coordination());
  require_non_negative(at + "rotation_rad", w.rotation_rad());
  require_non_negative(at + "rotation_path_rad", w.rotation_path_rad());
  require_non_negative(at + "unbalanced", w.unbalanced());
}

void validate_worker_name(const std::string& worker) {
  if (worker.empty()) throw invalid("worker: empty: allowed a name unique per worker (host:pid)");
  require_short_text("worker", worker);
}

void validate_progress(const v1::Progress& p) {
  require_short_text("progress.stage", p.stage());
  require_short_text("progress.phase", p.phase());
  require_porosity("progress.porosity", p.porosity());
  require_non_negative("progress.mean_stress_pa", p.mean_stress_pa());
  if (!(std::isfinite(p.fraction()) && p.fraction() >= 0.0 && p.fraction() <= 1.0))
    throw invalid("progress.fraction = " + shown_number(p.fraction()) + ": allowed [0, 1]");
  if (p.step() < 0) throw invalid("progress.step = " + std::to_string(p.step()) + ": allowed >= 0");
  for (const auto& [field, v] : {std::pair{"progress.eps1", p.eps1()}, {"progress.q_pa", p.q_pa()},
                                 {"progress.eps_v", p.eps_v()}})
    require_finite(field, v);
  require_non_negative("progress.unbalanced_ratio", p.unbalanced_ratio());
  require_non_negative("progress.unbalanced_max", p.unbalanced_max());
}

bool valid_sweep_name(const std::string& s) { return valid_resource_name(s, 64); }

bool valid_resource_name(const std::string& s, std::size_t max_length) {
  if (s.empty() || s.size() > max_length) return false;
  for (char c : s) {
    const bool ok = (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '.' ||
                    c == '_' || c == '-';
    if (!ok) return false;
  }
  return true;
}

dem::JobLimits SubmissionLimits::job_limits() const {
  dem::JobLimits l;
  l.max_elements = max_elements;
  l.elements_source = "on this server (--max-elements)";
  l.max_packing_bytes = static_cast<std::size_t>(max_packing_bytes);
  l.packing_source = "on this server";
  return l;
}

void validate_submission(const v1::JobSpec& spec, const std::string& sweep, const SubmissionLimits& limits) {
  if (!sweep.empty() && !valid_sweep_name(sweep)) {
    throw invalid_field("sweep", shown_text(sweep), "1 to 64 characters of [A-Za-z0-9._-]");
  }
  // Preparation jobs and their links are the server's own: a submitted one could put a sample the
  // server did not prepare into the cache every job of that material and RD starts from.
  if (spec.kind() == v1::JOB_KIND_PREPARATION)
    throw invalid("kind = JOB_KIND_PREPARATION: allowed POROSITY_BOUNDS, SAMPLE, TRIAXIAL (the server makes "
                  "preparation jobs for the sample and triaxial jobs that share a prepared sample)");
  if (spec.prepared_sample_job() != 0)
    throw invalid_field("prepared_sample_job", std::to_string(spec.prepared_sample_job()), "0 (the server sets it)");
  // A porosity-bounds job given bounds would "find" them without running REFD (run_job returns the
  // bounds it was given), and its result would be cached for every job of the same material.
  if (spec.has_bounds() && spec.kind() == v1::JOB_KIND_POROSITY_BOUNDS)
    throw invalid("bounds: given for a porosity-bounds job: allowed only for sample and triaxial jobs");
  // As validate_bounds: core's rules on the converted copy (the conversion itself refuses a bad kind).
  core_check([&] { wire::from_proto(spec, 1).validate(limits.job_limits()); });
}

}  // namespace dem::server
