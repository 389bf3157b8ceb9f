#include "cancel_command.hpp"

#include <cstdint>
#include <cstdio>

#include "cli_support.hpp"
#include "service_command.hpp"

namespace demctl {

namespace {

int cancel_job(ServiceClient& client, std::int64_t id) {
  dem::v1::CancelJobRequest request;
  request.set_id(id);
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

struct CancelFlags {
  explicit CancelFlags(CLI::App& app)
      : leaf(app, "cancel", "cancel a job (queued: now; running: its worker stops it)"),
        id(leaf.app(), "ID", "job id") {}
  CLI::App* app() const { return leaf.app(); }

  Run check() const {
    leaf.reject_extras();
    const std::int64_t job = parse_id(leaf, id, "job");
    return leaf.run([job](ServiceClient& client) { return cancel_job(client, job); });
  }

  ServiceLeaf leaf;
  TextOption id;
};

}  // namespace

Command add_cancel_command(CLI::App& app) { return make_command<CancelFlags>(app); }

}  // namespace demctl
