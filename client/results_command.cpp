#include "results_command.hpp"

#include <cstdio>
#include <vector>

#include "convert.hpp"
#include "dem/job_report.hpp"
#include "result_json.hpp"

namespace demctl {

int results_command(ServiceClient& client, const ResultsOptions& o) {
  dem::v1::GetResultsRequest request;
  request.set_id(o.id);
  dem::v1::GetResultsResponse response;
  auto context = ServiceClient::call_context();
  client.check(client.stub().GetResults(context.get(), request, &response));
  const dem::v1::Job& job = response.job();
  const std::string id = "job " + std::to_string(o.id);
  if (job.state() != dem::v1::JOB_STATE_SUCCEEDED) {
    std::string why = id + " is " + dem::wire::state_name(job.state());
    if (!job.error().empty()) why += " (" + job.error() + ")";
    throw ServiceError(kExitFailed, why + ": results exist once it has succeeded");
  }
  std::string text;
  if (o.csv) {
    if (job.spec().kind() != dem::v1::JOB_KIND_TRIAXIAL) {
      throw ServiceError(kExitUsage, "--format = csv: allowed for triaxial jobs only (" + id +
                                         " has no samples; use --format json)");
    }
    std::vector<dem::TriaxialSample> samples;
    samples.reserve(static_cast<std::size_t>(response.samples_size()));
    for (const dem::v1::Sample& s : response.samples()) samples.push_back(dem::wire::from_proto(s));
    text = dem::samples_csv(samples);
  } else {
    text = response.result_json();
  }
  if (o.out) {
    const std::filesystem::path dir = o.out->has_parent_path() ? o.out->parent_path() : std::filesystem::path(".");
    write_file_atomically(dir, o.out->filename().string(), text);
  } else {
    std::fwrite(text.data(), 1, text.size(), stdout);
    std::fflush(stdout);
  }
  return 0;
}

}  // namespace demctl
