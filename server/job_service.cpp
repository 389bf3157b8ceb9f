#include "job_service.hpp"

#include <google/protobuf/util/message_differencer.h>

#include <chrono>

#include "job_views.hpp"
#include "submission.hpp"
#include "grpc_status.hpp"

namespace dem::server {
namespace {

constexpr int kSamplesPerRound = 500;
constexpr std::chrono::milliseconds kWatchPoll{500};

bool same(const google::protobuf::Message& a, const google::protobuf::Message& b) {
  return google::protobuf::util::MessageDifferencer::Equals(a, b);
}

}  // namespace

grpc::Status JobService::SubmitJob(grpc::ServerContext* context, const v1::SubmitJobRequest* request,
                                   v1::SubmitJobResponse* response) {
  return serve(auth_, context, rpc::kSubmitJob, [&](const Caller& caller) {
    *response = submit(*request, caller);
    return grpc::Status::OK;
  });
}

v1::SubmitJobResponse JobService::submit(const v1::SubmitJobRequest& request, const Caller& caller) {
  v1::SubmitJobResponse response;
  if (request.validate_only()) {
    validate_submission(request.spec(), request.sweep(), store_.limits());
    return response;
  }
  *response.mutable_job() = store_.submit(request.spec(), request.sweep(), caller);
  return response;
}

grpc::Status JobService::GetJob(grpc::ServerContext* context, const v1::GetJobRequest* request, v1::Job* response) {
  return serve(auth_, context, rpc::kGetJob, [&](const Caller&) {
    *response = store_.get_job(request->id());
    return grpc::Status::OK;
  });
}

grpc::Status JobService::ListJobs(grpc::ServerContext* context, const v1::ListJobsRequest* request,
                                  v1::ListJobsResponse* response) {
  return serve(auth_, context, rpc::kListJobs, [&](const Caller&) {
    *response = list_jobs_view(store_, *request);
    return grpc::Status::OK;
  });
}

grpc::Status JobService::CancelJob(grpc::ServerContext* context, const v1::CancelJobRequest* request, v1::Job* response) {
  return serve(auth_, context, rpc::kCancelJob, [&](const Caller& caller) {
    *response = store_.cancel(request->id(), caller);
    return grpc::Status::OK;
  });
}

grpc::Status JobService::WatchJob(grpc::ServerContext* context, const v1::WatchJobRequest* request,
                                  grpc::ServerWriter<v1::WatchJobResponse>* writer) {
  return serve(auth_, context, rpc::kWatchJob, [&](const Caller&) {
    return watch(
        *request, [&](const v1::WatchJobResponse& event) { return writer->Write(event); },
        [&] { return context->IsCancelled(); });
  });
}

grpc::Status JobService::watch(const v1::WatchJobRequest& request,
                               const std::function<bool(const v1::WatchJobResponse&)>& write,
                               const std::function<bool()>& cancelled) {
  return guarded("WatchJob", [&]() -> grpc::Status {
    const std::int64_t id = request.id();
    const grpc::Status gone(grpc::StatusCode::CANCELLED, "the watcher went away");
    std::uint64_t version = hub_.version(id);
    v1::Job job = store_.get_job(id);
    v1::WatchJobResponse event;
    *event.mutable_job() = job;
    if (!write(event)) return gone;
    v1::JobState last_state = job.state();
    v1::Progress last_progress = job.progress();
    std::int64_t last_seq = request.after_seq();
    for (;;) {
      // Samples first, then the job: once the job reads as ended, one more pass sends any sample
      // committed between the two reads (no sample is stored after the job ends).
      bool more = false;
      do {
        const std::vector<v1::Sample> samples = store_.samples_after(id, last_seq, kSamplesPerRound);
        for (const v1::Sample& s : samples) {
          event.Clear();
          *event.mutable_sample() = s;
          if (!write(event)) return gone;
          last_seq = s.seq();
        }
        more = static_cast<int>(samples.size()) == kSamplesPerRound;
        if (more && cancelled()) return gone;
      } while (more);
      job = store_.get_job(id);
      if (is_terminal(job.state())) {
        for (;;) {
          const std::vector<v1::Sample> samples = store_.samples_after(id, last_seq, kSamplesPerRound);
          if (samples.empty()) break;
          for (const v1::Sample& s : samples) {
            event.Clear();
            *event.mutable_sample() = s;
            if (!write(event)) return gone;
            last_seq = s.seq();
          }
        }
        event.Clear();
        *event.mutable_job() = job;
        if (!write(event)) return gone;
        return grpc::Status::OK;
      }
      if (!same(job.progress(), last_progress)) {
        last_progress = job.progress();
        event.Clear();
        *event.mutable_progress() = last_progress;
        if (!write(event)) return gone;
      }
      if (job.state() != last_state) {
        last_state = job.state();
        event.Clear();
        *event.mutable_job() = job;
        if (!write(event)) return gone;
      }
      if (cancelled()) return gone;
      if (!hub_.wait(id, version, kWatchPoll)) {
        return {grpc::StatusCode::UNAVAILABLE, "dem-server is shutting down"};
      }
      version = hub_.version(id);
    }
  });
}

grpc::Status JobService::GetResults(grpc::ServerContext* context, const v1::GetResultsRequest* request,
                                    v1::GetResultsResponse* response) {
  return serve(auth_, context, rpc::kGetResults, [&](const Caller&) {
    JobResults r = store_.results(request->id());
    *response->mutable_job() = std::move(r.job);
    response->set_result_json(std::move(r.result_json));
    for (v1::Sample& s : r.samples) *response->add_samples() = std::move(s);
    return grpc::Status::OK;
  });
}

grpc::Status JobService::GetSnapshots(grpc::ServerContext* context, const v1::GetSnapshotsRequest* request,
                                      grpc::ServerWriter<v1::Snapshot>* writer) {
  return serve(auth_, context, rpc::kGetSnapshots, [&](const Caller&) {
    for (int index : store_.snapshot_indexes(request->id())) {
      if (context->IsCancelled()) return grpc::Status(grpc::StatusCode::CANCELLED, "GetSnapshots: cancelled");
      std::optional<v1::Snapshot> s = store_.snapshot(request->id(), index);
      if (s && !writer->Write(*s)) return grpc::Status(grpc::StatusCode::CANCELLED, "GetSnapshots: client gone");
    }
    return grpc::Status::OK;
  });
}

grpc::Status JobService::GetDefaults(grpc::ServerContext* context, const v1::GetDefaultsRequest* request,
                                     v1::Defaults* response) {
  return serve(auth_, context, rpc::kGetDefaults, [&](const Caller&) {
    *response = defaults_view(request->kind());
    return grpc::Status::OK;
  });
}

grpc::Status JobService::ListSweeps(grpc::ServerContext* context, const v1::ListSweepsRequest*,
                                    v1::ListSweepsResponse* response) {
  return serve(auth_, context, rpc::kListSweeps, [&](const Caller&) {
    for (v1::Sweep& s : store_.list_sweeps()) *response->add_sweeps() = std::move(s);
    return grpc::Status::OK;
  });
}

grpc::Status JobService::ImportExperiment(grpc::ServerContext* context, const v1::ImportExperimentRequest* request,
                                          v1::Experiment* response) {
  return serve(auth_, context, rpc::kImportExperiment, [&](const Caller& caller) {
    *response = store_.import_experiment(prepare_experiment(request->experiment()), caller.name);
    return grpc::Status::OK;
  });
}

grpc::Status JobService::GetExperiment(grpc::ServerContext* context, const v1::GetExperimentRequest* request,
                                       v1::Experiment* response) {
  return serve(auth_, context, rpc::kGetExperiment, [&](const Caller&) {
    *response = store_.experiment(request->name());
    return grpc::Status::OK;
  });
}

grpc::Status JobService::ListExperiments(grpc::ServerContext* context, const v1::ListExperimentsRequest*,
                                         v1::ListExperimentsResponse* response) {
  return serve(auth_, context, rpc::kListExperiments, [&](const Caller&) {
    for (v1::Experiment& e : store_.list_experiments()) *response->add_experiments() = std::move(e);
    return grpc::Status::OK;
  });
}

grpc::Status JobService::StartCampaign(grpc::ServerContext* context, const v1::StartCampaignRequest* request,
                                       v1::Campaign* response) {
  return serve(auth_, context, rpc::kStartCampaign, [&](const Caller& caller) {
    *response = start_campaign(*request, caller);
    return grpc::Status::OK;
  });
}

v1::Campaign JobService::start_campaign(const v1::StartCampaignRequest& request, const Caller& caller) {
  const std::vector<v1::Experiment> experiments = campaign_experiments(store_, request.spec());
  const v1::CampaignSpec spec = complete_campaign_spec(request.spec(), experiments, store_.limits());
  const CampaignRecord record = store_.create_campaign(spec, caller.name);
  v1::Campaign view = campaign_state(record, experiments).view;
  if (campaigns_) campaigns_->wake();
  return view;
}

grpc::Status JobService::GetCampaign(grpc::ServerContext* context, const v1::GetCampaignRequest* request,
                                     v1::Campaign* response) {
  return serve(auth_, context, rpc::kGetCampaign, [&](const Caller&) {
    *response = campaign_view(store_, request->id());
    return grpc::Status::OK;
  });
}

grpc::Status JobService::ListCampaigns(grpc::ServerContext* context, const v1::ListCampaignsRequest*,
                                       v1::ListCampaignsResponse* response) {
  return serve(auth_, context, rpc::kListCampaigns, [&](const Caller&) {
    *response = campaigns_view(store_);
    return grpc::Status::OK;
  });
}

grpc::Status JobService::CancelCampaign(grpc::ServerContext* context, const v1::CancelCampaignRequest* request,
                                        v1::Campaign* response) {
  return serve(auth_, context, rpc::kCancelCampaign, [&](const Caller& caller) {
    const CampaignRecord record = store_.cancel_campaign(request->id(), caller);
    *response = campaign_state(record, campaign_experiments(store_, record.spec)).view;
    return grpc::Status::OK;
  });
}

}  // namespace dem::server
