#include "submit_command.hpp"

#include <cstdio>
#include <vector>

#include "cli_support.hpp"
#include "convert.hpp"
#include "job_commands.hpp"
#include "watch_command.hpp"

namespace demctl {

namespace {

struct SubmitOptions {
  JobOptions job;
  std::string sweep;  ///< --sweep NAME, or empty
  bool watch = false;
};

int submit(ServiceClient& client, const SubmitOptions& o) {
  const std::int64_t id = submit_job(client, o.job, o.sweep);
  std::printf("%lld\n", static_cast<long long>(id));
  std::fflush(stdout);
  if (!o.watch) return 0;
  WatchOptions w;
  w.id = id;
  // The id stays the last line of stdout: the summary goes to stderr.
  return watch_command(client, w, stderr);
}

/// `demctl submit KIND`.
struct SubmitJobFlags {
  SubmitJobFlags(CLI::App& submit, dem::JobKind kind)
      : job(submit, kind, submitted_job_help(kind)),
        watch(job.leaf.app(), "--watch", "then follow the job as `demctl watch` does (and exit like it)"),
        sweep(job.leaf.app(), "--sweep", "add the job to this sweep (created on first use)", "NAME") {
    job.leaf.app()->footer("Without --n-min/--n-max the server finds the bounds with a porosity-bounds job of the "
                           "same material (shared by every job that needs them). Threads: the worker's --threads.");
  }
  CLI::App* app() const { return job.leaf.app(); }

  Run check() const {
    job.leaf.reject_extras();
    SubmitOptions o;
    o.job = validate_job_flags(job.kind, job.flags.texts(), job.leaf.where());
    o.watch = watch.on;
    o.sweep = sweep.text;
    return job.leaf.run([o](ServiceClient& client) { return submit(client, o); });
  }

  JobLeaf job;
  BoolFlag watch;
  TextOption sweep;
};

}  // namespace

std::int64_t submit_job(ServiceClient& client, const JobOptions& job, const std::string& sweep) {
  dem::v1::SubmitJobRequest request;
  *request.mutable_spec() = dem::wire::to_proto(job.spec);
  request.set_sweep(sweep);
  dem::v1::SubmitJobResponse response;
  auto context = ServiceClient::call_context();
  client.check(client.stub().SubmitJob(context.get(), request, &response));
  return response.job().id();
}

Command add_submit_command(CLI::App& app) {
  CLI::App* submit = add_command(app, "submit", "submit a job to dem-server; prints the job id as the last line");
  std::vector<Command> jobs;
  for (dem::JobKind kind : kJobKinds) jobs.push_back(make_command<SubmitJobFlags>(*submit, kind));
  return command_group(submit, jobs, [submit] { return no_job_message(submit); });
}

}  // namespace demctl
