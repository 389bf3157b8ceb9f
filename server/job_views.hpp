#pragma once
// What the JobService read calls answer, built from the store: shared by the gRPC handlers and the
// dashboard's JSON API (http_dashboard.hpp), so both show the same thing. Throw what the store
// throws (RequestError for bad or unknown ids).
#include <cstdint>

#include "dem/v1/dem.pb.h"
#include "store.hpp"

namespace dem::server {

/// One page of jobs; a listing leaves out packings (up to 256 MiB each), GetJob has the whole spec.
v1::ListJobsResponse list_jobs_view(Store& store, const v1::ListJobsRequest& request);
/// The campaign as the user sees it: the planner replayed over its stored history, candidates included.
v1::Campaign campaign_view(Store& store, std::int64_t id);
/// Every campaign, without candidates.
v1::ListCampaignsResponse campaigns_view(Store& store);
/// GetDefaults: core's defaults of a job of `kind` (porosity bounds, sample, triaxial) and of a
/// campaign, converted as every spec is. Throws RequestError (InvalidArgument) for another kind.
v1::Defaults defaults_view(v1::JobKind kind);

}  // namespace dem::server
