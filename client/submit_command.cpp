#include "submit_command.hpp"

#include <cstdio>

#include "convert.hpp"
#include "watch_command.hpp"

namespace demctl {

std::int64_t submit_job(ServiceClient& client, const JobOptions& job, const std::string& sweep) {
  dem::v1::SubmitJobRequest request;
  *request.mutable_spec() = dem::wire::to_proto(job.spec);
  request.set_sweep(sweep);
  dem::v1::SubmitJobResponse response;
  auto context = ServiceClient::call_context();
  client.check(client.stub().SubmitJob(context.get(), request, &response));
  return response.job().id();
}

int submit_command(ServiceClient& client, const SubmitOptions& o) {
  const std::int64_t id = submit_job(client, o.job, o.sweep);
  std::printf("%lld\n", static_cast<long long>(id));
  std::fflush(stdout);
  if (!o.watch) return 0;
  WatchOptions w;
  w.id = id;
  // The id stays the last line of stdout: the summary goes to stderr.
  return watch_command(client, w, stderr);
}

int sweep_command(ServiceClient& client, const SweepOptions& o) {
  for (const JobOptions& job : o.jobs) {
    std::printf("%lld\n", static_cast<long long>(submit_job(client, job, o.name)));
    std::fflush(stdout);
  }
  std::printf("%s\n", o.name.c_str());
  return 0;
}

}  // namespace demctl
