#pragma once
// `demctl plot ID|DIR [ID|DIR ...] --out FIG.svg|FIG.png [--force] [--size WxH]`: q–ε1 and εv–ε1 of
// triaxial tests, two panels, the jobs overlaid with a legend of what differs between them.
//
// A source is a job id on the server (GetResults: a succeeded job, or a running one with the samples
// so far) or the folder of a `demctl run triaxial --out DIR` (DIR/samples.csv, DIR/result.json). An
// argument of digits only is a job id (write ./12 for a folder named 12). The server is contacted only
// when a job id is given. Axes: ε1 in %, q in kPa, εv in % (dilation positive).
//
// The extension of --out decides the format: .svg is written directly, .png rendered from the SVG with
// rsvg-convert (Debian librsvg2-bin) run as a subprocess. The figure goes to a temporary file in the
// same folder, renamed into place; an existing file is replaced only with --force.
#include <CLI/CLI.hpp>
#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "command.hpp"
#include "dem/job.hpp"
#include "job_flags.hpp"  // UsageError

namespace demctl {

Command add_plot_command(CLI::App& app);

/// One argument of `demctl plot`.
struct PlotSource {
  std::int64_t job_id = 0;    ///< a job on the server, or 0 ...
  std::filesystem::path dir;  ///< ... a `demctl run triaxial --out` folder
  std::string text;           ///< the argument as given
};

/// One curve to plot: where it comes from, its spec and its samples.
struct PlotCurve {
  std::string name;                      ///< "job 12", or the folder as given ("runs/a")
  dem::JobSpec spec;
  std::vector<double> eps1, q_pa, eps_v; ///< fractions (εv dilation positive), Pa
  std::string note;                      ///< "" or e.g. "running, 40 samples so far"
};

/// One label per job: its name, then only the inputs whose values differ among `specs`, in the
/// paper's units and order ("job 3: σ3 = 100 kPa", "job 4: σ3 = 200 kPa, seed = 2"); numbers with
/// as few digits as tell the jobs' values apart. Nothing differs (one job, identical specs): the name
/// alone. `names` and `specs` have the same length.
std::vector<std::string> legend_labels(const std::vector<std::string>& names, const std::vector<dem::JobSpec>& specs);

/// The inputs every job shares among σ3, RD and the model, e.g. "σ3 = 100 kPa, RD = 47 %, model 3R"
/// (for the panels' titles); "" when none is shared or there is no job.
std::string shared_conditions(const std::vector<dem::JobSpec>& specs);

/// The spec of a `demctl run` from its result.json "inputs" (paper units); fields missing there keep
/// the defaults.
dem::JobSpec spec_from_inputs(const nlohmann::json& inputs);

/// Reads a `demctl run triaxial --out DIR` folder; throws UsageError naming DIR and what is wrong.
PlotCurve read_run_folder(const std::filesystem::path& dir, const std::string& name);

/// Throws UsageError when `arg` is neither a job id nor a folder holding samples.csv and result.json.
PlotSource parse_plot_source(const std::string& arg);

/// The --out format from its extension (case-insensitive): true for .png, false for .svg; else a
/// UsageError naming --out, the value and .svg / .png.
bool plot_out_is_png(const std::filesystem::path& out);
/// Throws UsageError when --out is a folder, its folder does not exist or cannot be written, or it
/// exists and `force` is false.
void check_plot_out(const std::filesystem::path& out, bool force);

/// The figure: q [kPa]–ε1 [%] and εv [%]–ε1 [%], one series per curve in each panel, the legend in
/// the first (legend_labels plus each curve's note).
std::string plot_svg(const std::vector<PlotCurve>& curves, int width, int height);

/// Writes `svg` (or its PNG rendering with `rsvg`) to `out` through a temporary file and a rename;
/// without `force` an existing `out` is not replaced (UsageError).
void write_plot(const std::filesystem::path& out, const std::string& svg, bool png, int width, int height,
                bool force, const std::filesystem::path& rsvg);

}  // namespace demctl
