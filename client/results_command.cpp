#include "results_command.hpp"

#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <optional>
#include <system_error>
#include <vector>

#include "cli_support.hpp"
#include "convert.hpp"
#include "dem/job_report.hpp"
#include "dem/vtk_snapshot.hpp"
#include "file_write.hpp"
#include "job_flags.hpp"
#include "service_command.hpp"
#include "snapshot_files.hpp"

namespace demctl {

namespace {

struct ResultsOptions {
  std::int64_t id = 0;
  bool format = true;  ///< --format given: print or write the samples/result.json
  bool csv = false;  ///< else json
  std::optional<std::filesystem::path> out;
  std::optional<std::filesystem::path> snapshots;  ///< --snapshots DIR: the job's VTK snapshots there
};

// The same files as `demctl run --out` writes in snapshots/, from the service's copies of the
// worker's texts (byte for byte). A job still running has the snapshots taken so far.
void write_snapshots(ServiceClient& client, const ResultsOptions& o, const dem::v1::Job& job) {
  const std::string id = "job " + std::to_string(o.id);
  const int wanted = job.spec().triaxial().snapshot_strains_size();
  if (wanted == 0)
    throw ServiceError(kExitUsage, "--snapshots = " + o.snapshots->string() + ": " + id +
                                       " was submitted without --snapshots (it has none)");
  SnapshotFolder folder(*o.snapshots);
  dem::v1::GetSnapshotsRequest request;
  request.set_id(o.id);
  grpc::ClientContext context;  // no deadline: a large sample's snapshots are megabytes each
  std::unique_ptr<grpc::ClientReaderInterface<dem::v1::Snapshot>> reader = client.stub().GetSnapshots(&context, request);
  dem::v1::Snapshot s;
  while (reader->Read(&s))
    folder.add({s.index(), s.eps1_target(), s.eps1(), static_cast<long>(s.step()), s.time_s(), {}, {}},
               s.particles_vtp(), s.walls_vtp());
  client.check(reader->Finish());
  folder.write_pvd();
  std::fprintf(stderr, "%s: wrote %zu of %d snapshots and %s%s\n", id.c_str(), folder.files().size(), wanted,
               (folder.dir() / dem::kSnapshotsPvdName).c_str(),
               job.state() == dem::v1::JOB_STATE_SUCCEEDED ? "" : (std::string(" (the job is ") + dem::wire::state_name(job.state()) + ")").c_str());
}

int results(ServiceClient& client, const ResultsOptions& o) {
  dem::v1::GetResultsRequest request;
  request.set_id(o.id);
  dem::v1::GetResultsResponse response;
  auto context = ServiceClient::call_context();
  client.check(client.stub().GetResults(context.get(), request, &response));
  const dem::v1::Job& job = response.job();
  const std::string id = "job " + std::to_string(o.id);
  if (o.snapshots) write_snapshots(client, o, job);
  if (!o.format) return 0;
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

struct ResultsFlags {
  explicit ResultsFlags(CLI::App& app)
      : leaf(app, "results", "the results of a succeeded job, as csv (samples) or json"),
        id(leaf.app(), "ID", "job id"),
        format(leaf.app(), {"csv", "json"}),
        out(leaf.app(), "--out", "write to FILE (atomically) instead of stdout", "FILE"),
        snapshots(leaf.app(), "--snapshots",
                  "write the job's VTK snapshots (submitted with --snapshots) to DIR (created if missing): "
                  "particles_NNNN.vtp, walls_NNNN.vtp, snapshots.pvd, as `demctl run --out` writes in snapshots/",
                  "DIR") {
    leaf.app()->footer("csv: the samples, as `demctl run triaxial` writes samples.csv; json: the job's "
                       "result.json (the same keys as `demctl run` writes). --format may be left out with "
                       "--snapshots.");
  }
  CLI::App* app() const { return leaf.app(); }

  Run check() const {
    leaf.reject_extras();
    ResultsOptions o;
    o.id = parse_id(leaf, id, "job");
    if (snapshots.given()) {
      const std::filesystem::path dir = snapshots.text;
      std::error_code ec;
      if (snapshots.text.empty() || (std::filesystem::exists(dir, ec) && !std::filesystem::is_directory(dir, ec)))
        throw UsageError(bad_flag("--snapshots", snapshots.text, "a folder path (created if missing; this is not a folder)"));
      o.snapshots = dir;
    }
    o.format = format.given();
    if (!o.format && !o.snapshots)
      throw UsageError("--format is missing: allowed csv, json (required by results unless --snapshots DIR is given)");
    if (o.format) o.csv = format.value() == "csv";
    if (out.given()) {
      const std::filesystem::path file = out.text;
      std::error_code ec;
      const std::filesystem::path dir = file.has_parent_path() ? file.parent_path() : std::filesystem::path(".");
      if (out.text.empty() || !file.has_filename() || std::filesystem::is_directory(file, ec)) {
        throw UsageError(bad_flag("--out", out.text, "a file path (this is a folder)"));
      }
      if (!std::filesystem::is_directory(dir, ec) || ::access(dir.c_str(), W_OK | X_OK) != 0) {
        throw UsageError(bad_flag("--out", out.text, "a file in an existing writable folder"));
      }
      o.out = file;
    }
    return leaf.run([o](ServiceClient& client) { return results(client, o); });
  }

  ServiceLeaf leaf;
  TextOption id;
  FormatFlag format;
  TextOption out, snapshots;
};

}  // namespace

Command add_results_command(CLI::App& app) { return make_command<ResultsFlags>(app); }

}  // namespace demctl
