#include "bounds_key.hpp"

#include "convert.hpp"
#include "dem/result_inputs.hpp"

namespace dem::server {

// The lists themselves are core's (dem/result_inputs.hpp), shared with the fingerprints of
// checkpoints and prepared samples; threads do not matter to them.
std::string bounds_key(const v1::JobSpec& spec) { return dem::preparation_key(wire::from_proto(spec, 1)); }

bool needs_bounds(const v1::JobSpec& spec) {
  return (spec.kind() == v1::JOB_KIND_SAMPLE || spec.kind() == v1::JOB_KIND_TRIAXIAL ||
          spec.kind() == v1::JOB_KIND_PREPARATION) &&
         !spec.has_bounds() && spec.packing().empty();
}

v1::JobSpec bounds_job_spec(const v1::JobSpec& spec) {
  v1::JobSpec b;
  b.set_kind(v1::JOB_KIND_POROSITY_BOUNDS);
  *b.mutable_material() = spec.material();
  *b.mutable_sample() = spec.sample();
  *b.mutable_refd() = spec.refd();
  return b;
}

std::string prepared_key(const v1::JobSpec& spec) { return dem::prepared_key(wire::from_proto(spec, 1)); }

bool shares_prepared_sample(const v1::JobSpec& spec) {
  // rd_at sigma3: the preparation's target depends on sigma3 (and is found by trying): the job
  // prepares its own sample, and waits only for the bounds.
  return (spec.kind() == v1::JOB_KIND_SAMPLE || spec.kind() == v1::JOB_KIND_TRIAXIAL) && needs_bounds(spec) &&
         spec.prepared_sample_job() == 0 && spec.rd_at() == v1::RD_AT_PREPARATION;
}

v1::JobSpec preparation_job_spec(const v1::JobSpec& spec) {
  v1::JobSpec p = bounds_job_spec(spec);
  p.set_kind(v1::JOB_KIND_PREPARATION);
  p.set_rd(spec.rd());
  return p;
}

}  // namespace dem::server
