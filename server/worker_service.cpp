#include "worker_service.hpp"

#include <algorithm>
#include <iostream>

#include "status.hpp"

namespace dem::server {

grpc::Status WorkerService::Lease(grpc::ServerContext* context, const v1::LeaseRequest* request,
                                  v1::LeaseResponse* response) {
  return lease(*request, *response, [&] { return context->IsCancelled(); });
}

grpc::Status WorkerService::lease(const v1::LeaseRequest& request, v1::LeaseResponse& response,
                                  const std::function<bool()>& cancelled) {
  return guarded("Lease", [&]() -> grpc::Status {
    if (request.worker().empty())
      return {grpc::StatusCode::INVALID_ARGUMENT, "worker: empty: allowed a name unique per worker (host:pid)"};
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
    response.set_deadline_ms(reply.deadline_ms);
    response.set_cancel(reply.cancel);
    return grpc::Status::OK;
  });
}

grpc::Status WorkerService::Report(grpc::ServerContext*,
                                   grpc::ServerReaderWriter<v1::ReportResponse, v1::ReportRequest>* stream) {
  v1::ReportRequest request;
  while (stream->Read(&request)) {
    v1::ReportResponse response;
    grpc::Status status = report(request, response);
    if (!status.ok()) return status;
    if (!stream->Write(response)) return {grpc::StatusCode::CANCELLED, "the worker went away"};
  }
  return grpc::Status::OK;
}

grpc::Status WorkerService::Complete(grpc::ServerContext*, const v1::CompleteRequest* request,
                                     v1::CompleteResponse*) {
  return guarded("Complete", [&] {
    store_.complete(*request);
    return grpc::Status::OK;
  });
}

grpc::Status WorkerService::Fail(grpc::ServerContext*, const v1::FailRequest* request, v1::FailResponse*) {
  return guarded("Fail", [&] {
    store_.fail(*request);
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
      store_.expire_leases();
    } catch (const std::exception& e) {
      std::cerr << "dem-server: lease expiry: " << e.what() << std::endl;
    }
    lock.lock();
    cv_.wait_for(lock, period_, [this] { return stop_; });
  }
}

}  // namespace dem::server
