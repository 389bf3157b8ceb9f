#pragma once
// The worker's main loop: Lease (long poll) -> run the job -> Lease again, until stopped or
// --max-jobs jobs are done. A server that is down or failing never ends it: every failed Lease is
// retried after an exponential backoff of 100 ms .. wire::kMaxReconnectBackoffMs (0.4 s) with jitter.
#include <grpcpp/grpcpp.h>

#include <memory>

#include "dem/v1/dem.grpc.pb.h"
#include "job_runner.hpp"
#include "stop.hpp"
#include "worker_options.hpp"

namespace dem::worker {

/// A channel to `target` that reconnects quickly (backoff 100 ms .. 0.4 s) and carries messages of any
/// size (a job may carry a packing, a result its REFD path). With `security`: TLS, and the bearer
/// token added to every call made on the channel (whichever ClientContext it uses).
std::shared_ptr<grpc::Channel> make_channel(const std::string& target, const ChannelSecurity& security = {});

class LeaseLoop {
 public:
  LeaseLoop(std::shared_ptr<v1::WorkerService::StubInterface> stub, WorkerOptions options, StopSource& stop,
            RunnerSettings settings = {});
  /// Runs until stopped (returns 0) or max_jobs jobs ended (returns 0).
  int run();
  /// Jobs that ended (succeeded, failed, cancelled); dropped ones do not count.
  long jobs_done() const { return jobs_; }

 private:
  std::shared_ptr<v1::WorkerService::StubInterface> stub_;
  WorkerOptions options_;
  StopSource& stop_;
  RunnerSettings settings_;
  long jobs_ = 0;
};

}  // namespace dem::worker
