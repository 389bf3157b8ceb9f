#include "cancel_command.hpp"

#include <cstdio>

namespace demctl {

int cancel_command(ServiceClient& client, const CancelOptions& o) {
  dem::v1::CancelJobRequest request;
  request.set_id(o.id);
  dem::v1::Job job;
  auto context = ServiceClient::call_context();
  client.check(client.stub().CancelJob(context.get(), request, &job));
  if (job.state() == dem::v1::JOB_STATE_CANCELLED) {
    std::printf("job %lld cancelled\n", static_cast<long long>(job.id()));
  } else {
    std::printf("job %lld: cancel requested (its worker %s stops it)\n", static_cast<long long>(job.id()),
                job.worker().c_str());
  }
  return 0;
}

}  // namespace demctl
