#pragma once
// dem.v1.WorkerService over the store (sync gRPC API): leases with long polls, the report stream,
// completion and failure. Lease expiry runs in LeaseReaper.
#include <condition_variable>
#include <functional>
#include <mutex>
#include <thread>

#include "auth.hpp"
#include "dem/v1/dem.grpc.pb.h"
#include "sample_hub.hpp"
#include "store.hpp"

namespace dem::server {

class WorkerService final : public v1::WorkerService::Service {
 public:
  static constexpr int kMaxWaitMs = 30000;

  /// `auth`: who may call what (nullptr: open); it must outlive the service.
  WorkerService(Store& store, SampleHub& hub, const Authorizer* auth = nullptr)
      : store_(store), hub_(hub), auth_(auth) {}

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

  /// Checkpoints travel in chunks of at most this many bytes.
  static constexpr std::size_t kCheckpointChunkBytes = 1u << 20;

  /// Lease without gRPC; `cancelled` says whether the caller gave up waiting.
  grpc::Status lease(const v1::LeaseRequest& request, v1::LeaseResponse& response,
                     const std::function<bool()>& cancelled);
  /// One report request of the stream.
  grpc::Status report(const v1::ReportRequest& request, v1::ReportResponse& response);

 private:
  Store& store_;
  SampleHub& hub_;
  const Authorizer* auth_ = nullptr;
};

/// Background thread: every `period`, RUNNING jobs past their deadline are re-queued.
class LeaseReaper {
 public:
  LeaseReaper(Store& store, std::chrono::milliseconds period = std::chrono::milliseconds(1000));
  ~LeaseReaper();  ///< stops and joins
  void stop();

 private:
  void run();
  Store& store_;
  std::chrono::milliseconds period_;
  std::mutex mu_;
  std::condition_variable cv_;
  bool stop_ = false;
  std::thread thread_;
};

}  // namespace dem::server
