#pragma once
// A job: one of the service's protocols (porosity bounds, a sample at a target RD, a drained
// triaxial test, and the preparation a sweep's jobs share) with all its inputs, run start to end by run_job. `demctl run` and dem-worker both
// call run_job, so a job gives the same results, bit for bit, in-process and through the service.
// SI units throughout.
#include <cstdint>
#include <functional>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "dem/checkpoint.hpp"
#include "dem/material.hpp"
#include "dem/sample_preparation.hpp"
#include "dem/triaxial_shear.hpp"

namespace dem {

/// Preparation: the sample at rd as prepare_sample leaves it at refd.sigma0 (no isotropic
/// compression), whose state (JobOutcome::prepared_state) sample and triaxial jobs of the same
/// material, sample, refd, bounds and rd start from (JobSpec::prepared_sample).
enum class JobKind { PorosityBounds, Sample, Triaxial, Preparation };
/// "porosity-bounds" | "sample" | "triaxial" | "preparation"
const char* job_kind_name(JobKind kind);

/// Where JobSpec::rd is meant (issue 20). Preparation: the sample as prepared at refd.sigma0 (eq. 8
/// at the REFD wall stress, before the isotropic compression, which then densifies it: one prepared
/// sample serves every sigma3). Sigma3: the sample after the isotropic compression to sigma3, as a
/// laboratory and the paper's Table 3 report it; run_job then prepares the sample again at corrected
/// targets until the RD at sigma3 is within kRdAtSigma3Tolerance (at most kRdAtSigma3MaxAttempts).
enum class RdAt { Preparation = 0, Sigma3 = 1 };
/// "prepared" | "sigma3" (demctl's --rd-at values, result.json's "rd_at")
const char* rd_at_name(RdAt at);

/// rd_at Sigma3: how far the RD at sigma3 may miss JobSpec::rd [fraction: 0.005 = half a point of
/// RD]. The issue asks for 1 point; half of it leaves a margin.
inline constexpr double kRdAtSigma3Tolerance = 0.005;
/// rd_at Sigma3: preparations tried at most (each from scratch: REFD path, sample, compression),
/// besides one repetition of the closest when the last one tried is not it.
inline constexpr int kRdAtSigma3MaxAttempts = 4;

/// Settings of compress_isotropically.
struct IsotropicParams {
  double tolerance = 0.01;       ///< every wall within this fraction of sigma_3
  double unbalanced_max = 1e-2;  ///< and the packing stable
  long max_steps = 20'000'000;
  long stall_steps = StallWatch::kDefaultMinWindow;  ///< as RefdParams::stall_steps (not an input of the result)
  void validate() const;
};

struct JobSpec {
  JobKind kind = JobKind::PorosityBounds;
  Material material;
  SampleSpec sample;   ///< sample.threads is how the job runs, not what it computes
  RefdParams refd;
  double rd = 0.0;      ///< target relative density, fraction 0..1 (sample, triaxial), where rd_at says
  /// Where rd is meant: the prepared sample at sigma0 (default), or the sample at sigma3 (sample and
  /// triaxial jobs that prepare their sample: no packing, no prepared_sample).
  RdAt rd_at = RdAt::Preparation;
  double sigma3 = 0.0;  ///< confining stress sigma_3 [Pa] (sample: the compression's; triaxial: also the shear's)
  /// Porosity bounds to use (sample, triaxial). Unset: run_job finds them first. When they come from
  /// an earlier porosity-bounds job they carry its REFD path, and the sample is the same as if run_job
  /// had found them itself.
  std::optional<PorosityBounds> bounds;
  bool bounds_given = false;  ///< the user gave n_min, n_max (no path)
  IsotropicParams isotropic;
  TriaxialParams triaxial;
  /// Triaxial only: a packing (../shared/bench format, as text) to compress and shear instead of
  /// preparing a sample; the RD is then known only when bounds are given.
  std::string packing;
  std::string packing_name;  ///< where the packing came from, for messages and the record
  /// Sample, triaxial: the prepared_state of a preparation job of the same material, sample, refd,
  /// bounds and rd (bounds required). run_job loads it as a checkpoint resume would and goes on with
  /// isotropic compression, instead of preparing the sample: the same results, bit for bit.
  std::string prepared_sample;
  std::string prepared_sample_source;  ///< where it came from ("preparation job 12"), for the record

  static constexpr std::size_t kMaxPackingNameBytes = 4096;  ///< packing_name (a file path)
  /// The field of the crossing check (paper 2.2), a rule of two fields; its InputError's value is
  /// check_not_crossable's explanation.
  static constexpr const char* kCrossingField = "sample.angularity, sample.rmax_over_rmin";

  /// Throws InputError naming the field (its wire name: "sigma3_pa", "triaxial.final_strain"), the
  /// value and the allowed range. A given packing must parse, be physically placed and stay within
  /// `limits`, like sample.elements.
  void validate(const JobLimits& limits = {}) const;
  /// A calibration campaign's base job, whose rd, sigma3 and (when 0) triaxial.final_strain the
  /// server takes from the experiment: every rule of validate() but those on rd and sigma3, and the
  /// rules that depend on an unset final strain held for the largest one (kMaxFinalStrain).
  void validate_campaign_base(const JobLimits& limits = {}) const;

 private:
  /// What every kind is checked for: material, refd, the sample or packing, the fields that only
  /// some kinds may have.
  void validate_common(const JobLimits& limits) const;
};

/// Where a checkpoint was taken.
struct CheckpointInfo {
  std::string stage;          ///< stage label as passed to on_stage, e.g. "3/4 isotropic compression"
  long step = 0;              ///< time steps of the job so far, all stages together
  long samples_emitted = 0;   ///< on_sample calls before this checkpoint: the next sample is number samples_emitted + 1
};

/// Events of a running job, for a progress line or a stream. Any of them may throw to stop the job
/// (e.g. JobCancelled); run_job lets the exception through.
struct JobEvents {
  std::function<void(const std::string& stage)> on_stage;  ///< "1/3 porosity bounds", ...
  ProgressFn on_progress;
  SampleFn on_sample;
  ShearProgressFn on_shear;  ///< triaxial: the state every few hundred steps
  /// Polled at safe points (every few tens to hundred steps, in every stage); true: take a checkpoint now.
  std::function<bool()> checkpoint_due;
  /// Receives the checkpoint blob (self-contained). May throw (e.g. JobCancelled) to stop the job right after it.
  std::function<void(const CheckpointInfo&, std::string blob)> on_checkpoint;
  /// Triaxial: each snapshot of spec.triaxial.snapshot_strains as it is taken (run_triaxial).
  SnapshotFn on_snapshot;
};

/// Thrown by an event handler to stop a job on request.
class JobCancelled : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// One stage of a run as timed by this process (not checkpointed: like wall_time_s, a resumed run
/// counts only its own part, and the stage it resumed in has resumed = true and steps_this_run
/// counted from the checkpoint's step).
struct StageTime {
  std::string stage;        ///< "porosity bounds", "sample at RD", "isotropic compression", "triaxial"
  long steps = 0;           ///< the stage's time steps, from its start
  long steps_this_run = 0;  ///< of them, in this process
  double seconds = 0.0;     ///< wall time of this process in the stage [s]
  bool resumed = false;
};

/// How far the RD a prepared sample reaches (at sigma0, eq. 8) may miss its target before the job
/// warns [fraction: 0.10 = 10 points of RD]. The preparation stops at the first state at or beyond
/// the target porosity and stabilises: at 8,000 elements it lands within 0.1 point of RD 73 %, at a
/// few hundred within 2 points at RD 50 and 75 (test_sample_preparation) but up to 6 near n_min, where
/// one friction decrement collapses a small sample by several points (test_triaxial_job). Bounds that
/// do not fit the material (n_min, n_max given from elsewhere) land tens of points off; such a job
/// still succeeds, with a warning (JobOutcome::warnings) in result.json and on the job, so that its
/// curves are never taken for the RD asked for.
inline constexpr double kMaxRdMiss = 0.10;

/// rd_at Sigma3: one preparation tried, compressed to sigma3.
struct RdAttempt {
  double target_rd = 0.0;     ///< the preparation's target RD (fraction, at sigma0)
  double rd_prepared = 0.0;   ///< RD the prepared sample reached at sigma0 (SampleResult::rd)
  double rd_at_sigma3 = 0.0;  ///< RD after the isotropic compression to sigma3
  long steps = 0;             ///< time steps of the preparation and the compression
};

/// rd_at Sigma3: the preparation target of the attempt after `attempts` (in order, at least one) to
/// reach RD `wanted` at sigma3, or nothing when the search is over (the last attempt is then the
/// closest of all). Attempt 2: the first target moved by the miss; later ones: the secant through the
/// last two (target, reached) pairs (the miss again when they give no rising line); targets clamped
/// to [0, 1]. Over: within kRdAtSigma3Tolerance, or kRdAtSigma3MaxAttempts tried, or a target tried
/// before (the clamp binds); then, unless the last attempt is the closest, the closest once more (a
/// preparation is deterministic: the same sample, bit for bit).
std::optional<double> next_rd_target(double wanted, const std::vector<RdAttempt>& attempts);

struct JobOutcome {
  PorosityBounds bounds;          ///< found (porosity-bounds; others without given bounds) or used
  bool bounds_found = false;      ///< this run found them
  bool bounds_known = false;      ///< false only for a packing without bounds
  std::optional<SampleResult> prepared;     ///< sample, triaxial (not from a packing)
  std::optional<IsotropicResult> isotropic; ///< sample, triaxial
  std::optional<TriaxialResult> triaxial;
  int packing_elements = 0;       ///< elements read from the packing
  bool prepared_shared = false;   ///< `prepared` came from spec.prepared_sample (not prepared here)
  /// Preparation: the prepared sample (SampleResult and Simulation state, checkpoint-sealed and
  /// tied to the preparation fields of the spec) for JobSpec::prepared_sample.
  std::string prepared_state;
  double wall_time_s = 0.0;
  std::vector<StageTime> stage_times;  ///< the stages run by this process, in order
  /// rd_at Sigma3 (sample, triaxial): RD wanted at sigma3 [fraction], sigma3 [Pa] and the attempts so
  /// far, in order; the last one is the sample the job went on with.
  RdAt rd_at = RdAt::Preparation;
  double rd_wanted = 0.0;
  double rd_sigma3 = 0.0;
  std::vector<RdAttempt> rd_attempts;
  /// After isotropic compression (sample, triaxial), or as prepared (preparation): porosity, and RD
  /// when the bounds are known.
  double porosity() const { return isotropic ? isotropic->porosity : prepared ? prepared->porosity : 0.0; }
  std::optional<double> rd() const;
  /// RD of the prepared sample at sigma0 (eq. 8; not for a packing), and after the isotropic
  /// compression to sigma3 (sample, triaxial), when known.
  std::optional<double> rd_prepared() const;
  std::optional<double> rd_at_sigma3() const;
  /// What the user must know although the job succeeded, one sentence each: a prepared sample whose
  /// RD misses its target by more than kMaxRdMiss; rd_at Sigma3, an RD at sigma3 more than
  /// kRdAtSigma3Tolerance off (out of reach, or not reached in the attempts). Empty when there is
  /// nothing to say.
  std::vector<std::string> warnings() const;
};

/// Runs the job. Throws std::invalid_argument for a bad spec (before any work), std::runtime_error
/// when a protocol cannot finish, or whatever an event handler throws.
///
/// Checkpoints (dem/checkpoint.hpp has the format): when both events.checkpoint_due and
/// events.on_checkpoint are set, checkpoint_due is polled at every safe point (REFD stages: every 50
/// steps while not yet stable; isotropic compression and triaxial shear: every 100 steps), and when
/// it returns true the blob goes to on_checkpoint.
///
/// resume_from empty: a fresh run. Otherwise the blob of a checkpoint of THIS spec (sample.threads
/// may differ): the run continues from it; on_stage is called again with the label of the stage it
/// resumes in (then with the later ones); on_sample then receives only the samples after
/// info.samples_emitted; the returned outcome equals the uninterrupted run's (triaxial.samples
/// complete from the first sample, bounds, prepared, isotropic, macro), except wall_time_s.
/// Throws CheckpointError (message says why) for a corrupt/truncated blob, another format version,
/// or a blob of another spec.
JobOutcome run_job(const JobSpec& spec, const JobEvents& events = {}, const std::string& resume_from = {});
/// FNV-1a 64 of every field a prepared sample depends on: material, sample (not threads), refd,
/// bounds with their path, rd (and rd_at when Sigma3). Not sigma3, isotropic, triaxial. A prepared sample carries it; run_job
/// refuses one of another fingerprint.
std::uint64_t prepared_sample_fingerprint(const JobSpec& spec);
/// The header of a checkpoint without resuming it. Throws CheckpointError.
CheckpointInfo read_checkpoint_info(const std::string& blob);
/// The fingerprint of a spec stored in its checkpoints: FNV-1a 64 of a canonical encoding of every
/// field that affects results (not sample.threads, packing_name, triaxial.snapshot_strains).
std::uint64_t job_spec_fingerprint(const JobSpec& spec);

}  // namespace dem
