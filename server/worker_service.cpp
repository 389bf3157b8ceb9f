#include "worker_service.hpp"

#include <algorithm>
#include <iostream>

#include "grpc_status.hpp"
#include "submission.hpp"

namespace dem::server {

namespace {

/// Reads a chunked upload whose first chunk is `first` (PutCheckpoint, PutPreparedSample): chunks in
/// order, each at most kCheckpointChunkBytes, first.checkpoint().size_bytes (1..max) in all, the
/// last one marked. `what` names it in messages.
grpc::Status receive_chunks(grpc::ServerReader<v1::CheckpointChunk>* reader, const v1::CheckpointChunk& first,
                            std::int64_t max, const std::string& what, std::string& data) {
  constexpr std::size_t kChunk = WorkerService::kCheckpointChunkBytes;
  const std::int64_t size = first.checkpoint().size_bytes();
  if (size <= 0 || size > max)
    return {grpc::StatusCode::INVALID_ARGUMENT,
            what + " checkpoint.size_bytes = " + std::to_string(size) + ": allowed 1.." + std::to_string(max)};
  data.clear();
  data.reserve(static_cast<std::size_t>(size));
  v1::CheckpointChunk chunk;
  bool last = false;
  for (const v1::CheckpointChunk* c = &first;; c = &chunk) {
    if (c->offset() != static_cast<std::int64_t>(data.size()) || c->data().size() > kChunk ||
        static_cast<std::int64_t>(data.size() + c->data().size()) > size)
      return {grpc::StatusCode::INVALID_ARGUMENT,
              what + " chunk at offset " + std::to_string(c->offset()) + " with " + std::to_string(c->data().size()) +
                  " bytes: expected offset " + std::to_string(data.size()) + ", at most " + std::to_string(kChunk) +
                  " bytes, " + std::to_string(size) + " bytes in all"};
    data += c->data();
    last = c->last();
    if (last || !reader->Read(&chunk)) break;
  }
  if (!last || static_cast<std::int64_t>(data.size()) != size)
    return {grpc::StatusCode::INVALID_ARGUMENT, what + " incomplete: " + std::to_string(data.size()) + " of " +
                                                    std::to_string(size) + " bytes, nothing stored"};
  return grpc::Status::OK;
}

/// Sends `data` in chunks (GetCheckpoint, GetPreparedSample); `meta` goes with the first one.
grpc::Status send_chunks(grpc::ServerWriter<v1::CheckpointChunk>* writer, std::int64_t job_id,
                         const v1::Checkpoint& meta, const std::string& data) {
  std::size_t offset = 0;
  do {
    v1::CheckpointChunk chunk;
    chunk.set_job_id(job_id);
    if (offset == 0) *chunk.mutable_checkpoint() = meta;
    chunk.set_offset(static_cast<std::int64_t>(offset));
    const std::size_t n = std::min(WorkerService::kCheckpointChunkBytes, data.size() - offset);
    chunk.set_data(data.substr(offset, n));
    offset += n;
    chunk.set_last(offset == data.size());
    if (!writer->Write(chunk)) return {grpc::StatusCode::CANCELLED, "the worker went away"};
  } while (offset < data.size());
  return grpc::Status::OK;
}

}  // namespace

grpc::Status WorkerService::Lease(grpc::ServerContext* context, const v1::LeaseRequest* request,
                                  v1::LeaseResponse* response) {
  return serve(auth_, context, rpc::kLease, [&](const Caller&) {
    return lease(*request, *response, [&] { return context->IsCancelled(); });
  });
}

grpc::Status WorkerService::lease(const v1::LeaseRequest& request, v1::LeaseResponse& response,
                                  const std::function<bool()>& cancelled) {
  return guarded("Lease", [&]() -> grpc::Status {
    validate_worker_name(request.worker());
    if (request.wait_ms() < 0)
      return {grpc::StatusCode::INVALID_ARGUMENT,
              "wait_ms = " + std::to_string(request.wait_ms()) + ": allowed 0 to " + std::to_string(kMaxWaitMs)};
    using Clock = SampleHub::Clock;
    const Clock::time_point deadline = Clock::now() + std::chrono::milliseconds(std::min(request.wait_ms(), kMaxWaitMs));
    for (;;) {
      // A caller that gave up (a worker stopping) must not be handed a job it will never run: the
      // job would sit RUNNING until its lease expires. (A cancel racing this check still costs only
      // that wait: the lease expires and the job is queued again.)
      if (cancelled()) return grpc::Status::OK;
      const std::uint64_t seen = hub_.queue_version();
      if (std::optional<LeaseGrant> grant = store_.lease(request.worker())) {
        *response.mutable_job() = std::move(grant->job);
        response.set_lease_id(grant->lease_id);
        response.set_deadline_ms(grant->deadline_ms);
        return grpc::Status::OK;
      }
      const Clock::time_point now = Clock::now();
      if (now >= deadline || cancelled()) return grpc::Status::OK;
      // Wake at least every second to notice a caller that gave up.
      if (!hub_.wait_queue(seen, std::min(deadline, now + std::chrono::seconds(1)))) return grpc::Status::OK;
    }
  });
}

grpc::Status WorkerService::report(const v1::ReportRequest& request, v1::ReportResponse& response) {
  return guarded("Report", [&] {
    const ReportReply reply = store_.report(request);
    note_rate(request);
    response.set_deadline_ms(reply.deadline_ms);
    response.set_cancel(reply.cancel);
    return grpc::Status::OK;
  });
}

void WorkerService::note_rate(const v1::ReportRequest& request) {
  if (!rates_) return;
  // The job's own step count; the last sample's when a report carries samples but no progress.
  std::int64_t step = request.has_progress() ? request.progress().step() : 0;
  if (request.samples_size() > 0) step = std::max(step, request.samples(request.samples_size() - 1).step());
  if (step <= 0) return;
  try {
    if (!rates_->knows(request.lease_id())) {
      // Once per lease: the report was accepted, so the job's worker is this lease's holder.
      const v1::Job job = store_.get_job(request.job_id());
      rates_->begin(request.lease_id(), job.worker(), sphere_count(job.spec()));
    }
    rates_->observe(request.lease_id(), step);
  } catch (const std::exception& e) {
    std::cerr << "dem-server: worker rate of job " << request.job_id() << ": " << e.what() << std::endl;
  }
}

grpc::Status WorkerService::Report(grpc::ServerContext* context,
                                   grpc::ServerReaderWriter<v1::ReportResponse, v1::ReportRequest>* stream) {
  return serve(auth_, context, rpc::kReport, [&](const Caller&) -> grpc::Status {
    v1::ReportRequest request;
    while (stream->Read(&request)) {
      v1::ReportResponse response;
      grpc::Status status = report(request, response);
      if (!status.ok()) return status;
      if (!stream->Write(response)) return {grpc::StatusCode::CANCELLED, "the worker went away"};
    }
    return grpc::Status::OK;
  });
}

grpc::Status WorkerService::Complete(grpc::ServerContext* context, const v1::CompleteRequest* request,
                                     v1::CompleteResponse*) {
  return serve(auth_, context, rpc::kComplete, [&](const Caller&) {
    store_.complete(*request);
    end_rate(request->lease_id());
    return grpc::Status::OK;
  });
}

grpc::Status WorkerService::Fail(grpc::ServerContext* context, const v1::FailRequest* request, v1::FailResponse*) {
  return serve(auth_, context, rpc::kFail, [&](const Caller&) {
    store_.fail(*request);
    end_rate(request->lease_id());
    return grpc::Status::OK;
  });
}

grpc::Status WorkerService::PutCheckpoint(grpc::ServerContext* context, grpc::ServerReader<v1::CheckpointChunk>* reader,
                                          v1::PutCheckpointResponse* response) {
  return serve(auth_, context, rpc::kPutCheckpoint, [&](const Caller&) -> grpc::Status {
    v1::CheckpointChunk first;
    if (!reader->Read(&first)) return {grpc::StatusCode::INVALID_ARGUMENT, "PutCheckpoint: no chunk"};
    const std::int64_t size = first.checkpoint().size_bytes();
    if (size <= 0 || size > store_.max_checkpoint_bytes())
      return {grpc::StatusCode::INVALID_ARGUMENT, "checkpoint.size_bytes = " + std::to_string(size) +
                                                      ": allowed 1.." + std::to_string(store_.max_checkpoint_bytes())};
    // An unknown job is refused before taking in megabytes.
    store_.get_job(first.job_id());
    std::string data;
    if (grpc::Status bad = receive_chunks(reader, first, store_.max_checkpoint_bytes(), "checkpoint", data); !bad.ok())
      return bad;
    response->set_deadline_ms(store_.put_checkpoint(first.job_id(), first.lease_id(), first.checkpoint(), data));
    return grpc::Status::OK;
  });
}

grpc::Status WorkerService::GetCheckpoint(grpc::ServerContext* context, const v1::GetCheckpointRequest* request,
                                          grpc::ServerWriter<v1::CheckpointChunk>* writer) {
  return serve(auth_, context, rpc::kGetCheckpoint, [&](const Caller&) -> grpc::Status {
    std::optional<StoredCheckpoint> c = store_.checkpoint(request->job_id(), request->lease_id());
    if (!c) return {grpc::StatusCode::NOT_FOUND, "job " + std::to_string(request->job_id()) + " has no checkpoint"};
    return send_chunks(writer, request->job_id(), c->meta, c->data);
  });
}

grpc::Status WorkerService::PutPreparedSample(grpc::ServerContext* context,
                                              grpc::ServerReader<v1::CheckpointChunk>* reader,
                                              v1::PutPreparedSampleResponse* response) {
  return serve(auth_, context, rpc::kPutPreparedSample, [&](const Caller&) -> grpc::Status {
    v1::CheckpointChunk first;
    if (!reader->Read(&first)) return {grpc::StatusCode::INVALID_ARGUMENT, "PutPreparedSample: no chunk"};
    store_.get_job(first.job_id());  // an unknown job is refused before taking in megabytes
    std::string data;
    if (grpc::Status bad = receive_chunks(reader, first, store_.max_checkpoint_bytes(), "prepared sample", data);
        !bad.ok())
      return bad;
    response->set_deadline_ms(store_.put_prepared_sample(first.job_id(), first.lease_id(), data));
    return grpc::Status::OK;
  });
}

grpc::Status WorkerService::GetPreparedSample(grpc::ServerContext* context,
                                              const v1::GetPreparedSampleRequest* request,
                                              grpc::ServerWriter<v1::CheckpointChunk>* writer) {
  return serve(auth_, context, rpc::kGetPreparedSample, [&](const Caller&) -> grpc::Status {
    const std::string data = store_.prepared_sample(request->job_id(), request->lease_id());
    v1::Checkpoint meta;
    meta.set_size_bytes(static_cast<std::int64_t>(data.size()));
    return send_chunks(writer, request->job_id(), meta, data);
  });
}

grpc::Status WorkerService::ReleaseJob(grpc::ServerContext* context, const v1::ReleaseJobRequest* request,
                                       v1::ReleaseJobResponse*) {
  return serve(auth_, context, rpc::kReleaseJob, [&](const Caller&) {
    store_.release(*request);
    end_rate(request->lease_id());
    return grpc::Status::OK;
  });
}

grpc::Status WorkerService::PutSnapshot(grpc::ServerContext* context, const v1::PutSnapshotRequest* request,
                                        v1::PutSnapshotResponse* response) {
  return serve(auth_, context, rpc::kPutSnapshot, [&](const Caller&) {
    response->set_stored(store_.put_snapshot(request->lease_id(), request->snapshot()));
    return grpc::Status::OK;
  });
}

LeaseReaper::LeaseReaper(Store& store, std::chrono::milliseconds period)
    : store_(store), period_(period), thread_([this] { run(); }) {}

LeaseReaper::~LeaseReaper() { stop(); }

void LeaseReaper::stop() {
  {
    std::lock_guard lock(mu_);
    stop_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void LeaseReaper::run() {
  std::unique_lock lock(mu_);
  while (!stop_) {
    lock.unlock();
    try {
      expired_total_ += static_cast<std::int64_t>(store_.expire_leases().size());
    } catch (const std::exception& e) {
      std::cerr << "dem-server: lease expiry: " << e.what() << std::endl;
    }
    lock.lock();
    cv_.wait_for(lock, period_, [this] { return stop_; });
  }
}

}  // namespace dem::server
