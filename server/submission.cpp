#include "submission.hpp"

#include <cmath>
#include <cstdio>
#include <set>
#include <stdexcept>

#include <nlohmann/json.hpp>

#include "convert.hpp"
#include "dem/packing_io.hpp"

namespace dem::server {

namespace {

using Code = RequestError::Code;

RequestError invalid(const std::string& what) { return invalid_argument(what); }

/// Runs a core check and prefixes its message with the wire message it belongs to ("material.").
template <class F>
void in_section(const char* prefix, F&& check) {
  try {
    check();
  } catch (const std::invalid_argument& e) {
    throw invalid(prefix + std::string(e.what()));
  }
}

bool printable(const std::string& s) {
  for (unsigned char c : s)
    if (c < 0x20 || c == 0x7f) return false;
  return true;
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

void require_at_most(const char* field, double v, double max, const std::string& range) {
  if (!(v <= max)) throw invalid(std::string(field) + " = " + shown_number(v) + ": allowed " + range);
}

}  // namespace

void validate_bounds(const v1::PorosityBounds& b) {
  in_section("bounds.", [&] { wire::from_proto(b).validate(); });  // n_min, n_max: core's rule
  if (b.path_size() > kMaxBoundsPath)
    throw invalid("bounds.path = " + std::to_string(b.path_size()) + " points: allowed at most " +
                  std::to_string(kMaxBoundsPath));
  for (int i = 0; i < b.path_size(); ++i) {
    const v1::RefdPoint& p = b.path(i);
    const std::string at = "bounds.path[" + std::to_string(i) + "].";
    if (!(std::isfinite(p.friction_deg()) && p.friction_deg() >= 0.0 && p.friction_deg() < 90.0))
      throw invalid(at + "friction_deg = " + shown_number(p.friction_deg()) + ": allowed [0, 90)");
    require_porosity(at + "porosity", p.porosity());
    require_non_negative(at + "coordination", p.coordination());
    require_non_negative(at + "mean_stress_pa", p.mean_stress_pa());
    if (p.step() < 0) throw invalid(at + "step = " + shown_number(static_cast<double>(p.step())) + ": allowed >= 0");
  }
  if (b.steps() < 0) throw invalid("bounds.steps = " + std::to_string(b.steps()) + ": allowed >= 0");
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

void validate_submission(const v1::JobSpec& spec, const std::string& sweep, const SubmissionLimits& limits) {
  if (!sweep.empty() && !valid_sweep_name(sweep)) {
    throw invalid("sweep = " + shown_text(sweep) + ": allowed 1 to 64 characters of [A-Za-z0-9._-]");
  }
  // The operator's limits and the sizes first: they are cheaper than decoding and bound what it costs.
  if (spec.packing().empty() && spec.sample().elements() > limits.max_elements)
    throw invalid("sample.elements = " + std::to_string(spec.sample().elements()) + ": allowed 1.." +
                  std::to_string(limits.max_elements) + " on this server (--max-elements)");
  if (static_cast<std::int64_t>(spec.packing().size()) > limits.max_packing_bytes)
    throw invalid("packing = " + std::to_string(spec.packing().size()) + " bytes: allowed at most " +
                  std::to_string(limits.max_packing_bytes) + " on this server");
  if (spec.packing_name().size() > kMaxPackingNameBytes || !printable(spec.packing_name()))
    throw invalid("packing_name = " + std::to_string(spec.packing_name().size()) + " bytes: allowed at most " +
                  std::to_string(kMaxPackingNameBytes) + " bytes without control characters");
  if (spec.triaxial().cycles_size() > kMaxLoadCycles)
    throw invalid("triaxial.cycles = " + std::to_string(spec.triaxial().cycles_size()) + " cycles: allowed at most " +
                  std::to_string(kMaxLoadCycles));
  // Cheap before the conversion copies them (TriaxialParams::validate checks each value).
  if (spec.triaxial().snapshot_strains_size() > static_cast<int>(TriaxialParams::kMaxSnapshots))
    throw invalid("triaxial.snapshot_strains = " + std::to_string(spec.triaxial().snapshot_strains_size()) +
                  " strains: allowed at most " + std::to_string(TriaxialParams::kMaxSnapshots));
  if (spec.refd().friction_steps() > kMaxFrictionSteps)
    throw invalid("refd.friction_steps = " + std::to_string(spec.refd().friction_steps()) + ": allowed 1.." +
                  std::to_string(kMaxFrictionSteps));
  // Preparation jobs and their links are the server's own: a submitted one could put a sample the
  // server did not prepare into the cache every job of that material and RD starts from.
  if (spec.kind() == v1::JOB_KIND_PREPARATION)
    throw invalid("kind = JOB_KIND_PREPARATION: allowed POROSITY_BOUNDS, SAMPLE, TRIAXIAL (the server makes "
                  "preparation jobs for the sample and triaxial jobs that share a prepared sample)");
  if (spec.prepared_sample_job() != 0)
    throw invalid("prepared_sample_job = " + std::to_string(spec.prepared_sample_job()) +
                  ": allowed 0 (the server sets it)");
  if (spec.has_bounds()) {
    // A porosity-bounds job given bounds would "find" them without running REFD (run_job returns the
    // bounds it was given), and its result would be cached for every job of the same material.
    if (spec.kind() == v1::JOB_KIND_POROSITY_BOUNDS)
      throw invalid("bounds: given for a porosity-bounds job: allowed only for sample and triaxial jobs");
    validate_bounds(spec.bounds());
  }

  JobSpec s;
  try {
    s = wire::from_proto(spec, 1);
  } catch (const std::invalid_argument& e) {
    throw invalid(e.what());  // kind
  }
  // Section by section in JobSpec::validate's own order, so that a message names its wire message;
  // then the whole spec (the cross-field checks: rd, sigma3, bounds, isotropic, triaxial). The upper
  // bounds below are those core/ leaves open, where a huge finite value would overflow a simulation
  // (kMax* in submission.hpp).
  in_section("material.", [&] { s.material.validate(); });
  in_section("refd.", [&] { s.refd.validate(); });
  const double ec = s.material.contact_modulus;
  require_at_most("refd.sigma0_pa", s.refd.sigma0, ec, "(0, material.contact_modulus_pa = " + shown_number(ec) + "]");
  require_at_most("refd.max_steps", static_cast<double>(s.refd.max_steps), kMaxSteps, "1..1e10");
  if (s.packing.empty()) {
    in_section("sample.", [&] { s.sample.validate(); });
    // Above 1 + 1.005 every 2R..4R template is crossable (README, "Crossing check"); 1e308 would
    // overflow the sphere offsets before the crossing check could say so.
    require_at_most("sample.angularity", s.sample.angularity, kMaxAngularity, "[0, 10] (crossable above 2.005)");
    require_at_most("sample.rmax_over_rmin", s.sample.rmax_over_rmin, kMaxRadiusRatio, "[1, 100]");
    require_at_most("sample.box_volume_m3", s.sample.box_volume, kMaxBoxVolume, "(0, 1e6]");
  }
  try {
    s.validate();
  } catch (const std::invalid_argument& e) {
    // TriaxialParams names its fields without the message (final_strain, cycles[0].at_strain): when it
    // is the triaxial section that failed (its own check gives the same message), say "triaxial.".
    std::string msg = e.what();
    if (msg.rfind("template ", 0) == 0) {  // check_not_crossable (JobSpec::validate builds the template once)
      msg = "sample.angularity, sample.rmax_over_rmin: " + msg;
    } else if (s.kind == JobKind::Triaxial && msg.rfind("sigma3", 0) != 0) {
      TriaxialParams t = s.triaxial;
      t.sigma3 = s.sigma3;
      try {
        t.validate();
      } catch (const std::invalid_argument& te) {
        if (msg == te.what()) msg = "triaxial." + msg;
      }
    }
    throw invalid(msg);
  }
  if (s.kind != JobKind::PorosityBounds) {
    require_at_most("sigma3_pa", s.sigma3, ec, "[refd.sigma0_pa, material.contact_modulus_pa = " + shown_number(ec) + "]");
    require_at_most("isotropic.max_steps", static_cast<double>(s.isotropic.max_steps), kMaxSteps, "1..1e10");
  }
  if (s.kind == JobKind::Triaxial)
    require_at_most("triaxial.strain_rate_per_s", s.triaxial.strain_rate, kMaxStrainRate, "[0, 1000]");

  if (!s.packing.empty()) {
    // The worker parses it; a bad packing is the submitter's error, found now rather than there.
    Packing pk;
    try {
      pk = parse_packing_text(s.packing, "packing");
    } catch (const std::exception& e) {
      throw invalid(std::string(e.what()) +
                    "; allowed: lines 'x y z r clumpId' (r > 0, clumpId >= -1), '#' comments and an optional "
                    "'# box x0 y0 z0 x1 y1 z1'");
    }
    std::set<long> clumps;
    long elements = 0;
    for (const PackingSphere& sp : pk.spheres) {
      if (sp.clump < 0 || clumps.insert(sp.clump).second) ++elements;
      if (elements > limits.max_elements) break;
    }
    if (elements > limits.max_elements)
      throw invalid("packing elements = more than " + std::to_string(limits.max_elements) + ": allowed 1.." +
                    std::to_string(limits.max_elements) + " on this server (--max-elements)");
  }
}

}  // namespace dem::server
