#include "run_command.hpp"

#include <unistd.h>

#include <cstdio>
#include <exception>
#include <optional>
#include <system_error>

#include "cli_support.hpp"
#include "dem/job.hpp"
#include "dem/job_report.hpp"
#include "dem/vtk_snapshot.hpp"
#include "file_write.hpp"
#include "job_commands.hpp"
#include "progress.hpp"
#include "result_json.hpp"
#include "snapshot_files.hpp"

namespace demctl {

namespace {

/// --out: a folder (created later, only once every flag was accepted) without a result.json unless
/// --force.
void check_out(RunOptions& o, const TextOption& out) {
  if (!out.given() || out.text.find_first_not_of(" \t") == std::string::npos) {
    throw UsageError("--out is missing: allowed a folder path (required; created if missing)");
  }
  o.out = out.text;
  std::error_code ec;
  const auto st = std::filesystem::status(o.out, ec);
  if (std::filesystem::exists(st)) {
    if (!std::filesystem::is_directory(st)) {
      throw UsageError(bad_flag("--out", out.text, "a folder (this is not one)"));
    }
    if (!o.force && std::filesystem::exists(o.out / "result.json", ec)) {
      throw UsageError(bad_flag("--out", out.text, "a folder without result.json (or add --force to replace it)"));
    }
  }
}

/// Creates --out (only after every flag was accepted) and checks it can take result.json.
void prepare_output_dir(const std::filesystem::path& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) throw UsageError("--out = " + dir.string() + ": cannot create the folder: " + ec.message());
  if (::access(dir.c_str(), W_OK | X_OK) != 0) {
    throw UsageError("--out = " + dir.string() + ": allowed a writable folder (this one is not)");
  }
}

/// One line on stdout summarising the finished job.
void print_summary(const RunOptions& o, const dem::JobOutcome& r) {
  if (o.job.kind == dem::JobKind::PorosityBounds) {
    std::printf("n_max = %.4f, n_min = %.4f (%zu REFD states, %ld steps, %.1f s)\n", r.bounds.n_max, r.bounds.n_min,
                r.bounds.path.size(), r.bounds.steps, r.wall_time_s);
    return;
  }
  const std::optional<double> rd = r.rd();
  if (r.bounds_known) std::printf("n_max = %.4f, n_min = %.4f; ", r.bounds.n_max, r.bounds.n_min);
  char rd_text[32] = "unknown";
  if (rd) std::snprintf(rd_text, sizeof rd_text, "%.2f %%", 100.0 * *rd);  // rounded, as the attempts below
  std::printf("at sigma3 = %g kPa: n = %.4f, RD = %s, z = %.3f, max sigma3 deviation %.2f %%", o.job.sigma3_kpa,
              r.isotropic->porosity, rd_text,
              r.isotropic->coordination, 100.0 * r.isotropic->max_stress_error);
  // Both RDs: the prepared sample's at sigma0, and (above) at sigma3; with --rd-at sigma3 the tries.
  if (const std::optional<double> p = r.rd_prepared()) std::printf("; prepared: RD = %.2f %% at sigma0", 100.0 * *p);
  if (!r.rd_attempts.empty()) {
    std::printf("\n--rd-at sigma3: %zu preparation%s (target RD -> RD at sigma3):", r.rd_attempts.size(),
                r.rd_attempts.size() == 1 ? "" : "s");
    for (std::size_t k = 0; k < r.rd_attempts.size(); ++k)
      std::printf("%s %.2f -> %.2f %%", k ? "," : "", 100.0 * r.rd_attempts[k].target_rd,
                  100.0 * r.rd_attempts[k].rd_at_sigma3);
  }
  if (r.triaxial) {
    const dem::TriaxialResult& t = *r.triaxial;
    std::printf(
        "\ntriaxial: %zu samples to eps1 = %.1f %%; E0 = %.4g MPa, nu0 = %.3f, phi_peak = %.2f deg, phi_c = %.2f "
        "deg, psi = %.2f deg, I = %.3g, sigma3 max deviation %.2f %%",
        t.samples.size(), 100.0 * t.samples.back().eps1, t.macro.E0 / 1e6, t.macro.nu0, t.macro.phi_peak_deg,
        t.macro.phi_c_deg, t.macro.psi_deg, t.inertial_number, 100.0 * t.sigma3_max_deviation);
  }
  std::printf(" (%.1f s)\n", r.wall_time_s);
  for (const std::string& w : r.warnings()) std::fprintf(stderr, "demctl: warning: %s\n", w.c_str());
}

/// Runs the job and writes its files into --out.
int run_job(const RunOptions& o) {
  ProgressLine progress = ProgressLine::for_stderr();
  dem::JobEvents events = progress.job_events();
  // Snapshots go to DIR/snapshots as they are taken (a large sample's files are megabytes each).
  std::optional<SnapshotFolder> snapshots;
  if (!o.job.spec.triaxial.snapshot_strains.empty()) {
    snapshots.emplace(o.out / "snapshots");
    events.on_snapshot = [&](const dem::TriaxialSnapshot& s) {
      snapshots->add({s.index, s.eps1_target, s.eps1, s.step, s.time, {}, {}}, s.particles_vtp, s.walls_vtp);
    };
  }
  dem::JobOutcome outcome;
  try {
    outcome = dem::run_job(o.job.spec, events);
    progress.finish();
  } catch (...) {
    progress.finish();  // end the terminal line before the error message
    throw;
  }
  print_summary(o, outcome);
  // samples.csv first: result.json names it, and its presence says the run is complete.
  if (outcome.triaxial) {
    write_file_atomically(o.out, "samples.csv", dem::samples_csv(outcome.triaxial->samples));
    std::printf("wrote %s\n", (o.out / "samples.csv").c_str());
  }
  nlohmann::json snapshot_list;
  std::string pvd;
  if (snapshots) {
    snapshots->write_pvd();
    pvd = (std::filesystem::path("snapshots") / dem::kSnapshotsPvdName).string();
    snapshot_list = snapshots->json(o.out);
    std::printf("wrote %zu snapshots and %s\n", snapshots->files().size(), (o.out / pvd).c_str());
  }
  write_file_atomically(o.out, "result.json", run_result_json(o, outcome, snapshot_list, pvd).dump(2) + "\n");
  std::printf("wrote %s\n", (o.out / "result.json").c_str());
  return 0;
}

/// What `run` does once the flags were accepted: a folder that cannot be made is a usage error (2), a
/// job that fails exit 1, with nothing written.
int run(const RunOptions& o) {
  try {
    prepare_output_dir(o.out);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "demctl: %s\n", e.what());
    return 2;
  }
  try {
    return run_job(o);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "demctl: run failed, no result.json written: %s\n", e.what());
    return 1;
  }
}

const char* run_job_help(dem::JobKind kind) {
  switch (kind) {
    case dem::JobKind::PorosityBounds:
      return "REFD (paper 2.3): n_max at phi_mu, then friction lowered to 0 for n_min";
    case dem::JobKind::Sample:
      return "REFD porosity bounds, a sample at --rd (eq. 8), isotropic compression to --sigma3";
    default:
      return "a sample at --rd compressed to --sigma3, then a drained triaxial test (paper 3); "
             "writes DIR/samples.csv too";
  }
}

/// `demctl run KIND`: the job flags (with --threads) and the result folder.
struct RunJobFlags {
  RunJobFlags(CLI::App& run, dem::JobKind k, const std::vector<std::string>& command_line)
      : kind(k),
        job_app(add_command(run, dem::job_kind_name(k), run_job_help(k))),
        flags(job_app, k),
        out(job_app, "--out", "result folder (required); created if missing; gets result.json", "DIR"),
        force(job_app, "--force", "replace an existing DIR/result.json"),
        argv(command_line) {}
  CLI::App* app() const { return job_app; }

  Run check() const {
    reject_extras(job_app);
    RunOptions o;
    o.argv = argv;
    o.job = validate_job_flags(kind, flags.texts(), command_path(job_app));
    o.force = force.on;
    check_out(o, out);
    return [o] { return run(o); };
  }

  dem::JobKind kind;
  CLI::App* job_app;
  JobFlagSet flags;
  TextOption out;
  BoolFlag force;
  std::vector<std::string> argv;
};

}  // namespace

Command add_run_command(CLI::App& app, std::vector<std::string> argv) {
  CLI::App* run = add_command(app, "run", "run a job in this process (no server) and write DIR/result.json");
  std::vector<Command> jobs;
  for (dem::JobKind kind : kJobKinds) jobs.push_back(make_command<RunJobFlags>(*run, kind, argv));
  Command command = command_group(run, jobs, [run] { return no_job_message(run); });
  command.listed_as = "'run porosity-bounds', 'run sample', 'run triaxial'";
  return command;
}

}  // namespace demctl
