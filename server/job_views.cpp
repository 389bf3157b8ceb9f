#include "job_views.hpp"

#include "campaign.hpp"
#include "convert.hpp"
#include "dem/calibration.hpp"

namespace dem::server {

v1::ListJobsResponse list_jobs_view(Store& store, const v1::ListJobsRequest& request) {
  const JobFilter filter{request.state(), request.kind(), request.sweep()};
  JobPage page = store.list_jobs(filter, request.page_size(), request.page_token(), request.newest_first());
  v1::ListJobsResponse response;
  for (v1::Job& job : page.jobs) {
    job.mutable_spec()->clear_packing();
    *response.add_jobs() = std::move(job);
  }
  response.set_next_page_token(page.next_page_token);
  return response;
}

v1::Campaign campaign_view(Store& store, std::int64_t id) {
  const CampaignRecord record = store.campaign(id);
  return campaign_state(record, campaign_experiments(store, record.spec)).view;
}

v1::ListCampaignsResponse campaigns_view(Store& store) {
  v1::ListCampaignsResponse response;
  for (const CampaignRecord& record : store.list_campaigns()) {
    // The view needs the candidates (the planner replays them); the listing then drops them.
    v1::Campaign c = campaign_state(record, campaign_experiments(store, record.spec)).view;
    c.clear_candidates();
    *response.add_campaigns() = std::move(c);
  }
  return response;
}

v1::Defaults defaults_view(v1::JobKind kind) {
  if (kind != v1::JOB_KIND_POROSITY_BOUNDS && kind != v1::JOB_KIND_SAMPLE && kind != v1::JOB_KIND_TRIAXIAL)
    throw invalid_field("kind", std::to_string(static_cast<int>(kind)), "POROSITY_BOUNDS (1), SAMPLE (2), TRIAXIAL (3)");
  v1::Defaults d;
  JobSpec job;  // core's defaults, as `demctl submit KIND` starts from them (job_flags.cpp)
  job.kind = wire::from_proto(kind);
  *d.mutable_job() = wire::to_proto(job);
  // `demctl calibrate` without flags: core's starting parameters on a default triaxial job, the final
  // strain left to the experiment, and the planner's settings.
  JobSpec triaxial;
  triaxial.kind = JobKind::Triaxial;
  JobSpec base = calibration::candidate_spec(triaxial, calibration::Parameters{});
  base.triaxial.final_strain = 0.0;
  *d.mutable_campaign()->mutable_base() = wire::to_proto(base);
  *d.mutable_campaign()->mutable_settings() = wire::to_proto(calibration::Settings{});
  return d;
}

}  // namespace dem::server
