#include "run_options.hpp"

#include <CLI/CLI.hpp>
#include <cstdlib>
#include <memory>
#include <sstream>

#include "cli_support.hpp"

namespace demctl {

namespace {

/// --out: a folder (created later, only once every flag was accepted) without a result.json unless
/// --force.
void check_out(RunOptions& o, CLI::Option* out_opt, const std::string& out_text) {
  if (out_opt->count() == 0 || out_text.find_first_not_of(" \t") == std::string::npos) {
    throw UsageError("--out is missing: allowed a folder path (required; created if missing)");
  }
  o.out = out_text;
  std::error_code ec;
  const auto st = std::filesystem::status(o.out, ec);
  if (std::filesystem::exists(st)) {
    if (!std::filesystem::is_directory(st)) {
      throw UsageError(bad_flag("--out", out_text, "a folder (this is not one)"));
    }
    if (!o.force && std::filesystem::exists(o.out / "result.json", ec)) {
      throw UsageError(bad_flag("--out", out_text, "a folder without result.json (or add --force to replace it)"));
    }
  }
}

/// One `run JOB` subcommand: its job flags and --out/--force.
struct RunCommand {
  RunCommand(dem::JobKind k, CLI::App* a) : kind(k), app(a) {}
  dem::JobKind kind;
  CLI::App* app = nullptr;
  std::unique_ptr<JobFlagSet> flags;
  std::string out_text;
  CLI::Option* out = nullptr;
  bool force = false;
};

}  // namespace

ParseResult parse_command_line(int argc, const char* const* argv) {
  CLI::App app{"demctl: DEM triaxial simulation service client (after Salot, Gotteland & Villard 2009)", "demctl"};
  app.set_version_flag("--version", std::string("demctl ") + DEM_VERSION);
  app.allow_extras();
  app.footer(
      "Units: stresses in kPa, E_c in MPa, angles in degrees, RD in %, density in kg/m^3 (converted to SI "
      "internally). Signs: stresses compression positive; eps_v positive for dilation.");

  CLI::App* run = app.add_subcommand("run", "run a job in this process (no server) and write DIR/result.json");
  run->allow_extras();
  RunCommand commands[] = {
      {dem::JobKind::PorosityBounds,
       run->add_subcommand("porosity-bounds",
                           "REFD (paper 2.3): n_max at phi_mu, then friction lowered to 0 for n_min")},
      {dem::JobKind::Sample,
       run->add_subcommand("sample",
                           "REFD porosity bounds, a sample at --rd (eq. 8), isotropic compression to --sigma3")},
      {dem::JobKind::Triaxial,
       run->add_subcommand("triaxial",
                           "a sample at --rd compressed to --sigma3, then a drained triaxial test (paper 3); "
                           "writes DIR/samples.csv too")},
  };
  for (RunCommand& c : commands) {
    c.app->allow_extras();
    c.flags = std::make_unique<JobFlagSet>(c.app, c.kind);
    c.out = c.app->add_option("--out", c.out_text, "result folder (required); created if missing; gets result.json");
    c.out->type_name("DIR");
    c.app->add_flag("--force", c.force, "replace an existing DIR/result.json");
  }

  ServiceCommands service(app);

  ParseResult r;
  try {
    app.parse(argc, argv);
  } catch (const CLI::Success& e) {  // --help, --help-all, --version
    std::ostringstream out, err;
    r.exit_code = app.exit(e, out, err);
    r.out_text = out.str();
    return r;
  } catch (const CLI::ArgumentMismatch& e) {
    // "--out: 1 required TEXT missing": a flag at the end of the line without its value.
    const std::string what = one_line(e.what());
    const std::string flag = what.substr(0, what.find(':'));
    r.exit_code = 2;
    r.err_text = what.find("missing") != std::string::npos
                     ? "demctl: " + flag + " has no value: allowed " + flag + " VALUE (see demctl run --help)\n"
                     : "demctl: " + what + ": allowed " + flag + " once, with one value\n";
    return r;
  } catch (const CLI::ParseError& e) {
    r.exit_code = 2;
    r.err_text = "demctl: " + one_line(e.what()) + ": allowed usage as in demctl --help\n";
    return r;
  }

  try {
    if (!run->parsed() && !service.parsed()) {
      const auto extra = first_extra(&app);
      if (extra && !extra->empty() && (*extra)[0] != '-') {
        throw UsageError("unknown command '" + *extra + "': allowed run, " + ServiceCommands::names() +
                         " (see demctl --help)");
      }
      throw UsageError("a command is required: allowed 'run porosity-bounds', 'run sample', 'run triaxial', " +
                       std::string(ServiceCommands::names()) + " (see demctl --help)");
    }
    if (auto extra = first_extra(&app)) throw UsageError(unknown_message(*extra, "demctl"));
    if (service.parsed()) {
      r.service = service.command(std::getenv("DEMCTL_SERVER"));
      return r;
    }
    RunCommand* chosen = nullptr;
    for (RunCommand& c : commands)
      if (c.app->parsed()) chosen = &c;
    if (chosen == nullptr) {
      const auto extra = first_extra(run);
      const std::string what = extra && !extra->empty() && (*extra)[0] != '-' ? "unknown job '" + *extra + "'"
                                                                              : std::string("run needs a job");
      throw UsageError(what + ": allowed porosity-bounds, sample, triaxial (see demctl run --help)");
    }
    if (auto extra = first_extra(run)) throw UsageError(unknown_message(*extra, "demctl run"));
    const std::string where = std::string("run ") + dem::job_kind_name(chosen->kind);
    if (auto extra = first_extra(chosen->app)) throw UsageError(unknown_message(*extra, "demctl " + where));
    RunOptions o;
    for (int i = 0; i < argc; ++i) o.argv.emplace_back(argv[i]);
    o.job = validate_job_flags(chosen->kind, chosen->flags->texts(), where);
    o.force = chosen->force;
    check_out(o, chosen->out, chosen->out_text);
    r.run = std::move(o);
  } catch (const UsageError& e) {
    r.run.reset();
    r.service.reset();
    r.exit_code = 2;
    r.err_text = std::string("demctl: ") + one_line(e.what()) + "\n";
  }
  return r;
}

}  // namespace demctl
