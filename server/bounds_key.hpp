#pragma once
// Which porosity-bounds run, and which prepared sample, a job needs: the keys under which the server
// caches (and shares) the results of porosity-bounds and preparation jobs.
#include <string>

#include "dem/v1/dem.pb.h"

namespace dem::server {

/// A canonical text of everything a porosity-bounds run depends on (dem::preparation_key): every
/// material field, every sample field (seed included) and every REFD field. Not threads, rd,
/// sigma3, the isotropic or triaxial parameters. `spec` has a valid kind.
std::string bounds_key(const v1::JobSpec& spec);

/// A sample, triaxial or preparation job without bounds and without a packing: it must wait for
/// porosity bounds.
bool needs_bounds(const v1::JobSpec& spec);

/// The spec of the porosity-bounds job that finds what `spec` needs (same material, sample, refd).
v1::JobSpec bounds_job_spec(const v1::JobSpec& spec);

/// bounds_key's inputs plus the target rd and a sigma3 rd_at (dem::prepared_key): everything prepare_sample depends on
/// (the bounds follow from the bounds key). Not sigma3, the isotropic or triaxial parameters, threads.
std::string prepared_key(const v1::JobSpec& spec);

/// A sample or triaxial job whose bounds the server finds (needs_bounds) starts from a shared
/// prepared sample. Jobs with their own bounds (given n_min, n_max) or a packing prepare as before,
/// and so do jobs with rd_at sigma3 (their preparation's target depends on sigma3), after the bounds.
bool shares_prepared_sample(const v1::JobSpec& spec);

/// The spec of the preparation job that prepares what `spec` needs (same material, sample, refd, rd).
v1::JobSpec preparation_job_spec(const v1::JobSpec& spec);

}  // namespace dem::server
