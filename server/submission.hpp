#pragma once
// What a submission may ask for: the job spec's own ranges (core's JobSpec::validate, given the
// operator's limits for this server) plus the wire's own rules (sweep names, fields only the server
// sets). Checked before anything is written.
#include <cstddef>
#include <cstdint>
#include <string>

#include "dem/job_limits.hpp"
#include "dem/v1/dem.pb.h"
#include "request_error.hpp"

namespace dem::server {

struct SubmissionLimits {
  std::int32_t max_elements = 200'000;          ///< elements per job (paper: 8,000), also of a given packing
  std::int64_t max_packing_bytes = 64ll << 20;  ///< a given packing's text [bytes]
  std::int64_t max_sweep_jobs = 10'000;         ///< jobs in one sweep (checked by the store)
  std::int64_t max_unfinished_per_owner = 10'000;  ///< waiting + queued + running jobs of one token (store)
  /// What JobSpec::validate checks of these (elements, packing bytes), with where they come from.
  dem::JobLimits job_limits() const;
};

/// Bounds of what workers report (their jobs' inputs are core's: JobSpec::validate).
inline constexpr std::size_t kMaxWorkerTextBytes = 200;  ///< a worker's name, progress.stage, progress.phase
inline constexpr std::size_t kMaxWarningBytes = 1000;   ///< one of a result's warnings
inline constexpr int kMaxWarnings = 20;                 ///< warnings of one result
inline constexpr std::size_t kMaxSourceBytes = 1000;    ///< an experiment's source (a file name)

/// True for a name of 1 to max_length characters of [A-Za-z0-9._-] (sweeps, experiments).
bool valid_resource_name(const std::string& name, std::size_t max_length);
/// valid_resource_name(name, 64).
bool valid_sweep_name(const std::string& name);

/// Throws RequestError(InvalidArgument) naming the field, the value and the allowed range. Also parses
/// a given packing (its text must be a valid packing of at most limits.max_elements elements). Has no
/// side effects.
void validate_submission(const v1::JobSpec& spec, const std::string& sweep, const SubmissionLimits& limits);

/// Porosity bounds (given with a spec, found by a worker, or cached): 0 <= n_min < n_max < 1 (core's
/// rule), a path of valid points, steps >= 0. Throws RequestError(InvalidArgument) naming the field.
void validate_bounds(const v1::PorosityBounds& bounds);

/// A worker's result (Complete of a job of `kind`) is checked like user input, with the same
/// messages: the bounds (a porosity-bounds job's result, the others' bounds used) 0 <= n_min < n_max
/// < 1 with a valid path and steps >= 0, porosity in [0, 1) (0: none), rd_reached, rd_prepared,
/// rd_at_sigma3 and the macro parameters finite, at most dem::kRdAtSigma3MaxAttempts + 1 rd_attempts
/// (finite, steps >= 0), result_json one JSON object (JSON numbers are finite), at most kMaxWarnings
/// warnings of at most kMaxWarningBytes without control characters. Throws
/// RequestError(InvalidArgument) naming the field, the value and the allowed range.
void validate_upload(const v1::CompleteRequest& request, v1::JobKind kind);

/// One triaxial sample of a worker's Report (samples[k]), checked like user input: every number
/// finite, step >= 0 and after previous_step (the step of the sample before it, -1 for the first),
/// time_s, coordination, rotation_rad and unbalanced >= 0, porosity in [0, 1). seq is the store's
/// (contiguous from 1). Throws RequestError(InvalidArgument) naming the field, the value and the range.
void validate_sample(const v1::Sample& sample, int k, std::int64_t previous_step);

/// Text from outside that listings, logs and terminals show (a worker's name, a stage, an
/// experiment's source): at most max_bytes without control characters. The refusal gives its size,
/// never its bytes. Throws RequestError(InvalidArgument) naming the field.
void validate_outside_text(const std::string& field, const std::string& text, std::size_t max_bytes);

/// A worker's name (Lease): 1 to kMaxWorkerTextBytes bytes without control characters (it reaches
/// the log, `demctl jobs` and the dashboard). Throws RequestError(InvalidArgument) with its size.
void validate_worker_name(const std::string& worker);

/// A worker's progress: stage and phase at most kMaxWorkerTextBytes without control characters
/// (they reach listings, logs and terminals), every number finite, fraction in [0, 1], step >= 0,
/// porosity in [0, 1), mean_stress_pa, unbalanced_ratio and unbalanced_max >= 0. Throws
/// RequestError(InvalidArgument) naming the field.
void validate_progress(const v1::Progress& progress);

}  // namespace dem::server
