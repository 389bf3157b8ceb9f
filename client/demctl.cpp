// demctl: the command-line client of the DEM service (DESIGN.md 1, 2).
//
// `demctl run porosity-bounds|sample|triaxial` runs a job in this process (no server), with the same
// code a worker runs (dem::run_job), and writes DIR/result.json (and DIR/samples.csv for a triaxial
// test). Flags are in the paper's units; see `demctl run triaxial --help`.
//
// The service commands talk to dem-server (service_main.hpp): `submit`, `watch`, `jobs`, `show`,
// `cancel`, `results`, `sweep`, `plot` (which needs the server only for job ids; run folders are read
// locally), `experiment`, `calibrate`, `campaign`, `predict`. Exit codes: 0 done, 1 job failed / cancelled / no results yet,
// 2 bad input, 3 server unreachable, 4 no such job.
#include <unistd.h>

#include <cstdio>
#include <optional>
#include <string>
#include <exception>
#include <filesystem>
#include <system_error>

#include "dem/job.hpp"
#include "dem/job_report.hpp"
#include "file_write.hpp"
#include "progress.hpp"
#include "result_json.hpp"
#include "run_options.hpp"
#include "service_main.hpp"
#include "snapshot_files.hpp"
#include "dem/vtk_snapshot.hpp"

namespace {

/// Creates --out (only after every flag was accepted) and checks it can take result.json.
void prepare_output_dir(const std::filesystem::path& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) throw demctl::UsageError("--out = " + dir.string() + ": cannot create the folder: " + ec.message());
  if (::access(dir.c_str(), W_OK | X_OK) != 0) {
    throw demctl::UsageError("--out = " + dir.string() + ": allowed a writable folder (this one is not)");
  }
}

/// One line on stdout summarising the finished job.
void print_summary(const demctl::RunOptions& o, const dem::JobOutcome& r) {
  if (o.job.kind == dem::JobKind::PorosityBounds) {
    std::printf("n_max = %.4f, n_min = %.4f (%zu REFD states, %ld steps, %.1f s)\n", r.bounds.n_max, r.bounds.n_min,
                r.bounds.path.size(), r.bounds.steps, r.wall_time_s);
    return;
  }
  const std::optional<double> rd = r.rd();
  if (r.bounds_known) std::printf("n_max = %.4f, n_min = %.4f; ", r.bounds.n_max, r.bounds.n_min);
  std::printf("at sigma3 = %g kPa: n = %.4f, RD = %s, z = %.3f, max sigma3 deviation %.2f %%", o.job.sigma3_kpa,
              r.isotropic->porosity, rd ? (std::to_string(100.0 * *rd).substr(0, 5) + " %").c_str() : "unknown",
              r.isotropic->coordination, 100.0 * r.isotropic->max_stress_error);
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

int run(const demctl::RunOptions& o) {
  demctl::ProgressLine progress = demctl::ProgressLine::for_stderr();
  dem::JobEvents events = progress.job_events();
  // Snapshots go to DIR/snapshots as they are taken (a large sample's files are megabytes each).
  std::optional<demctl::SnapshotFolder> snapshots;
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
    demctl::write_file_atomically(o.out, "samples.csv", dem::samples_csv(outcome.triaxial->samples));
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
  demctl::write_file_atomically(o.out, "result.json", demctl::run_result_json(o, outcome, snapshot_list, pvd).dump(2) + "\n");
  std::printf("wrote %s\n", (o.out / "result.json").c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  const demctl::ParseResult parsed = demctl::parse_command_line(argc, argv);
  if (parsed.service) return demctl::run_service_command(*parsed.service);
  if (!parsed.run) {
    std::fputs(parsed.out_text.c_str(), stdout);
    std::fputs(parsed.err_text.c_str(), stderr);
    return parsed.exit_code;
  }
  try {
    prepare_output_dir(parsed.run->out);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "demctl: %s\n", e.what());
    return 2;
  }
  try {
    return run(*parsed.run);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "demctl: run failed, no result.json written: %s\n", e.what());
    return 1;
  }
}
