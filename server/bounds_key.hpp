#pragma once
// Which porosity-bounds run a job needs: the key under which the server caches (and shares) the
// result of a porosity-bounds job.
#include <string>

#include "dem/v1/dem.pb.h"

namespace dem::server {

/// A canonical text of everything a porosity-bounds run depends on: every material field, every
/// sample field (seed included) and every REFD field, doubles as %.17g. Not threads, rd, sigma3,
/// the isotropic or triaxial parameters.
std::string bounds_key(const v1::JobSpec& spec);

/// A sample or triaxial job without bounds and without a packing: it must wait for porosity bounds.
bool needs_bounds(const v1::JobSpec& spec);

/// The spec of the porosity-bounds job that finds what `spec` needs (same material, sample, refd).
v1::JobSpec bounds_job_spec(const v1::JobSpec& spec);

}  // namespace dem::server
