#pragma once
// dem.v1.JobService over the store (sync gRPC API).
#include <functional>

#include "auth.hpp"
#include "campaign.hpp"
#include "dem/v1/dem.grpc.pb.h"
#include "sample_hub.hpp"
#include "store.hpp"

namespace dem::server {

class JobService final : public v1::JobService::Service {
 public:
  /// `auth`: who may call what (nullptr: open); it must outlive the service.
  /// `campaigns`: woken when a campaign starts (nullptr: none, e.g. in tests of the job calls).
  JobService(Store& store, SampleHub& hub, const Authorizer* auth = nullptr, CampaignDriver* campaigns = nullptr)
      : store_(store), hub_(hub), auth_(auth), campaigns_(campaigns) {}

  grpc::Status SubmitJob(grpc::ServerContext*, const v1::SubmitJobRequest* request,
                         v1::SubmitJobResponse* response) override;
  grpc::Status GetJob(grpc::ServerContext*, const v1::GetJobRequest* request, v1::Job* response) override;
  grpc::Status ListJobs(grpc::ServerContext*, const v1::ListJobsRequest* request,
                        v1::ListJobsResponse* response) override;
  grpc::Status CancelJob(grpc::ServerContext*, const v1::CancelJobRequest* request, v1::Job* response) override;
  grpc::Status WatchJob(grpc::ServerContext* context, const v1::WatchJobRequest* request,
                        grpc::ServerWriter<v1::WatchJobResponse>* writer) override;
  grpc::Status GetResults(grpc::ServerContext*, const v1::GetResultsRequest* request,
                          v1::GetResultsResponse* response) override;
  grpc::Status ListSweeps(grpc::ServerContext*, const v1::ListSweepsRequest* request,
                          v1::ListSweepsResponse* response) override;
  grpc::Status ImportExperiment(grpc::ServerContext*, const v1::ImportExperimentRequest* request,
                                v1::Experiment* response) override;
  grpc::Status GetExperiment(grpc::ServerContext*, const v1::GetExperimentRequest* request,
                             v1::Experiment* response) override;
  grpc::Status ListExperiments(grpc::ServerContext*, const v1::ListExperimentsRequest* request,
                               v1::ListExperimentsResponse* response) override;
  grpc::Status StartCampaign(grpc::ServerContext*, const v1::StartCampaignRequest* request,
                             v1::Campaign* response) override;
  grpc::Status GetCampaign(grpc::ServerContext*, const v1::GetCampaignRequest* request, v1::Campaign* response) override;
  grpc::Status ListCampaigns(grpc::ServerContext*, const v1::ListCampaignsRequest* request,
                             v1::ListCampaignsResponse* response) override;
  grpc::Status CancelCampaign(grpc::ServerContext*, const v1::CancelCampaignRequest* request,
                              v1::Campaign* response) override;
  grpc::Status GetDefaults(grpc::ServerContext*, const v1::GetDefaultsRequest* request, v1::Defaults* response) override;
  /// One message per stored snapshot, in index order, read one at a time from the store.
  grpc::Status GetSnapshots(grpc::ServerContext* context, const v1::GetSnapshotsRequest* request,
                            grpc::ServerWriter<v1::Snapshot>* writer) override;

  // The bodies of the calls that act, given who calls (authorized already): the gRPC handlers and the
  // dashboard's JSON API (http_dashboard.hpp) run these, so both submit, check and start alike.
  // They throw what the store throws (RequestError).

  /// SubmitJob: validate_only checks the spec and sweep as a submission is checked and stores nothing
  /// (the reply has no job); otherwise the job is stored.
  v1::SubmitJobResponse submit(const v1::SubmitJobRequest& request, const Caller& caller);
  /// StartCampaign: the spec completed from the experiment, stored, the driver woken.
  v1::Campaign start_campaign(const v1::StartCampaignRequest& request, const Caller& caller);

  /// WatchJob without gRPC: `write` sends one event (false: the client is gone), `cancelled` says
  /// whether the client gave up. Returns when the job has ended and everything was sent.
  grpc::Status watch(const v1::WatchJobRequest& request, const std::function<bool(const v1::WatchJobResponse&)>& write,
                     const std::function<bool()>& cancelled);

 private:
  Store& store_;
  SampleHub& hub_;
  const Authorizer* auth_ = nullptr;
  CampaignDriver* campaigns_ = nullptr;
};

}  // namespace dem::server
