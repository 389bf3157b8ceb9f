// demctl: the command-line client of the DEM service (DESIGN.md 1, 2).
//
// `demctl run porosity-bounds|sample|triaxial` runs a job in this process (no server), with the same
// code a worker runs. The other commands talk to dem-server: `submit`, `watch`, `jobs`, `show`,
// `cancel`, `results`, `sweep`, `plot` (which needs the server only for job ids; run folders are read
// locally), `experiment`, `calibrate`, `campaign`, `predict`. Each command is one file NAME_command.cpp
// with its options and run (command.hpp); here they are only registered and the one given is run.
// Exit codes: 0 done, 1 job failed / cancelled / no results yet, 2 bad input, 3 server unreachable,
// 4 no such job.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <string>
#include <vector>

#include "calibrate_command.hpp"
#include "campaign_command.hpp"
#include "cancel_command.hpp"
#include "command_line.hpp"
#include "experiment_command.hpp"
#include "jobs_command.hpp"
#include "plot_command.hpp"
#include "predict_command.hpp"
#include "results_command.hpp"
#include "run_command.hpp"
#include "show_command.hpp"
#include "submit_command.hpp"
#include "sweep_command.hpp"
#include "watch_command.hpp"

int main(int argc, char** argv) {
  CLI::App app{"demctl: DEM triaxial simulation service client (after Salot, Gotteland & Villard 2009)", "demctl"};
  app.set_version_flag("--version", std::string("demctl ") + DEM_VERSION);
  app.allow_extras();
  app.footer(
      "Units: stresses in kPa, E_c in MPa, angles in degrees, RD in %, density in kg/m^3 (converted to SI "
      "internally). Signs: stresses compression positive; eps_v positive for dilation.");

  // In the order --help lists them.
  const std::vector<demctl::Command> commands = {
      demctl::add_run_command(app, {argv, argv + argc}),
      demctl::add_submit_command(app),
      demctl::add_watch_command(app),
      demctl::add_jobs_command(app),
      demctl::add_show_command(app),
      demctl::add_cancel_command(app),
      demctl::add_results_command(app),
      demctl::add_sweep_command(app),
      demctl::add_plot_command(app),
      demctl::add_experiment_command(app),
      demctl::add_calibrate_command(app),
      demctl::add_campaign_command(app),
      demctl::add_predict_command(app),
  };
  // Which one runs when a line names several (command_line.hpp): the choice demctl has always made.
  const std::vector<std::string> first_when_several = {"experiment", "calibrate", "campaign", "predict", "submit",
                                                       "plot",       "sweep",     "results",  "cancel",  "show",
                                                       "jobs",       "watch",     "run"};

  const demctl::ParseResult parsed = demctl::parse_command_line(app, commands, first_when_several, argc, argv);
  if (!parsed.run) {
    std::fputs(parsed.out_text.c_str(), stdout);
    std::fputs(parsed.err_text.c_str(), stderr);
    return parsed.exit_code;
  }
  return parsed.run();
}
