#include "sweep_command.hpp"

#include <cstdio>
#include <ctime>

#include "cli_support.hpp"
#include "job_commands.hpp"
#include "listing.hpp"
#include "service_command.hpp"
#include "submit_command.hpp"
#include "sweep_expand.hpp"

namespace demctl {

namespace {

/// `demctl sweep KIND`.
struct SweepJobFlags {
  SweepJobFlags(CLI::App& sweep, dem::JobKind kind)
      : job(sweep, kind, submitted_job_help(kind) + ", over the product of the flags' lists"),
        name(job.leaf.app(), "--name", "sweep name (default sweep-<UTC time>)", "NAME") {
    job.leaf.app()->footer(
        "Every job flag may be a comma list (--rd 47,73 --sigma3 100,200,300): the sweep is every "
        "combination, each validated before anything is sent. Not lists: --cycles (its commas separate the "
        "cycles of one job; used by every job, cycles cannot be swept), --snapshots (likewise) and --packing. "
        "Prints each job id, then the sweep name as the last line.");
  }
  CLI::App* app() const { return job.leaf.app(); }

  Run check() const {
    job.leaf.reject_extras();
    SweepOptions o;
    o.kind = job.kind;
    for (const FlagTexts& one : expand_sweep(job.flags.texts()))
      o.jobs.push_back(validate_job_flags(job.kind, one, job.leaf.where()));
    o.name = name.given() ? name.text : utc_stamp_name("sweep-");
    return job.leaf.run([o](ServiceClient& client) { return sweep_command(client, o); });
  }

  JobLeaf job;
  TextOption name;
};

int show_sweep(ServiceClient& client, const std::string& name, bool as_json) {
  dem::v1::ListJobsRequest request;
  request.set_sweep(name);
  const std::vector<dem::v1::Job> jobs = list_all_jobs(client, request);
  if (jobs.empty()) throw ServiceError(kExitNotFound, "sweep " + name + " not found");
  const nlohmann::json rows = sweep_rows(jobs);
  print(as_json ? rows.dump(2) + "\n" : sweep_table(rows));
  return 0;
}

/// `demctl sweep show NAME`.
struct SweepShowFlags {
  explicit SweepShowFlags(CLI::App& sweep)
      : leaf(sweep, "show", "summarise a sweep: one row per job"),
        name(leaf.app(), "NAME", "sweep name"),
        format(leaf.app(), {"table", "json"}) {}
  CLI::App* app() const { return leaf.app(); }

  Run check() const {
    leaf.reject_extras();
    if (!name.given()) throw UsageError("sweep show needs a sweep NAME: allowed 'demctl sweep show NAME'");
    const bool as_json = format.value() == "json";
    return leaf.run([sweep = name.text, as_json](ServiceClient& client) { return show_sweep(client, sweep, as_json); });
  }

  ServiceLeaf leaf;
  TextOption name;
  FormatFlag format;
};

int list_sweeps(ServiceClient& client, bool as_json) {
  dem::v1::ListSweepsRequest request;
  dem::v1::ListSweepsResponse response;
  auto context = ServiceClient::call_context();
  client.check(client.stub().ListSweeps(context.get(), request, &response));
  const std::vector<dem::v1::Sweep> sweeps(response.sweeps().begin(), response.sweeps().end());
  if (as_json) {
    nlohmann::json all = nlohmann::json::array();
    for (const dem::v1::Sweep& s : sweeps) all.push_back(sweep_json(s));
    print(all.dump(2) + "\n");
  } else {
    print(sweeps_table(sweeps));
  }
  return 0;
}

}  // namespace

int sweep_command(ServiceClient& client, const SweepOptions& o) {
  for (const JobOptions& job : o.jobs) {
    std::printf("%lld\n", static_cast<long long>(submit_job(client, job, o.name)));
    std::fflush(stdout);
  }
  std::printf("%s\n", o.name.c_str());
  return 0;
}

std::string utc_stamp_name(const std::string& prefix) {
  const std::time_t now = std::time(nullptr);
  std::tm utc{};
  gmtime_r(&now, &utc);
  char buf[64];
  std::strftime(buf, sizeof buf, "%Y%m%d-%H%M%S", &utc);
  return prefix + buf;
}

Command add_sweep_command(CLI::App& app) {
  CLI::App* sweep = add_command(app, "sweep", "submit a grid of jobs as one named sweep, list the sweeps (sweep list) "
                                             "or show one (sweep show NAME)");
  std::vector<Command> jobs;
  for (dem::JobKind kind : kJobKinds) jobs.push_back(make_command<SweepJobFlags>(*sweep, kind));
  const Command show = make_command<SweepShowFlags>(*sweep);
  const Command list = list_command(*sweep, "list the sweeps: name, jobs, creation time (UTC)", list_sweeps);
  // Looked for in this order when CLI11 takes several from one line (`sweep list show x`): as before.
  std::vector<Command> subcommands = {list, show};
  subcommands.insert(subcommands.end(), jobs.begin(), jobs.end());
  return command_group(sweep, subcommands, [sweep] { return no_job_message(sweep, ", or list, show NAME"); });
}

}  // namespace demctl
