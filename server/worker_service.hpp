#pragma once
// dem.v1.WorkerService over the store (sync gRPC API): leases with long polls, the report stream,
// completion and failure. Lease expiry runs in LeaseReaper.
#include <atomic>
#include <condition_variable>
#include <functional>
#include <mutex>
#include <thread>

#include "auth.hpp"
#include "dem/v1/dem.grpc.pb.h"
#include "sample_hub.hpp"
#include "store.hpp"
#include "worker_rates.hpp"

namespace dem::server {

class WorkerService final : public v1::WorkerService::Service {
 public:
  static constexpr int kMaxWaitMs = 30000;

  /// `auth`: who may call what (nullptr: open); `rates` (nullptr: none) learns each worker's speed
  /// from its reports. Both must outlive the service.
  WorkerService(Store& store, SampleHub& hub, const Authorizer* auth = nullptr, WorkerRates* rates = nullptr)
      : store_(store), hub_(hub), auth_(auth), rates_(rates) {}

  grpc::Status Lease(grpc::ServerContext* context, const v1::LeaseRequest* request,
                     v1::LeaseResponse* response) override;
  grpc::Status Report(grpc::ServerContext* context,
                      grpc::ServerReaderWriter<v1::ReportResponse, v1::ReportRequest>* stream) override;
  grpc::Status Complete(grpc::ServerContext*, const v1::CompleteRequest* request,
                        v1::CompleteResponse* response) override;
  grpc::Status Fail(grpc::ServerContext*, const v1::FailRequest* request, v1::FailResponse* response) override;
  grpc::Status PutCheckpoint(grpc::ServerContext* context, grpc::ServerReader<v1::CheckpointChunk>* reader,
                             v1::PutCheckpointResponse* response) override;
  grpc::Status GetCheckpoint(grpc::ServerContext* context, const v1::GetCheckpointRequest* request,
                             grpc::ServerWriter<v1::CheckpointChunk>* writer) override;
  grpc::Status ReleaseJob(grpc::ServerContext* context, const v1::ReleaseJobRequest* request,
                          v1::ReleaseJobResponse* response) override;
  grpc::Status PutSnapshot(grpc::ServerContext* context, const v1::PutSnapshotRequest* request,
                           v1::PutSnapshotResponse* response) override;
  grpc::Status PutPreparedSample(grpc::ServerContext* context, grpc::ServerReader<v1::CheckpointChunk>* reader,
                                 v1::PutPreparedSampleResponse* response) override;
  grpc::Status GetPreparedSample(grpc::ServerContext* context, const v1::GetPreparedSampleRequest* request,
                                 grpc::ServerWriter<v1::CheckpointChunk>* writer) override;

  /// Checkpoints and prepared samples travel in chunks of at most this many bytes.
  static constexpr std::size_t kCheckpointChunkBytes = 1u << 20;

  /// Lease without gRPC; `cancelled` says whether the caller gave up waiting.
  grpc::Status lease(const v1::LeaseRequest& request, v1::LeaseResponse& response,
                     const std::function<bool()>& cancelled);
  /// One report request of the stream.
  grpc::Status report(const v1::ReportRequest& request, v1::ReportResponse& response);

 private:
  /// Feeds rates_ with an accepted report; never fails the report.
  void note_rate(const v1::ReportRequest& request);
  void end_rate(const std::string& lease_id) {
    if (rates_) rates_->end(lease_id);
  }

  Store& store_;
  SampleHub& hub_;
  const Authorizer* auth_ = nullptr;
  WorkerRates* rates_ = nullptr;
};

/// Background thread: every `period`, RUNNING jobs past their deadline are re-queued.
class LeaseReaper {
 public:
  LeaseReaper(Store& store, std::chrono::milliseconds period = std::chrono::milliseconds(1000));
  ~LeaseReaper();  ///< stops and joins
  void stop();
  /// Leases expired by this reaper since it started (the server's start: /metrics resets on restart).
  std::int64_t expired_total() const { return expired_total_.load(); }

 private:
  void run();
  Store& store_;
  std::chrono::milliseconds period_;
  std::mutex mu_;
  std::condition_variable cv_;
  bool stop_ = false;
  std::atomic<std::int64_t> expired_total_{0};
  std::thread thread_;  // last: it starts in the constructor and uses the members above
};

}  // namespace dem::server
