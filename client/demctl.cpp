// demctl: the command-line client of the DEM service (DESIGN.md 1, 2).
//
// Implemented: `demctl run porosity-bounds` and `demctl run sample`, which run a job in this process
// (no server) and write DIR/result.json (issue 3). Flags are in the paper's units; see `demctl run
// sample --help`.
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <system_error>

#include "dem/sample_preparation.hpp"
#include "dem/simulation.hpp"
#include "progress.hpp"
#include "result_json.hpp"
#include "run_options.hpp"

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

int run(const demctl::RunOptions& o) {
  using Clock = std::chrono::steady_clock;
  const Clock::time_point t0 = Clock::now();
  const dem::Material material = o.material();
  const dem::SampleSpec spec = o.sample_spec();
  const dem::RefdParams refd = o.refd_params();
  demctl::ProgressLine progress = demctl::ProgressLine::for_stderr();
  const auto seconds = [&] { return std::chrono::duration<double>(Clock::now() - t0).count(); };

  nlohmann::json result;
  try {
    if (o.command == demctl::Command::PorosityBounds) {
      progress.begin_stage("1/1 porosity bounds");
      const dem::PorosityBounds b = dem::find_porosity_bounds(spec, material, refd, progress.callback());
      progress.finish();
      result = demctl::porosity_bounds_json(o, b, seconds());
      std::printf("n_max = %.4f, n_min = %.4f (%zu REFD states, %ld steps, %.1f s)\n", b.n_max, b.n_min, b.path.size(),
                  b.steps, seconds());
    } else {
      const bool given = o.n_min.has_value();
      const int stages = given ? 2 : 3;
      int stage = 0;
      const auto label = [&](const char* what) {
        return std::to_string(++stage) + "/" + std::to_string(stages) + " " + what;
      };
      dem::PorosityBounds b;
      if (given) {
        b.n_min = *o.n_min;
        b.n_max = *o.n_max;
      } else {
        progress.begin_stage(label("porosity bounds"));
        b = dem::find_porosity_bounds(spec, material, refd, progress.callback());
        progress.finish();
      }
      dem::Simulation sim(material);
      progress.begin_stage(label("sample at RD"));
      const dem::SampleResult prepared =
          dem::prepare_sample(spec, material, refd, b, o.rd_percent / 100.0, &sim, progress.callback());
      progress.finish();
      progress.begin_stage(label("isotropic compression"));
      const demctl::IsotropicSettings iso_settings;
      const dem::IsotropicResult iso =
          dem::compress_isotropically(sim, o.sigma3_pa(), iso_settings.tolerance, iso_settings.unbalanced_max,
                                      iso_settings.max_steps, progress.callback());
      progress.finish();
      result = demctl::sample_json(o, b, given, prepared, iso, seconds());
      std::printf(
          "n_max = %.4f, n_min = %.4f; at sigma3 = %g kPa: n = %.4f, RD = %.1f %%, z = %.3f, "
          "max sigma3 deviation %.2f %% (%.1f s)\n",
          b.n_max, b.n_min, o.sigma3_kpa, iso.porosity, result["rd"].get<double>(), iso.coordination,
          100.0 * iso.max_stress_error, seconds());
    }
  } catch (...) {
    progress.finish();  // end the terminal line before the error message
    throw;
  }
  demctl::write_file_atomically(o.out, "result.json", result.dump(2) + "\n");
  std::printf("wrote %s\n", (o.out / "result.json").c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  const demctl::ParseResult parsed = demctl::parse_command_line(argc, argv);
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
