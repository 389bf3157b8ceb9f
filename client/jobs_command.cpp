#include "jobs_command.hpp"

#include <string>
#include <vector>

#include "cli_support.hpp"
#include "convert.hpp"
#include "job_commands.hpp"
#include "listing.hpp"
#include "service_command.hpp"

namespace demctl {

namespace {

dem::v1::JobState parse_state(const std::string& text) {
  for (int s = dem::v1::JOB_STATE_WAITING; s <= dem::v1::JOB_STATE_CANCELLED; ++s) {
    const auto state = static_cast<dem::v1::JobState>(s);
    if (text == dem::wire::state_name(state)) return state;
  }
  throw UsageError(bad_flag("--state", text, "waiting, queued, running, succeeded, failed, cancelled"));
}

dem::v1::JobKind parse_kind(const std::string& text) {
  for (dem::JobKind k : kJobKinds)
    if (text == dem::job_kind_name(k)) return dem::wire::to_proto(k);
  // Listed, never submitted: the server makes them for the jobs that share a prepared sample.
  if (text == dem::job_kind_name(dem::JobKind::Preparation)) return dem::wire::to_proto(dem::JobKind::Preparation);
  throw UsageError(bad_flag("--kind", text, "porosity-bounds, sample, triaxial, preparation"));
}

int list_jobs(ServiceClient& client, const dem::v1::ListJobsRequest& request, bool as_json) {
  const std::vector<dem::v1::Job> jobs = list_all_jobs(client, request);
  if (as_json) {
    nlohmann::json all = nlohmann::json::array();
    for (const dem::v1::Job& job : jobs) all.push_back(job_json(job));
    print(all.dump(2) + "\n");
  } else {
    print(jobs_table(jobs));
  }
  return 0;
}

struct JobsFlags {
  explicit JobsFlags(CLI::App& app)
      : leaf(app, "jobs", "list jobs"),
        state(leaf.app(), "--state", "only jobs in this state", "waiting|queued|running|succeeded|failed|cancelled"),
        kind(leaf.app(), "--kind", "only jobs of this kind", "porosity-bounds|sample|triaxial|preparation"),
        sweep(leaf.app(), "--sweep", "only the jobs of this sweep", "NAME"),
        format(leaf.app(), {"table", "json"}) {}
  CLI::App* app() const { return leaf.app(); }

  Run check() const {
    leaf.reject_extras();
    dem::v1::ListJobsRequest request;
    if (state.given()) request.set_state(parse_state(state.text));
    if (kind.given()) request.set_kind(parse_kind(kind.text));
    request.set_sweep(sweep.text);
    const bool as_json = format.value() == "json";
    return leaf.run([request, as_json](ServiceClient& client) { return list_jobs(client, request, as_json); });
  }

  ServiceLeaf leaf;
  TextOption state, kind, sweep;
  FormatFlag format;
};

}  // namespace

Command add_jobs_command(CLI::App& app) { return make_command<JobsFlags>(app); }

}  // namespace demctl
