#include "show_command.hpp"

#include <cstdint>

#include "cli_support.hpp"
#include "listing.hpp"
#include "service_command.hpp"

namespace demctl {

namespace {

int show_job(ServiceClient& client, std::int64_t id, bool as_json) {
  dem::v1::GetJobRequest request;
  request.set_id(id);
  dem::v1::Job job;
  auto context = ServiceClient::call_context();
  client.check(client.stub().GetJob(context.get(), request, &job));
  print(as_json ? job_json(job).dump(2) + "\n" : job_details(job));
  return 0;
}

struct ShowFlags {
  explicit ShowFlags(CLI::App& app)
      : leaf(app, "show", "show one job"),
        id(leaf.app(), "ID", "job id"),
        format(leaf.app(), {"table", "json"}) {}
  CLI::App* app() const { return leaf.app(); }

  Run check() const {
    leaf.reject_extras();
    const std::int64_t job = parse_id(leaf, id, "job");
    const bool as_json = format.value() == "json";
    return leaf.run([job, as_json](ServiceClient& client) { return show_job(client, job, as_json); });
  }

  ServiceLeaf leaf;
  TextOption id;
  FormatFlag format;
};

}  // namespace

Command add_show_command(CLI::App& app) { return make_command<ShowFlags>(app); }

}  // namespace demctl
