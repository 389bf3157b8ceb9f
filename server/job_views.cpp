#include "job_views.hpp"

#include "campaign.hpp"

namespace dem::server {

v1::ListJobsResponse list_jobs_view(Store& store, const v1::ListJobsRequest& request) {
  const JobFilter filter{request.state(), request.kind(), request.sweep()};
  JobPage page = store.list_jobs(filter, request.page_size(), request.page_token());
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
  return campaign_state(record, store.experiment(record.spec.experiment())).view;
}

v1::ListCampaignsResponse campaigns_view(Store& store) {
  v1::ListCampaignsResponse response;
  for (const CampaignRecord& record : store.list_campaigns()) {
    // The view needs the candidates (the planner replays them); the listing then drops them.
    v1::Campaign c = campaign_state(record, store.experiment(record.spec.experiment())).view;
    c.clear_candidates();
    *response.add_campaigns() = std::move(c);
  }
  return response;
}

}  // namespace dem::server
