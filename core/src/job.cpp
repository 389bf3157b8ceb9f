#include "dem/job.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <optional>
#include <set>
#include <string_view>
#include <vector>

#include "dem/element_template.hpp"
#include "dem/packing_io.hpp"
#include "dem/result_inputs.hpp"
#include "validate.hpp"

namespace dem {

const char* job_kind_name(JobKind kind) {
  switch (kind) {
    case JobKind::PorosityBounds: return "porosity-bounds";
    case JobKind::Sample: return "sample";
    case JobKind::Triaxial: return "triaxial";
    case JobKind::Preparation: return "preparation";
  }
  return "?";
}

const char* rd_at_name(RdAt at) {
  switch (at) {
    case RdAt::Preparation: return "prepared";
    case RdAt::Sigma3: return "sigma3";
  }
  return "?";
}

void IsotropicParams::validate() const {
  detail::require(std::isfinite(tolerance) && tolerance > 0.0 && tolerance < 1.0, "isotropic.tolerance", tolerance,
                  "(0, 1)");
  detail::require(std::isfinite(unbalanced_max) && unbalanced_max > 0.0 && unbalanced_max < 1.0,
                  "isotropic.unbalanced_max", unbalanced_max, "(0, 1)");
  detail::require(max_steps >= 1 && max_steps <= RefdParams::kMaxSteps, "isotropic.max_steps",
                  static_cast<double>(max_steps), "1..1e10");
  detail::require(stall_steps >= 1, "isotropic.stall_steps", static_cast<double>(stall_steps), ">= 1");
}

namespace {

/// A given packing: within the limits, and one that parses and is physically placed (the worker
/// parses it again; a bad packing is the submitter's error, found before it is queued).
void validate_packing(const std::string& packing, const JobLimits& limits) {
  if (packing.size() > limits.max_packing_bytes)
    throw InputError("packing", std::to_string(packing.size()) + " bytes",
                     "at most " + std::to_string(limits.max_packing_bytes) +
                         (limits.packing_source.empty() ? "" : " " + limits.packing_source));
  Packing pk;
  try {
    pk = parse_packing_text(packing, "packing");
  } catch (const std::exception& e) {
    const std::string allowed =
        "lines 'x y z r clumpId' (r > 0, clumpId >= -1), '#' comments and an optional '# box x0 y0 z0 x1 y1 z1'";
    throw InputError("packing", e.what(), allowed, std::string(e.what()) + "; allowed: " + allowed);
  }
  std::set<long> clumps;
  long elements = 0;
  for (const PackingSphere& sp : pk.spheres) {
    if (sp.clump < 0 || clumps.insert(sp.clump).second) ++elements;
    if (elements > limits.max_elements) break;
  }
  if (elements > limits.max_elements)
    throw InputError("packing elements", "more than " + std::to_string(limits.max_elements),
                     "1.." + std::to_string(limits.max_elements) +
                         (limits.elements_source.empty() ? "" : " " + limits.elements_source));
}

std::string kind_phrase(JobKind kind) { return std::string("given for a ") + job_kind_name(kind) + " job"; }

}  // namespace

void JobSpec::validate_common(const JobLimits& limits) const {
  material.validate();
  refd.validate();
  const double ec = material.contact_modulus;
  detail::require(refd.sigma0 <= ec, "refd.sigma0_pa", refd.sigma0,
                  "(0, material.contact_modulus_pa = " + shown_number(ec) + "]");
  // A file path for the record; it reaches listings and logs.
  if (packing_name.size() > kMaxPackingNameBytes || !printable(packing_name))
    throw InputError("packing_name", std::to_string(packing_name.size()) + " bytes",
                     "at most " + std::to_string(kMaxPackingNameBytes) + " bytes without control characters");
  const bool from_packing = !packing.empty();
  // A name without its packing would be a normal job at rd 0 that looks like a packing run.
  if (!from_packing && !packing_name.empty())
    throw InputError("packing_name", "'" + packing_name + "'", "empty when there is no packing (it says where one came from)");
  if (from_packing) {
    if (kind != JobKind::Triaxial) throw InputError::described("packing", kind_phrase(kind), "only for a triaxial job");
    validate_packing(packing, limits);
  } else {
    sample.validate(limits);
    try {
      check_not_crossable(ElementTemplate::standard(sample.spheres_per_element, sample.angularity),
                          sample.rmax_over_rmin);
    } catch (const std::invalid_argument& e) {
      throw InputError(kCrossingField, e.what(), "a template that is not crossable",
                       std::string(kCrossingField) + ": " + e.what());
    }
  }
  if (kind != JobKind::Triaxial && !triaxial.snapshot_strains.empty())
    throw InputError::described("triaxial.snapshot_strains", kind_phrase(kind), "only for a triaxial job");
  const bool shared = !prepared_sample.empty();
  if (shared && kind != JobKind::Sample && kind != JobKind::Triaxial)
    throw InputError::described("prepared_sample", kind_phrase(kind), "only for sample and triaxial jobs");
  if (shared && from_packing)
    throw InputError::described("prepared_sample", "given with a packing", "only for a job that prepares a sample");
  if (shared && !bounds)
    throw InputError::described("prepared_sample", "given without bounds", "only with the bounds it was prepared with");
  if (rd_at != RdAt::Preparation && rd_at != RdAt::Sigma3)
    throw InputError("rd_at", std::to_string(static_cast<int>(rd_at)), "prepared (0), sigma3 (1)");
  if (rd_at == RdAt::Sigma3) {
    // The RD at sigma3 is reached by preparing the sample again: only a job that prepares its own.
    const char* why = kind != JobKind::Sample && kind != JobKind::Triaxial ? nullptr
                      : from_packing                                     ? "with a packing (compressed as it is)"
                      : shared ? "with a prepared_sample (prepared at its target RD at sigma0)"
                               : "";
    if (!why) throw InputError("rd_at", "sigma3", "prepared for a " + std::string(job_kind_name(kind)) +
                                                       " job (sigma3 only for sample and triaxial jobs)");
    if (*why)
      throw InputError("rd_at", "sigma3", std::string("prepared ") + why +
                                              " (sigma3 only for a job that prepares its sample)");
  }
}

void JobSpec::validate(const JobLimits& limits) const {
  validate_common(limits);
  if (kind == JobKind::PorosityBounds) return;
  const double ec = material.contact_modulus;
  detail::require(std::isfinite(rd) && rd >= 0.0 && rd <= 1.0, "rd", rd, "[0, 1] (fraction)");
  if (bounds) bounds->validate();
  if (kind == JobKind::Preparation) return;  // at sigma0: no sigma3, no compression, no shear
  detail::require(std::isfinite(sigma3) && sigma3 > 0.0 && sigma3 >= refd.sigma0 && sigma3 <= ec, "sigma3_pa", sigma3,
                  "[refd.sigma0_pa = " + shown_number(refd.sigma0) + ", material.contact_modulus_pa = " +
                      shown_number(ec) + "]");
  isotropic.validate();
  if (kind == JobKind::Triaxial) triaxial.validate();
}

void JobSpec::validate_campaign_base(const JobLimits& limits) const {
  validate_common(limits);
  isotropic.validate();
  if (kind != JobKind::Triaxial) return;
  if (triaxial.final_strain != 0.0) return triaxial.validate();
  // The experiment's last strain, not known yet: what depends on it must hold for the largest.
  TriaxialParams t = triaxial;
  t.final_strain = TriaxialParams::kMaxFinalStrain;
  t.validate();
}

std::optional<double> JobOutcome::rd() const {
  if (!bounds_known || !(isotropic || prepared)) return std::nullopt;
  return relative_density(porosity(), bounds.n_min, bounds.n_max);
}

std::optional<double> JobOutcome::rd_prepared() const {
  if (!bounds_known || !prepared) return std::nullopt;
  return prepared->rd;
}

std::optional<double> JobOutcome::rd_at_sigma3() const {
  if (!bounds_known || !isotropic) return std::nullopt;
  return relative_density(isotropic->porosity, bounds.n_min, bounds.n_max);
}

std::optional<double> next_rd_target(double wanted, const std::vector<RdAttempt>& attempts) {
  if (attempts.empty()) return wanted;  // the first attempt: the target itself
  const auto miss = [wanted](const RdAttempt& a) { return std::abs(a.rd_at_sigma3 - wanted); };
  std::size_t best = 0;
  for (std::size_t k = 1; k < attempts.size(); ++k)
    if (miss(attempts[k]) < miss(attempts[best])) best = k;
  const RdAttempt& last = attempts.back();
  // Over: finish with the closest, preparing it once more unless it is the last one (same target,
  // same sample).
  const auto finish = [&]() -> std::optional<double> {
    if (attempts[best].target_rd == last.target_rd) return std::nullopt;
    return attempts[best].target_rd;
  };
  if (miss(attempts[best]) <= kRdAtSigma3Tolerance) return finish();
  if (attempts.size() >= static_cast<std::size_t>(kRdAtSigma3MaxAttempts)) return finish();
  const double step = wanted - last.rd_at_sigma3;  // the miss, as if RD at sigma3 moved with the target
  double target = last.target_rd + step;
  if (attempts.size() >= 2) {
    const RdAttempt& prev = attempts[attempts.size() - 2];
    const double dt = last.target_rd - prev.target_rd;
    const double slope = dt != 0.0 ? (last.rd_at_sigma3 - prev.rd_at_sigma3) / dt : 0.0;
    if (std::isfinite(slope) && slope > 0.0) target = last.target_rd + step / slope;
  }
  target = std::clamp(target, 0.0, 1.0);
  for (const RdAttempt& a : attempts)
    if (a.target_rd == target) return finish();  // tried (the clamp binds): nothing new to learn
  return target;
}

std::vector<std::string> JobOutcome::warnings() const {
  std::vector<std::string> out;
  if (rd_at == RdAt::Sigma3 && !rd_attempts.empty() &&
      std::abs(rd_attempts.back().rd_at_sigma3 - rd_wanted) > kRdAtSigma3Tolerance) {
    const RdAttempt& a = rd_attempts.back();  // the closest (next_rd_target)
    char text[400];
    const double want = 100.0 * rd_wanted, kpa = rd_sigma3 / 1e3, got = 100.0 * a.rd_at_sigma3;
    if (a.target_rd == 0.0 && a.rd_at_sigma3 > rd_wanted) {
      std::snprintf(text, sizeof text,
                    "RD %.1f %% at sigma3 = %g kPa is out of reach: the loosest sample (prepared at RD 0 %%) "
                    "reaches %.1f %%",
                    want, kpa, got);
    } else if (a.target_rd == 1.0 && a.rd_at_sigma3 < rd_wanted) {
      std::snprintf(text, sizeof text,
                    "RD %.1f %% at sigma3 = %g kPa is out of reach: the densest sample (prepared at RD 100 %%) "
                    "reaches %.1f %%",
                    want, kpa, got);
    } else {
      std::snprintf(text, sizeof text,
                    "RD %.1f %% at sigma3 = %g kPa was not reached within %.1f point in %zu preparations: the "
                    "closest (prepared at RD %.1f %%) reaches %.1f %%",
                    want, kpa, 100.0 * kRdAtSigma3Tolerance, rd_attempts.size(), 100.0 * a.target_rd, got);
    }
    out.emplace_back(text);
  }
  if (prepared && std::abs(prepared->rd - prepared->target_rd) > kMaxRdMiss) {
    char text[400];
    std::snprintf(text, sizeof text,
                  "the sample reached RD %.1f %% (porosity %.4f) against the target %.1f %% (porosity %.4f), "
                  "more than %.0f points off: the porosity bounds n_min = %.4f, n_max = %.4f do not fit this "
                  "material and sample, whose REFD bounds they should be",
                  100.0 * prepared->rd, prepared->porosity, 100.0 * prepared->target_rd, prepared->target_porosity,
                  100.0 * kMaxRdMiss, bounds.n_min, bounds.n_max);
    out.emplace_back(text);
  }
  return out;
}

namespace {

// ---------------------------------------------------------------- checkpoints

constexpr std::uint32_t kJobTag = 0x4a4f4253;  // "JOBS": the job-level state
constexpr std::uint32_t kPreparedTag = 0x50525053;  // "PRPS": a prepared sample

/// The protocols a job runs, in order.
enum class JobStage : std::uint32_t { Bounds = 0, Sample = 1, Isotropic = 2, Triaxial = 3 };

const char* stage_name(JobStage s) {
  switch (s) {
    case JobStage::Bounds: return "porosity bounds";
    case JobStage::Sample: return "sample at RD";
    case JobStage::Isotropic: return "isotropic compression";
    case JobStage::Triaxial: return "triaxial";
  }
  return "?";
}

std::vector<JobStage> job_plan(const JobSpec& spec) {
  const bool from_packing = !spec.packing.empty();
  const bool need_bounds = !spec.bounds && !from_packing;
  const bool shared = !spec.prepared_sample.empty();  // the Sample stage ran in a preparation job
  std::vector<JobStage> plan;
  if (need_bounds) plan.push_back(JobStage::Bounds);
  if (spec.kind == JobKind::PorosityBounds) return plan;
  if (!from_packing && !shared) plan.push_back(JobStage::Sample);
  if (spec.kind == JobKind::Preparation) return plan;
  plan.push_back(JobStage::Isotropic);
  if (spec.kind == JobKind::Triaxial) plan.push_back(JobStage::Triaxial);
  return plan;
}

void write_bounds(BinaryWriter& w, const PorosityBounds& b) {
  w.f64(b.n_max);
  w.f64(b.n_min);
  w.i64(b.steps);
  w.u64(b.path.size());
  for (const RefdPoint& p : b.path) write_refd_point(w, p);
}

PorosityBounds read_bounds(BinaryReader& r) {
  PorosityBounds b;
  b.n_max = r.f64("bounds");
  b.n_min = r.f64("bounds");
  b.steps = r.i64("bounds");
  const std::size_t n = r.count(5 * sizeof(double), "bounds path");
  for (std::size_t k = 0; k < n; ++k) b.path.push_back(read_refd_point(r));
  return b;
}

void write_sample_result(BinaryWriter& w, const SampleResult& s) {
  for (double v : {s.target_rd, s.target_porosity, s.porosity, s.rd, s.coordination, s.friction_at_stop_deg})
    w.f64(v);
  w.i64(s.steps);
}

SampleResult read_sample_result(BinaryReader& r) {
  SampleResult s;
  for (double* v : {&s.target_rd, &s.target_porosity, &s.porosity, &s.rd, &s.coordination, &s.friction_at_stop_deg})
    *v = r.f64("outcome: prepared");
  s.steps = r.i64("outcome: prepared");
  return s;
}

/// The outcome so far (everything but the triaxial result, which run_triaxial keeps). rd_target
/// non-null (rd_at Sigma3 only, so that the layout of other jobs' checkpoints is as it was): then the
/// attempts so far and the running attempt's preparation target follow.
void write_outcome(BinaryWriter& w, const JobOutcome& o, const double* rd_target) {
  write_bounds(w, o.bounds);
  w.boolean(o.bounds_found);
  w.boolean(o.bounds_known);
  w.boolean(o.prepared.has_value());
  if (o.prepared) write_sample_result(w, *o.prepared);
  w.boolean(o.isotropic.has_value());
  if (o.isotropic) {
    const IsotropicResult& s = *o.isotropic;
    for (double v : {s.porosity, s.coordination, s.max_stress_error}) w.f64(v);
    w.i64(s.steps);
  }
  w.i32(o.packing_elements);
  if (!rd_target) return;
  w.u64(o.rd_attempts.size());
  for (const RdAttempt& a : o.rd_attempts) {
    for (double v : {a.target_rd, a.rd_prepared, a.rd_at_sigma3}) w.f64(v);
    w.i64(a.steps);
  }
  w.f64(*rd_target);
}

void read_outcome(BinaryReader& r, JobOutcome& o, double* rd_target) {
  o.bounds = read_bounds(r);
  o.bounds_found = r.boolean("outcome");
  o.bounds_known = r.boolean("outcome");
  if (r.boolean("outcome: prepared")) o.prepared = read_sample_result(r);
  if (r.boolean("outcome: isotropic")) {
    IsotropicResult s;
    for (double* v : {&s.porosity, &s.coordination, &s.max_stress_error}) *v = r.f64("outcome: isotropic");
    s.steps = r.i64("outcome: isotropic");
    o.isotropic = s;
  }
  o.packing_elements = r.i32("outcome: packing elements");
  if (!rd_target) return;
  const std::size_t n = r.count(4 * sizeof(double), "outcome: rd attempts");
  o.rd_attempts.clear();
  for (std::size_t k = 0; k < n; ++k) {
    RdAttempt a;
    for (double* v : {&a.target_rd, &a.rd_prepared, &a.rd_at_sigma3}) *v = r.f64("outcome: rd attempt");
    a.steps = r.i64("outcome: rd attempt");
    o.rd_attempts.push_back(a);
  }
  *rd_target = r.f64("outcome: rd target");
  BinaryReader::check(std::isfinite(*rd_target) && *rd_target >= 0.0 && *rd_target <= 1.0, "outcome: rd target");
}

CheckpointInfo read_info(BinaryReader& r) {
  CheckpointInfo info;
  info.stage = r.str("info: stage");
  info.step = r.i64("info: step");
  info.samples_emitted = r.i64("info: samples emitted");
  BinaryReader::check(info.step >= 0 && info.samples_emitted >= 0, "info: negative step or sample count");
  return info;
}

std::string hex64(std::uint64_t v) {
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(v));
  return buf;
}

/// A prepared sample: the preparation fingerprint, the SampleResult, the Simulation as a checkpoint
/// holds it (so that loading it is exactly a checkpoint resume), sealed like a checkpoint.
std::string seal_prepared_sample(const JobSpec& spec, const SampleResult& result, const Simulation& sim) {
  BinaryWriter w;
  w.u64(prepared_sample_fingerprint(spec));
  w.u32(kPreparedTag);
  write_sample_result(w, result);
  sim.save_state(w);
  return seal_checkpoint(w.bytes());
}

/// Loads a prepared sample of this spec's preparation fields into sim; returns its SampleResult.
SampleResult load_prepared_sample(const JobSpec& spec, const std::string& blob, Simulation& sim) {
  BinaryReader r(open_checkpoint(blob));
  const std::uint64_t fp = r.u64("prepared sample fingerprint");
  const std::uint64_t want = prepared_sample_fingerprint(spec);
  if (fp != want)
    throw CheckpointError("prepared sample of another material, sample, refd, bounds or rd (fingerprint " + hex64(fp) +
                          ", this job's " + hex64(want) + ")");
  BinaryReader::check(r.u32("prepared sample tag") == kPreparedTag, "prepared sample section missing");
  const SampleResult result = read_sample_result(r);
  sim.load_state(r);
  r.expect_end("prepared sample");
  return result;
}

/// The inputs of dem/result_inputs.hpp as the fingerprints encode them: fixed widths, doubles by bit
/// pattern, no names but for the optional inputs (so that no two of them can be mistaken).
class FingerprintInputs final : public InputSink {
 public:
  explicit FingerprintInputs(BinaryWriter& w) : w_(w) {}
  void f64(const char*, double v) override { w_.f64(v); }
  void i32(const char*, std::int32_t v) override { w_.i32(v); }
  void i64(const char*, std::int64_t v) override { w_.i64(v); }
  void u64(const char*, std::uint64_t v) override { w_.u64(v); }
  void optional_f64(const char* name, double v, bool present) override {
    if (!present) return;
    // The first optional input went in unnamed, and fingerprints made with it must hold.
    if (std::string_view(name) != "refd.growth_inertial_number") w_.str(name);
    w_.f64(v);
  }
  void optional_text(const char* name, const char* v, bool present) override {
    if (!present) return;
    w_.str(name);
    w_.str(v);
  }

 private:
  BinaryWriter& w_;
};

/// The inputs of a prepared sample at rd (visit_prepared_inputs), as fingerprints encode them.
void write_prepared_inputs(BinaryWriter& w, const JobSpec& spec) {
  FingerprintInputs sink(w);
  visit_prepared_inputs(spec, sink);
}

}  // namespace

std::uint64_t prepared_sample_fingerprint(const JobSpec& spec) {
  // Canonical as job_spec_fingerprint, over what prepare_sample reads: not kind, sigma3, isotropic,
  // triaxial, packing (a prepared sample has none), threads.
  BinaryWriter w;
  w.str("dem::PreparedSample/1");
  write_prepared_inputs(w, spec);
  w.boolean(spec.bounds.has_value());
  if (spec.bounds) write_bounds(w, *spec.bounds);
  return fnv1a64(w.bytes().data(), w.size());
}

std::uint64_t job_spec_fingerprint(const JobSpec& spec) {
  // Canonical: fixed order, fixed widths, doubles by bit pattern. Extend only at the end (and bump
  // kCheckpointFormatVersion) so that fingerprints stay comparable. rd_at comes with the prepared
  // inputs, named and only when Sigma3, so that the fingerprints of other specs hold.
  BinaryWriter w;
  w.str("dem::JobSpec/1");
  w.u32(static_cast<std::uint32_t>(spec.kind));
  write_prepared_inputs(w, spec);
  w.f64(spec.sigma3);
  w.boolean(spec.bounds.has_value());
  if (spec.bounds) write_bounds(w, *spec.bounds);
  w.boolean(spec.bounds_given);
  w.f64(spec.isotropic.tolerance);
  w.f64(spec.isotropic.unbalanced_max);
  w.i64(spec.isotropic.max_steps);
  // Not t.snapshot_strains: snapshots only read the state, so a checkpoint resumes the same run
  // whichever snapshots the job asks for.
  const TriaxialParams& t = spec.triaxial;
  for (double v : {t.strain_rate, t.inertial_number, t.final_strain, t.sample_interval, t.initial_sample_interval})
    w.f64(v);
  w.u64(t.cycles.size());
  for (const LoadCycle& c : t.cycles) {
    w.f64(c.at_strain);
    w.f64(c.unload_to_fraction);
  }
  w.f64(t.servo_gain);
  w.f64(t.servo_integral_gain);
  w.i64(t.max_steps);
  w.str(spec.packing);
  // Only when there is one, so that the fingerprints (and checkpoints) of other specs stay as they were.
  if (t.time_step_safety != TriaxialParams::kShearTimeStepSafety) {  // only then: other fingerprints hold
    w.str("triaxial.time_step_safety");
    w.f64(t.time_step_safety);
  }
  if (!spec.prepared_sample.empty()) {
    w.str("prepared_sample");
    w.u64(fnv1a64(spec.prepared_sample.data(), spec.prepared_sample.size()));
  }
  return fnv1a64(w.bytes().data(), w.size());
}

CheckpointInfo read_checkpoint_info(const std::string& blob) {
  BinaryReader r(open_checkpoint(blob));
  r.u64("spec fingerprint");
  return read_info(r);
}

JobOutcome run_job(const JobSpec& spec, const JobEvents& events, const std::string& resume_from) {
  spec.validate();
  using Clock = std::chrono::steady_clock;
  const Clock::time_point t0 = Clock::now();
  JobOutcome out;
  const bool from_packing = !spec.packing.empty();
  const std::vector<JobStage> plan = job_plan(spec);
  const int stage_count = static_cast<int>(plan.size());
  const std::uint64_t fingerprint = job_spec_fingerprint(spec);
  // rd_at Sigma3: the Sample and Isotropic stages run once per attempt (next_rd_target), each
  // preparing the sample from scratch at rd_target; the outcome keeps the attempts.
  const bool rd_at_sigma3 = spec.rd_at == RdAt::Sigma3;
  double rd_target = spec.rd;  // the preparation's target RD (rd_at Sigma3: the running attempt's)
  double* const attempt_state = rd_at_sigma3 ? &rd_target : nullptr;  // in the checkpoints' outcome
  out.rd_at = spec.rd_at;
  if (rd_at_sigma3) {
    out.rd_wanted = spec.rd;
    out.rd_sigma3 = spec.sigma3;
  }

  // Job-level state: the stage running, the steps of the stages done, the outcome so far.
  std::size_t start = 0;
  long steps_before = 0;
  std::optional<BinaryReader> reader;
  long resumed_at_step = 0;  // the checkpoint's step count (all stages), when resuming
  if (!resume_from.empty()) {
    reader.emplace(open_checkpoint(resume_from));
    BinaryReader& r = *reader;
    const std::uint64_t fp = r.u64("spec fingerprint");
    if (fp != fingerprint)
      throw CheckpointError("checkpoint of another job spec (spec fingerprint " + hex64(fp) + ", this job's " +
                            hex64(fingerprint) + ")");
    resumed_at_step = read_info(r).step;
    BinaryReader::check(r.u32("job tag") == kJobTag, "job section missing");
    start = r.u32("job stage");
    steps_before = r.i64("job steps");
    read_outcome(r, out, attempt_state);
    BinaryReader::check(start < plan.size() && steps_before >= 0, "job stage " + std::to_string(start));
  } else if (spec.bounds) {
    out.bounds = *spec.bounds;
    out.bounds_known = true;
  }

  Simulation sim(spec.material);
  sim.set_threads(spec.sample.threads);
  if (from_packing) {  // also when resuming: the packing's templates, then the saved state over it
    out.packing_elements = add_packing(sim, parse_packing_text(spec.packing, spec.packing_name));
    sim.sort_elements_spatially();
    sim.set_time_step(sim.stable_time_step());
  }
  out.prepared_shared = !spec.prepared_sample.empty();
  if (out.prepared_shared && !reader)  // resuming: the checkpoint has the outcome and the state
    out.prepared = load_prepared_sample(spec, spec.prepared_sample, sim);

  const bool checkpoints = events.checkpoint_due && events.on_checkpoint;
  bool resuming = reader.has_value();  // the first stage run continues the checkpoint's
  for (std::size_t k = start; k < plan.size();) {
    const bool attempted = rd_at_sigma3 && (plan[k] == JobStage::Sample || plan[k] == JobStage::Isotropic);
    const std::string attempt =
        attempted ? " (attempt " + std::to_string(out.rd_attempts.size() + 1) + ")" : std::string();
    const std::string label =
        std::to_string(k + 1) + "/" + std::to_string(stage_count) + " " + stage_name(plan[k]) + attempt;
    if (events.on_stage) events.on_stage(label);
    Resumable hook;
    if (resuming) hook.resume = &*reader;
    if (checkpoints)
      hook.safe_point = [&, k](long steps, long samples, const std::function<void(BinaryWriter&)>& write_state) {
        if (!events.checkpoint_due()) return;
        CheckpointInfo info;
        info.stage = label;
        info.step = steps_before + steps;
        info.samples_emitted = samples;
        BinaryWriter w;
        w.u64(fingerprint);
        w.str(info.stage);
        w.i64(info.step);
        w.i64(info.samples_emitted);
        w.u32(kJobTag);
        w.u32(static_cast<std::uint32_t>(k));
        w.i64(steps_before);
        write_outcome(w, out, attempt_state);
        write_state(w);
        events.on_checkpoint(info, seal_checkpoint(w.bytes()));
      };
    const auto stage_start = Clock::now();
    const long steps_at_start = steps_before;
    switch (plan[k]) {
      case JobStage::Bounds:
        out.bounds = find_porosity_bounds(spec.sample, spec.material, spec.refd, events.on_progress, hook);
        out.bounds_found = true;
        out.bounds_known = true;
        steps_before += out.bounds.steps;
        break;
      case JobStage::Sample:
        out.prepared = prepare_sample(spec.sample, spec.material, spec.refd, out.bounds, rd_target, &sim,
                                      events.on_progress, hook);
        steps_before += out.prepared->steps;
        break;
      case JobStage::Isotropic:
        out.isotropic = compress_isotropically(sim, spec.sigma3, spec.isotropic.tolerance,
                                               spec.isotropic.unbalanced_max, spec.isotropic.max_steps,
                                               events.on_progress, hook, spec.isotropic.stall_steps);
        steps_before += out.isotropic->steps;
        break;
      case JobStage::Triaxial: {
        out.triaxial =
            run_triaxial(sim, spec.sigma3, spec.triaxial, events.on_sample, events.on_shear, hook, events.on_snapshot);
        steps_before += out.triaxial->steps;
        break;
      }
    }
    StageTime t;
    t.stage = stage_name(plan[k]) + attempt;
    t.steps = steps_before - steps_at_start;
    t.resumed = resuming;
    t.steps_this_run = t.resumed ? steps_before - resumed_at_step : t.steps;
    t.seconds = std::chrono::duration<double>(Clock::now() - stage_start).count();
    out.stage_times.push_back(t);
    resuming = false;
    ++k;
    if (rd_at_sigma3 && plan[k - 1] == JobStage::Isotropic) {
      out.rd_attempts.push_back({rd_target, out.prepared->rd, *out.rd_at_sigma3(),
                                 out.prepared->steps + out.isotropic->steps});
      if (const std::optional<double> next = next_rd_target(spec.rd, out.rd_attempts)) {
        rd_target = *next;  // prepare again, from scratch
        out.prepared.reset();
        out.isotropic.reset();
        k = static_cast<std::size_t>(std::find(plan.begin(), plan.end(), JobStage::Sample) - plan.begin());
      }
    }
  }
  if (spec.kind == JobKind::Preparation) out.prepared_state = seal_prepared_sample(spec, *out.prepared, sim);
  out.wall_time_s = std::chrono::duration<double>(Clock::now() - t0).count();
  return out;
}

}  // namespace dem
