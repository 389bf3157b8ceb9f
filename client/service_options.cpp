#include "service_options.hpp"

#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <ctime>

#include <fstream>
#include <sstream>
#include <system_error>

#include "campaign_command.hpp"
#include "campaign_report.hpp"
#include "cli_support.hpp"
#include "convert.hpp"
#include "experiment_command.hpp"
#include "plot_command.hpp"
#include "server_address.hpp"
#include "svg_plot.hpp"
#include "sweep_expand.hpp"

namespace demctl {

namespace {

const dem::JobKind kKinds[] = {dem::JobKind::PorosityBounds, dem::JobKind::Sample, dem::JobKind::Triaxial};

/// One leaf command (e.g. `demctl watch`): its app, --server and the connection's credentials.
struct Leaf {
  CLI::App* app = nullptr;
  std::string where;  ///< "watch", "submit triaxial", ...
  std::string server_text;
  CLI::Option* server = nullptr;
  std::string token_file_text, tls_ca_text, tls_cert_text, tls_key_text;
  CLI::Option *token_file = nullptr, *tls_ca = nullptr, *tls_cert = nullptr, *tls_key = nullptr;

  void init(CLI::App* a, std::string w) {
    app = a;
    where = std::move(w);
    app->allow_extras();
    server = app->add_option("--server", server_text,
                             std::string("dem-server address HOST:PORT (default: $DEMCTL_SERVER, else ") +
                                 kDefaultServer + ")");
    server->type_name("HOST:PORT");
    token_file = app->add_option("--token-file", token_file_text,
                                 "file holding the bearer token (default: $DEMCTL_TOKEN; no flag takes the token "
                                 "itself, a command line is visible in ps)");
    token_file->type_name("FILE");
    tls_ca = app->add_option("--tls-ca", tls_ca_text, "connect with TLS, verifying the server against these PEM CAs");
    tls_ca->type_name("FILE");
    tls_cert = app->add_option("--tls-cert", tls_cert_text, "TLS client certificate (PEM) for mutual TLS");
    tls_cert->type_name("FILE");
    tls_key = app->add_option("--tls-key", tls_key_text, "private key (PEM) of --tls-cert");
    tls_key->type_name("FILE");
  }
  std::string address(const char* env) const { return server_address(server->count() ? &server_text : nullptr, env); }
  /// Sets the command's server address and credentials from this leaf's flags and the environment.
  void connect(ServiceCommand& c, const char* env) const {
    c.server = address(env);
    const auto given = [](const CLI::Option* o, const std::string& t) { return o->count() ? &t : nullptr; };
    c.security = channel_security(given(token_file, token_file_text), std::getenv("DEMCTL_TOKEN"),
                                  given(tls_ca, tls_ca_text), given(tls_cert, tls_cert_text),
                                  given(tls_key, tls_key_text));
  }
};

/// A leaf with a positional argument (ID or NAME).
struct PositionalLeaf : Leaf {
  std::string arg_text;
  CLI::Option* arg = nullptr;
  void add_arg(const std::string& name, const std::string& help) {
    arg = app->add_option(name, arg_text, help);
  }
};

/// A job leaf (submit JOB, sweep JOB): the job flags without --threads.
struct JobLeaf : Leaf {
  dem::JobKind kind = dem::JobKind::Triaxial;
  std::unique_ptr<JobFlagSet> flags;
};

std::int64_t parse_integer(const std::string& name, const std::string& text, std::int64_t lo,
                           const std::string& allowed) {
  std::int64_t v = 0;
  const auto [ptr, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
  if (text.empty() || ec != std::errc() || ptr != text.data() + text.size() || v < lo) {
    throw UsageError(bad_flag(name, text, allowed));
  }
  return v;
}

std::int64_t parse_id(const PositionalLeaf& leaf) {
  if (leaf.arg->count() == 0) {
    throw UsageError(leaf.where + " needs a job ID: allowed 'demctl " + leaf.where +
                     " ID' (see demctl " + leaf.where + " --help)");
  }
  return parse_integer("ID", leaf.arg_text, 1, "a job id, an integer >= 1");
}

/// --format: one of `allowed` (the first is the default).
std::string parse_format(CLI::Option* opt, const std::string& text, const std::vector<std::string>& allowed) {
  if (opt->count() == 0) return allowed.front();
  for (const std::string& a : allowed)
    if (text == a) return a;
  std::string list;
  for (const std::string& a : allowed) list += (list.empty() ? "" : ", ") + a;
  throw UsageError(bad_flag("--format", text, list));
}

CLI::Option* add_format(CLI::App* app, std::string& text, const std::string& choices) {
  CLI::Option* o = app->add_option("--format", text, "output format: " + choices);
  o->type_name(choices);
  return o;
}

dem::v1::JobState parse_state(const std::string& text) {
  for (int s = dem::v1::JOB_STATE_WAITING; s <= dem::v1::JOB_STATE_CANCELLED; ++s) {
    const auto state = static_cast<dem::v1::JobState>(s);
    if (text == dem::wire::state_name(state)) return state;
  }
  throw UsageError(bad_flag("--state", text, "waiting, queued, running, succeeded, failed, cancelled"));
}

dem::v1::JobKind parse_kind(const std::string& text) {
  for (dem::JobKind k : kKinds)
    if (text == dem::job_kind_name(k)) return dem::wire::to_proto(k);
  // Listed, never submitted: the server makes them for the jobs that share a prepared sample.
  if (text == dem::job_kind_name(dem::JobKind::Preparation)) return dem::wire::to_proto(dem::JobKind::Preparation);
  throw UsageError(bad_flag("--kind", text, "porosity-bounds, sample, triaxial, preparation"));
}

/// The parsed job leaf of `parent` (submit or sweep) or a usage error naming what is allowed.
const JobLeaf& chosen_job(const std::vector<JobLeaf>& leaves, const CLI::App* parent, const std::string& name,
                          const std::string& also) {
  for (const JobLeaf& l : leaves)
    if (l.app->parsed()) return l;
  const auto extra = first_extra(parent);
  const std::string what = extra && !extra->empty() && (*extra)[0] != '-' ? "unknown job '" + *extra + "'"
                                                                          : name + " needs a job";
  throw UsageError(what + ": allowed porosity-bounds, sample, triaxial" + also + " (see demctl " + name +
                   " --help)");
}

}  // namespace

/// One subcommand per job kind under `parent` ("submit", "sweep"), each with the job flags (without
/// --threads: a worker's setting).
template <class Help>
void add_job_leaves(CLI::App* parent, std::vector<JobLeaf>& leaves, const std::string& verb, Help help) {
  leaves.resize(3);
  for (int k = 0; k < 3; ++k) {
    JobLeaf& l = leaves[k];
    l.kind = kKinds[k];
    const std::string name = dem::job_kind_name(l.kind);
    l.init(parent->add_subcommand(name, help(k)), verb + " " + name);
    l.flags = std::make_unique<JobFlagSet>(l.app, l.kind, false);
  }
}

std::string utc_stamp_name(const std::string& prefix) {
  const std::time_t now = std::time(nullptr);
  std::tm utc{};
  gmtime_r(&now, &utc);
  char buf[64];
  std::strftime(buf, sizeof buf, "%Y%m%d-%H%M%S", &utc);
  return prefix + buf;
}

std::string default_sweep_name() { return utc_stamp_name("sweep-"); }

const char* ServiceCommands::names() {
  return "submit, watch, jobs, show, cancel, results, sweep, plot, experiment, calibrate, campaign, predict";
}

namespace {

constexpr std::uintmax_t kMaxExperimentFileBytes = 64u << 20;

/// The text of an experiment file, or a UsageError "FILE: cannot read ...".
std::string read_experiment_file(const std::string& file) {
  std::error_code ec;
  if (std::filesystem::is_directory(file, ec)) throw UsageError(file + ": cannot read: a folder, allowed a CSV file");
  const std::uintmax_t size = std::filesystem::file_size(file, ec);
  if (!ec && size > kMaxExperimentFileBytes)
    throw UsageError(file + ": " + std::to_string(size) + " bytes: allowed a CSV file of at most 64 MiB");
  std::ifstream in(file, std::ios::binary);
  if (!in) throw UsageError(file + ": cannot read: " + std::generic_category().message(errno));
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

double parse_real(const std::string& flag, const std::string& text, const std::string& allowed, bool (*ok)(double)) {
  errno = 0;
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  if (text.empty() || end == text.c_str() || *end != '\0' || !std::isfinite(v) || errno == ERANGE || !ok(v))
    throw UsageError(bad_flag(flag, text.empty() ? "''" : text, allowed));
  return v;
}

/// The parsed leaf among `leaves`, or a usage error for `parent` naming what is allowed.
template <class L>
const L* chosen_leaf(std::initializer_list<const L*> leaves, const CLI::App* parent, const std::string& name,
                     const std::string& allowed) {
  for (const L* l : leaves)
    if (l->app->parsed()) return l;
  const auto extra = first_extra(parent);
  const std::string what = extra && !extra->empty() && (*extra)[0] != '-' ? "unknown command '" + name + " " + *extra + "'"
                                                                          : name + " needs a command";
  throw UsageError(what + ": allowed " + allowed + " (see demctl " + name + " --help)");
}

std::int64_t parse_campaign_id(const PositionalLeaf& leaf) {
  if (leaf.arg->count() == 0)
    throw UsageError(leaf.where + " needs a campaign ID: allowed 'demctl " + leaf.where + " ID' (see demctl " +
                     leaf.where + " --help)");
  return parse_integer("ID", leaf.arg_text, 1, "a campaign id, an integer >= 1");
}

}  // namespace

struct ServiceCommands::Impl {
  CLI::App* submit = nullptr;
  std::vector<JobLeaf> submit_jobs;
  bool submit_watch[3] = {false, false, false};
  std::string submit_sweep[3];

  PositionalLeaf watch;
  std::string watch_after, watch_format;
  CLI::Option *watch_after_opt = nullptr, *watch_format_opt = nullptr;

  Leaf jobs;
  std::string jobs_state, jobs_kind, jobs_sweep, jobs_format;
  CLI::Option *jobs_state_opt = nullptr, *jobs_kind_opt = nullptr, *jobs_format_opt = nullptr;

  PositionalLeaf show;
  std::string show_format;
  CLI::Option* show_format_opt = nullptr;

  PositionalLeaf cancel;

  PositionalLeaf results;
  std::string results_format, results_out, results_snapshots;
  CLI::Option *results_format_opt = nullptr, *results_out_opt = nullptr, *results_snapshots_opt = nullptr;

  CLI::App* sweep = nullptr;
  std::vector<JobLeaf> sweep_jobs;
  std::string sweep_name[3];
  CLI::Option* sweep_name_opt[3] = {nullptr, nullptr, nullptr};
  PositionalLeaf sweep_show;
  std::string sweep_show_format;
  CLI::Option* sweep_show_format_opt = nullptr;
  Leaf sweep_list;
  std::string sweep_list_format;
  CLI::Option* sweep_list_format_opt = nullptr;

  Leaf plot;
  std::vector<std::string> plot_args;
  CLI::Option* plot_args_opt = nullptr;
  std::string plot_out, plot_size;
  bool plot_force = false;
  CLI::Option *plot_out_opt = nullptr, *plot_size_opt = nullptr;
  PlotOptions build_plot() const;

  // Experiments and campaigns (issue 7).
  CLI::App* experiment = nullptr;
  PositionalLeaf exp_import;
  std::string imp_sigma3, imp_rd, imp_name, imp_strain, imp_stress, imp_sign, imp_format;
  CLI::Option* imp_format_opt = nullptr;
  CLI::Option *imp_sigma3_opt = nullptr, *imp_rd_opt = nullptr, *imp_name_opt = nullptr, *imp_strain_opt = nullptr,
              *imp_stress_opt = nullptr, *imp_sign_opt = nullptr;
  Leaf exp_list;
  std::string exp_list_format;
  CLI::Option* exp_list_format_opt = nullptr;
  PositionalLeaf exp_show;
  std::string exp_show_format;
  CLI::Option* exp_show_format_opt = nullptr;

  Leaf calibrate;
  std::unique_ptr<CalibrateFlags> calibrate_flags;

  CLI::App* campaign = nullptr;
  Leaf camp_list;
  std::string camp_list_format;
  CLI::Option* camp_list_format_opt = nullptr;
  PositionalLeaf camp_show;
  std::string camp_show_format;
  CLI::Option* camp_show_format_opt = nullptr;
  PositionalLeaf camp_cancel;
  PositionalLeaf camp_report;
  std::string camp_report_out;
  bool camp_report_force = false;
  CLI::Option* camp_report_out_opt = nullptr;

  Leaf predict;
  std::string pred_campaign, pred_rd, pred_sigma3, pred_final, pred_name;
  bool pred_watch = false;
  CLI::Option *pred_campaign_opt = nullptr, *pred_rd_opt = nullptr, *pred_sigma3_opt = nullptr,
              *pred_final_opt = nullptr, *pred_name_opt = nullptr;

  void add_calibration_commands(CLI::App& app);
  bool calibration_command_parsed() const;
  bool build_calibration_command(ServiceCommand& c, const char* env) const;

  ServiceCommand build(const char* env) const;
  SweepOptions build_sweep(const JobLeaf& leaf, std::size_t index) const;
};

ServiceCommands::ServiceCommands(CLI::App& app) : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  const char* kind_help[] = {"find n_min, n_max (REFD, paper 2.3)", "a sample at --rd compressed to --sigma3",
                             "a drained triaxial test (paper 3)"};

  m.submit = app.add_subcommand("submit", "submit a job to dem-server; prints the job id as the last line");
  m.submit->allow_extras();
  add_job_leaves(m.submit, m.submit_jobs, "submit", [&](int k) { return std::string(kind_help[k]); });
  for (int k = 0; k < 3; ++k) {
    JobLeaf& l = m.submit_jobs[k];
    l.app->add_flag("--watch", m.submit_watch[k], "then follow the job as `demctl watch` does (and exit like it)");
    l.app->add_option("--sweep", m.submit_sweep[k], "add the job to this sweep (created on first use)")
        ->type_name("NAME");
    l.app->footer("Without --n-min/--n-max the server finds the bounds with a porosity-bounds job of the same "
                  "material (shared by every job that needs them). Threads: the worker's --threads.");
  }

  m.watch.init(app.add_subcommand("watch", "follow a job until it ends: exit 0 succeeded, 1 failed or cancelled"),
               "watch");
  m.watch.add_arg("ID", "job id");
  m.watch_after_opt = m.watch.app->add_option("--after-seq", m.watch_after, "replay only samples after this seq");
  m.watch_after_opt->type_name("N");
  m.watch_format_opt = add_format(m.watch.app, m.watch_format, "text|json");
  m.watch.app->footer("--format json: one JSON object per line on stdout for each event (job, sample, progress).");

  m.jobs.init(app.add_subcommand("jobs", "list jobs"), "jobs");
  m.jobs_state_opt = m.jobs.app->add_option("--state", m.jobs_state, "only jobs in this state");
  m.jobs_state_opt->type_name("waiting|queued|running|succeeded|failed|cancelled");
  m.jobs_kind_opt = m.jobs.app->add_option("--kind", m.jobs_kind, "only jobs of this kind");
  m.jobs_kind_opt->type_name("porosity-bounds|sample|triaxial|preparation");
  m.jobs.app->add_option("--sweep", m.jobs_sweep, "only the jobs of this sweep")->type_name("NAME");
  m.jobs_format_opt = add_format(m.jobs.app, m.jobs_format, "table|json");

  m.show.init(app.add_subcommand("show", "show one job"), "show");
  m.show.add_arg("ID", "job id");
  m.show_format_opt = add_format(m.show.app, m.show_format, "table|json");

  m.cancel.init(app.add_subcommand("cancel", "cancel a job (queued: now; running: its worker stops it)"), "cancel");
  m.cancel.add_arg("ID", "job id");

  m.results.init(app.add_subcommand("results", "the results of a succeeded job, as csv (samples) or json"),
                 "results");
  m.results.add_arg("ID", "job id");
  m.results_format_opt = add_format(m.results.app, m.results_format, "csv|json");
  m.results_out_opt =
      m.results.app->add_option("--out", m.results_out, "write to FILE (atomically) instead of stdout");
  m.results_out_opt->type_name("FILE");
  m.results_snapshots_opt = m.results.app->add_option(
      "--snapshots", m.results_snapshots,
      "write the job's VTK snapshots (submitted with --snapshots) to DIR (created if missing): "
      "particles_NNNN.vtp, walls_NNNN.vtp, snapshots.pvd, as `demctl run --out` writes in snapshots/");
  m.results_snapshots_opt->type_name("DIR");
  m.results.app->footer("csv: the samples, as `demctl run triaxial` writes samples.csv; json: the job's "
                        "result.json (the same keys as `demctl run` writes). --format may be left out with "
                        "--snapshots.");

  m.sweep = app.add_subcommand("sweep", "submit a grid of jobs as one named sweep, list the sweeps (sweep list) or "
                                        "show one (sweep show NAME)");
  m.sweep->allow_extras();
  add_job_leaves(m.sweep, m.sweep_jobs, "sweep",
                 [&](int k) { return std::string(kind_help[k]) + ", over the product of the flags' lists"; });
  for (int k = 0; k < 3; ++k) {
    JobLeaf& l = m.sweep_jobs[k];
    m.sweep_name_opt[k] = l.app->add_option("--name", m.sweep_name[k], "sweep name (default sweep-<UTC time>)");
    m.sweep_name_opt[k]->type_name("NAME");
    l.app->footer(
        "Every job flag may be a comma list (--rd 47,73 --sigma3 100,200,300): the sweep is every "
        "combination, each validated before anything is sent. Not lists: --cycles (its commas separate the "
        "cycles of one job; used by every job, cycles cannot be swept), --snapshots (likewise) and --packing. Prints each job id, "
        "then the sweep name as the last line.");
  }
  m.sweep_show.init(m.sweep->add_subcommand("show", "summarise a sweep: one row per job"), "sweep show");
  m.sweep_show.add_arg("NAME", "sweep name");
  m.sweep_show_format_opt = add_format(m.sweep_show.app, m.sweep_show_format, "table|json");
  m.sweep_list.init(m.sweep->add_subcommand("list", "list the sweeps: name, jobs, creation time (UTC)"), "sweep list");
  m.sweep_list_format_opt = add_format(m.sweep_list.app, m.sweep_list_format, "table|json");

  m.plot.init(app.add_subcommand("plot", "q-eps1 and eps_v-eps1 of triaxial jobs (ids on the server or `demctl run "
                                         "triaxial` folders), overlaid, as SVG or PNG"),
              "plot");
  m.plot_args_opt = m.plot.app->add_option("sources", m.plot_args,
                                           "a job id (succeeded, or running: its samples so far) or the --out folder "
                                           "of `demctl run triaxial` (samples.csv, result.json); one or more");
  m.plot_args_opt->type_name("ID|DIR");
  m.plot_out_opt = m.plot.app->add_option("--out", m.plot_out, "the figure (required): .svg, or .png (rsvg-convert)");
  m.plot_out_opt->type_name("FIG.svg|FIG.png");
  m.plot.app->add_flag("--force", m.plot_force, "replace --out if it exists");
  m.plot_size_opt = m.plot.app->add_option("--size", m.plot_size, "figure size in pixels, each 200..10000");
  m.plot_size_opt->type_name("WIDTHxHEIGHT")->default_str("1100x450");
  m.plot.app->footer(
      "Two panels: q [kPa] and eps_v [%] (dilation positive) against eps1 [%], one curve per argument; the legend "
      "names each job and only the inputs that differ between them (sigma3, RD, model, ang, alpha, E_c, phi_mu, "
      "elements, seed, I, ...). An argument of digits only is a job id (write ./12 for a folder named 12); the server "
      "is contacted only for job ids. The extension of --out decides the format; PNG needs rsvg-convert (Debian "
      "package librsvg2-bin). The figure is written to a temporary file and renamed into place.");
  m.add_calibration_commands(app);
}

void ServiceCommands::Impl::add_calibration_commands(CLI::App& app) {
  experiment = app.add_subcommand("experiment", "laboratory triaxial tests on the server: import FILE.csv, list, show NAME");
  experiment->allow_extras();
  exp_import.init(experiment->add_subcommand("import", "import a drained triaxial test from CSV; prints its macro "
                                                       "parameters, its name as the last line"),
                  "experiment import");
  exp_import.add_arg("FILE", "CSV file: columns eps1, q, eps_v (dem/experiment_csv.hpp; README)");
  imp_sigma3_opt = exp_import.app->add_option("--sigma3", imp_sigma3, "confining stress of the test [kPa], 0 < sigma3 <= 1e6 (required)");
  imp_sigma3_opt->type_name("KPA");
  imp_rd_opt = exp_import.app->add_option("--rd", imp_rd, "relative density of the sample [%], 0..100 (required)");
  imp_rd_opt->type_name("PERCENT");
  imp_name_opt = exp_import.app->add_option("--name", imp_name, "experiment name, 1..100 of A-Za-z0-9._- (default: the file stem)");
  imp_name_opt->type_name("NAME");
  imp_strain_opt = exp_import.app->add_option("--strain-units", imp_strain, "unit of eps1 and eps_v (default: the header's, else percent)");
  imp_strain_opt->type_name("percent|fraction");
  imp_stress_opt = exp_import.app->add_option("--stress-units", imp_stress, "unit of q (default: the header's, else kPa)");
  imp_stress_opt->type_name("Pa|kPa|MPa");
  imp_sign_opt = exp_import.app->add_option("--epsv-positive", imp_sign,
                                             "the sign of eps_v in the file: positive for dilation or for contraction "
                                             "(default: the file's '# eps_v positive:' line, else dilation)");
  imp_sign_opt->type_name("dilation|contraction");
  imp_format_opt = add_format(exp_import.app, imp_format, "text|json");
  exp_import.app->footer("The file is read and checked before anything is sent; a bad file exits 2 with 'FILE: line N, "
                         "column ...'. The server computes the macro parameters (E0, nu0, phi_peak, phi_c, psi) "
                         "with the same definitions as for jobs. --format json: the stored experiment (without its "
                         "points) as one JSON object, the keys of `experiment show --format json`.");
  exp_list.init(experiment->add_subcommand("list", "list the imported experiments"), "experiment list");
  exp_list_format_opt = add_format(exp_list.app, exp_list_format, "table|json");
  exp_show.init(experiment->add_subcommand("show", "show one experiment (json: with its points)"), "experiment show");
  exp_show.add_arg("NAME", "experiment name");
  exp_show_format_opt = add_format(exp_show.app, exp_show_format, "table|json");

  calibrate.init(app.add_subcommand("calibrate", "start a calibration campaign against an imported experiment "
                                                 "(paper 4.4, Fig. 18); prints the campaign id as the last line"),
                 "calibrate");
  calibrate_flags = std::make_unique<CalibrateFlags>(calibrate.app);

  campaign = app.add_subcommand("campaign", "calibration campaigns: list, show ID, cancel ID, report ID --out DIR");
  campaign->allow_extras();
  camp_list.init(campaign->add_subcommand("list", "list the campaigns"), "campaign list");
  camp_list_format_opt = add_format(camp_list.app, camp_list_format, "table|json");
  camp_show.init(campaign->add_subcommand("show", "a campaign: state, targets, steps, candidates, best"), "campaign show");
  camp_show.add_arg("ID", "campaign id");
  camp_show_format_opt = add_format(camp_show.app, camp_show_format, "table|json");
  camp_cancel.init(campaign->add_subcommand("cancel", "cancel a campaign (and its unfinished jobs)"), "campaign cancel");
  camp_cancel.add_arg("ID", "campaign id");
  camp_report.init(campaign->add_subcommand("report", "write calibrated.json, history.csv, curves.csv, curves.svg into DIR"),
                   "campaign report");
  camp_report.add_arg("ID", "campaign id");
  camp_report_out_opt = camp_report.app->add_option("--out", camp_report_out, "report folder (required; created if missing)");
  camp_report_out_opt->type_name("DIR");
  camp_report.app->add_flag("--force", camp_report_force, "replace the report files already in DIR");
  camp_report.app->footer(
      "calibrated.json: the calibrated parameters (SI and paper units), state, experiment, targets, steps, best job "
      "and its macro parameters. history.csv: one row per candidate. curves.csv: both curves in one file, columns "
      "source,eps1,q_kPa,eps_v (source experiment | model = the best job; strains as fractions, eps_v dilation "
      "positive). curves.svg: q-eps1 and eps_v-eps1 (in %), experiment vs model. Every file is written to a "
      "temporary file first and renamed once all are written.");

  predict.init(app.add_subcommand("predict", "triaxial jobs with a campaign's calibrated parameters, as one sweep; "
                                             "prints each job id, then the sweep name as the last line"),
               "predict");
  pred_campaign_opt = predict.app->add_option("--campaign", pred_campaign, "a succeeded campaign (required)");
  pred_campaign_opt->type_name("ID");
  pred_rd_opt = predict.app->add_option("--rd", pred_rd, "target relative density RD [%], 0..100 (required)");
  pred_rd_opt->type_name("PERCENT");
  pred_sigma3_opt = predict.app->add_option("--sigma3", pred_sigma3,
                                             "confining stress(es) sigma_3 [kPa], a comma list, each 0 < sigma3 <= 1e6 (required)");
  pred_sigma3_opt->type_name("KPA[,KPA...]");
  pred_final_opt = predict.app->add_option("--final-strain", pred_final, "stop at this axial strain eps1 [%], 0 < eps1 <= 90");
  pred_final_opt->type_name("PCT")->default_str("20");
  pred_name_opt = predict.app->add_option("--name", pred_name, "sweep name (default predict-<ID>-<UTC yyyymmdd-hhmmss>)");
  pred_name_opt->type_name("SWEEP");
  predict.app->add_flag("--watch", pred_watch,
                        "then follow the jobs one after the other as `demctl watch` does (summaries on stderr; exit "
                        "0 only when every job succeeded)");
  predict.app->footer("Each job is the campaign's triaxial job (sample, REFD and shear settings) with its calibrated "
                      "model, ang, alpha, E_c and phi_mu, at --rd and one --sigma3.");
}

bool ServiceCommands::Impl::calibration_command_parsed() const {
  return experiment->parsed() || calibrate.app->parsed() || campaign->parsed() || predict.app->parsed();
}

bool ServiceCommands::Impl::build_calibration_command(ServiceCommand& c, const char* env) const {
  if (experiment->parsed()) {
    const Leaf* leaf = chosen_leaf<Leaf>({&exp_import, &exp_list, &exp_show}, experiment, "experiment", "import FILE, list, show NAME");
    reject_extras(experiment, "demctl experiment");
    reject_extras(leaf->app, "demctl " + leaf->where);
    if (leaf == &exp_import) {
      if (exp_import.arg->count() == 0)
        throw UsageError("experiment import needs a FILE: allowed 'demctl experiment import FILE.csv --sigma3 KPA --rd PERCENT'");
      if (imp_sigma3_opt->count() == 0)
        throw UsageError("--sigma3 is missing: allowed 0 < sigma3 <= 1e6 (kPa), required by experiment import");
      if (imp_rd_opt->count() == 0) throw UsageError("--rd is missing: allowed 0..100 (%), required by experiment import");
      const double sigma3 = parse_real("--sigma3", imp_sigma3, "0 < sigma3 <= 1e6 (kPa)", [](double v) { return v > 0 && v <= 1e6; });
      const double rd = parse_real("--rd", imp_rd, "0..100 (%)", [](double v) { return v >= 0 && v <= 100; });
      if (imp_name_opt->count()) check_experiment_name("--name", imp_name);
      dem::ExperimentCsvOptions csv;
      if (imp_strain_opt->count()) {
        csv.strain_unit = dem::strain_unit_from_name(imp_strain);
        if (!csv.strain_unit) throw UsageError(bad_flag("--strain-units", imp_strain, "percent, fraction"));
      }
      if (imp_stress_opt->count()) {
        csv.stress_unit = dem::stress_unit_from_name(imp_stress);
        if (!csv.stress_unit) throw UsageError(bad_flag("--stress-units", imp_stress, "Pa, kPa, MPa"));
      }
      if (imp_sign_opt->count()) {
        csv.volumetric_sign = dem::volumetric_sign_from_name(imp_sign);
        if (!csv.volumetric_sign) throw UsageError(bad_flag("--epsv-positive", imp_sign, "dilation, contraction"));
      }
      ExperimentImportOptions o;
      o.json = parse_format(imp_format_opt, imp_format, {"text", "json"}) == "json";
      o.file = exp_import.arg_text;
      o.experiment = experiment_from_csv(o.file, read_experiment_file(o.file), imp_name_opt->count() ? imp_name : "",
                                         sigma3, rd, csv);
      c.action = std::move(o);
    } else if (leaf == &exp_list) {
      c.action = ExperimentListOptions{parse_format(exp_list_format_opt, exp_list_format, {"table", "json"}) == "json"};
    } else {
      if (exp_show.arg->count() == 0) throw UsageError("experiment show needs a NAME: allowed 'demctl experiment show NAME'");
      check_experiment_name("NAME", exp_show.arg_text);
      c.action = ExperimentShowOptions{exp_show.arg_text,
                                       parse_format(exp_show_format_opt, exp_show_format, {"table", "json"}) == "json"};
    }
    leaf->connect(c, env);
    return true;
  }
  if (calibrate.app->parsed()) {
    reject_extras(calibrate.app, "demctl calibrate");
    c.action = calibrate_flags->options("calibrate");
    calibrate.connect(c, env);
    return true;
  }
  if (campaign->parsed()) {
    const Leaf* leaf = chosen_leaf<Leaf>({&camp_list, &camp_show, &camp_cancel, &camp_report}, campaign, "campaign",
                                         "list, show ID, cancel ID, report ID --out DIR");
    reject_extras(campaign, "demctl campaign");
    reject_extras(leaf->app, "demctl " + leaf->where);
    if (leaf == &camp_list) {
      c.action = CampaignListOptions{parse_format(camp_list_format_opt, camp_list_format, {"table", "json"}) == "json"};
    } else if (leaf == &camp_show) {
      c.action = CampaignShowOptions{parse_campaign_id(camp_show),
                                     parse_format(camp_show_format_opt, camp_show_format, {"table", "json"}) == "json"};
    } else if (leaf == &camp_cancel) {
      c.action = CampaignCancelOptions{parse_campaign_id(camp_cancel)};
    } else {
      CampaignReportOptions o;
      o.id = parse_campaign_id(camp_report);
      if (camp_report_out_opt->count() == 0 || camp_report_out.find_first_not_of(" \t") == std::string::npos)
        throw UsageError("--out is missing: allowed a folder path (required; created if missing)");
      o.out = camp_report_out;
      o.force = camp_report_force;
      check_report_dir(o.out, o.force);
      c.action = std::move(o);
    }
    leaf->connect(c, env);
    return true;
  }
  if (predict.app->parsed()) {
    reject_extras(predict.app, "demctl predict");
    PredictOptions o;
    if (pred_campaign_opt->count() == 0) throw UsageError("--campaign is missing: allowed a campaign id, required by predict");
    o.campaign = parse_integer("--campaign", pred_campaign, 1, "a campaign id, an integer >= 1");
    if (pred_rd_opt->count() == 0) throw UsageError("--rd is missing: allowed 0..100 (%), required by predict");
    o.rd_percent = parse_real("--rd", pred_rd, "0..100 (%)", [](double v) { return v >= 0 && v <= 100; });
    if (pred_sigma3_opt->count() == 0)
      throw UsageError("--sigma3 is missing: allowed KPA[,KPA...], each 0 < sigma3 <= 1e6 (kPa), required by predict");
    {
      std::string item;
      std::stringstream in(pred_sigma3);
      const std::string allowed = "a list KPA[,KPA...], each 0 < sigma3 <= 1e6 (kPa)";
      while (std::getline(in, item, ',')) {
        try {
          o.sigma3_kpa.push_back(parse_real("--sigma3", item, allowed, [](double v) { return v > 0 && v <= 1e6; }));
        } catch (const UsageError&) {
          throw UsageError(bad_flag("--sigma3", pred_sigma3, allowed + " ('" + item + "' is not)"));
        }
      }
      if (pred_sigma3.empty() || pred_sigma3.back() == ',' || o.sigma3_kpa.size() > kMaxSweepJobs)
        throw UsageError(bad_flag("--sigma3", pred_sigma3.empty() ? "''" : pred_sigma3,
                                  "a list KPA[,KPA...] of at most " + std::to_string(kMaxSweepJobs) +
                                      ", each 0 < sigma3 <= 1e6 (kPa)"));
    }
    if (pred_final_opt->count())
      o.final_strain_percent =
          parse_real("--final-strain", pred_final, "0 < eps1 <= 90 (%)", [](double v) { return v > 0 && v <= 90; });
    if (pred_name_opt->count()) {
      const bool ok = !pred_name.empty() && pred_name.size() <= 100 &&
                      std::all_of(pred_name.begin(), pred_name.end(), [](char ch) {
                        return std::isalnum(static_cast<unsigned char>(ch)) || ch == '.' || ch == '_' || ch == '-';
                      });
      if (!ok) throw UsageError(bad_flag("--name", "'" + pred_name + "'", "1..100 characters of A-Z a-z 0-9 . _ -"));
      o.name = pred_name;
    } else {
      o.name = utc_stamp_name("predict-" + std::to_string(o.campaign) + "-");
    }
    o.watch = pred_watch;
    c.action = std::move(o);
    predict.connect(c, env);
    return true;
  }
  return false;
}

ServiceCommands::~ServiceCommands() = default;

bool ServiceCommands::parsed() const {
  const Impl& m = *impl_;
  return m.submit->parsed() || m.watch.app->parsed() || m.jobs.app->parsed() || m.show.app->parsed() ||
         m.cancel.app->parsed() || m.results.app->parsed() || m.sweep->parsed() || m.plot.app->parsed() ||
         m.calibration_command_parsed();
}

ServiceCommand ServiceCommands::command(const char* env_server) const { return impl_->build(env_server); }

PlotOptions ServiceCommands::Impl::build_plot() const {
  PlotOptions o;
  if (plot_args.empty())
    throw UsageError("plot needs a job ID or a run folder: allowed 'demctl plot ID|DIR [ID|DIR ...] --out FIG.svg|FIG.png'");
  constexpr std::size_t kMaxCurves = 50;
  if (plot_args.size() > kMaxCurves)
    throw UsageError("plot: " + std::to_string(plot_args.size()) + " curves: allowed at most " +
                     std::to_string(kMaxCurves));
  if (plot_out_opt->count() == 0 || plot_out.find_first_not_of(" \t") == std::string::npos)
    throw UsageError("--out is missing: allowed a file name ending in .svg or .png (required by plot)");
  o.out = plot_out;
  o.png = plot_out_is_png(o.out);
  o.force = plot_force;
  if (plot_size_opt->count()) {
    const std::string allowed = "WIDTHxHEIGHT in pixels, each an integer 200..10000 (e.g. 1100x450)";
    const std::size_t x = plot_size.find('x');
    if (x == std::string::npos) throw UsageError(bad_flag("--size", plot_size.empty() ? "''" : plot_size, allowed));
    try {
      o.width = static_cast<int>(parse_integer("--size", plot_size.substr(0, x), 200, allowed));
      o.height = static_cast<int>(parse_integer("--size", plot_size.substr(x + 1), 200, allowed));
    } catch (const UsageError&) {
      throw UsageError(bad_flag("--size", plot_size, allowed));
    }
    if (o.width > 10000 || o.height > 10000) throw UsageError(bad_flag("--size", plot_size, allowed));
  }
  check_plot_out(o.out, o.force);
  if (o.png) {
    const auto rsvg = svg::find_program("rsvg-convert");
    if (!rsvg)
      throw UsageError("--out = " + plot_out +
                       ": a .png needs rsvg-convert, which is not in $PATH (Debian: apt-get install librsvg2-bin); "
                       ".svg works without it");
    o.rsvg = *rsvg;
  }
  for (const std::string& a : plot_args) o.sources.push_back(parse_plot_source(a));
  return o;
}

SweepOptions ServiceCommands::Impl::build_sweep(const JobLeaf& leaf, std::size_t index) const {
  SweepOptions o;
  o.kind = leaf.kind;
  const FlagTexts flags = leaf.flags->texts();
  for (const FlagTexts& job : expand_sweep(flags)) o.jobs.push_back(validate_job_flags(leaf.kind, job, leaf.where));
  o.name = sweep_name_opt[index]->count() ? sweep_name[index] : default_sweep_name();
  return o;
}

ServiceCommand ServiceCommands::Impl::build(const char* env) const {
  ServiceCommand c;
  if (build_calibration_command(c, env)) return c;
  if (submit->parsed()) {
    const JobLeaf& l = chosen_job(submit_jobs, submit, "submit", "");
    reject_extras(submit, "demctl submit");
    reject_extras(l.app, "demctl " + l.where);
    const std::size_t k = static_cast<std::size_t>(&l - submit_jobs.data());
    SubmitOptions o;
    o.job = validate_job_flags(l.kind, l.flags->texts(), l.where);
    o.watch = submit_watch[k];
    o.sweep = submit_sweep[k];
    l.connect(c, env);
    c.action = std::move(o);
    return c;
  }
  if (plot.app->parsed()) {
    reject_extras(plot.app, "demctl plot");
    c.action = build_plot();
    plot.connect(c, env);
    return c;
  }
  if (sweep->parsed()) {
    if (sweep_list.app->parsed()) {
      reject_extras(sweep, "demctl sweep");
      reject_extras(sweep_list.app, "demctl sweep list");
      c.action = SweepListOptions{parse_format(sweep_list_format_opt, sweep_list_format, {"table", "json"}) == "json"};
      sweep_list.connect(c, env);
      return c;
    }
    if (sweep_show.app->parsed()) {
      reject_extras(sweep, "demctl sweep");
      reject_extras(sweep_show.app, "demctl sweep show");
      if (sweep_show.arg->count() == 0)
        throw UsageError("sweep show needs a sweep NAME: allowed 'demctl sweep show NAME'");
      SweepShowOptions o;
      o.name = sweep_show.arg_text;
      o.json = parse_format(sweep_show_format_opt, sweep_show_format, {"table", "json"}) == "json";
      sweep_show.connect(c, env);
      c.action = std::move(o);
      return c;
    }
    const JobLeaf& l = chosen_job(sweep_jobs, sweep, "sweep", ", or list, show NAME");
    reject_extras(sweep, "demctl sweep");
    reject_extras(l.app, "demctl " + l.where);
    c.action = build_sweep(l, static_cast<std::size_t>(&l - sweep_jobs.data()));
    l.connect(c, env);
    return c;
  }
  const Leaf* leaf = nullptr;
  for (const Leaf* l : {static_cast<const Leaf*>(&watch), &jobs, static_cast<const Leaf*>(&show),
                        static_cast<const Leaf*>(&cancel), static_cast<const Leaf*>(&results)})
    if (l->app->parsed()) leaf = l;
  if (leaf == nullptr) throw UsageError(std::string("a command is required: allowed ") + names());
  reject_extras(leaf->app, "demctl " + leaf->where);
  if (leaf == &watch) {
    WatchOptions o;
    o.id = parse_id(watch);
    if (watch_after_opt->count())
      o.after_seq = parse_integer("--after-seq", watch_after, 0, "an integer >= 0 (a sample seq)");
    o.json = parse_format(watch_format_opt, watch_format, {"text", "json"}) == "json";
    c.action = o;
  } else if (leaf == &jobs) {
    JobsOptions o;
    if (jobs_state_opt->count()) o.state = parse_state(jobs_state);
    if (jobs_kind_opt->count()) o.kind = parse_kind(jobs_kind);
    o.sweep = jobs_sweep;
    o.json = parse_format(jobs_format_opt, jobs_format, {"table", "json"}) == "json";
    c.action = o;
  } else if (leaf == &show) {
    ShowOptions o;
    o.id = parse_id(show);
    o.json = parse_format(show_format_opt, show_format, {"table", "json"}) == "json";
    c.action = o;
  } else if (leaf == &cancel) {
    c.action = CancelOptions{parse_id(cancel)};
  } else {
    ResultsOptions o;
    o.id = parse_id(results);
    if (results_snapshots_opt->count()) {
      const std::filesystem::path dir = results_snapshots;
      std::error_code ec;
      if (results_snapshots.empty() || (std::filesystem::exists(dir, ec) && !std::filesystem::is_directory(dir, ec)))
        throw UsageError(bad_flag("--snapshots", results_snapshots, "a folder path (created if missing; this is not a folder)"));
      o.snapshots = dir;
    }
    o.format = results_format_opt->count() != 0;
    if (!o.format && !o.snapshots)
      throw UsageError("--format is missing: allowed csv, json (required by results unless --snapshots DIR is given)");
    if (o.format) o.csv = parse_format(results_format_opt, results_format, {"csv", "json"}) == "csv";
    if (results_out_opt->count()) {
      const std::filesystem::path out = results_out;
      std::error_code ec;
      const std::filesystem::path dir = out.has_parent_path() ? out.parent_path() : std::filesystem::path(".");
      if (results_out.empty() || !out.has_filename() || std::filesystem::is_directory(out, ec)) {
        throw UsageError(bad_flag("--out", results_out, "a file path (this is a folder)"));
      }
      if (!std::filesystem::is_directory(dir, ec) || ::access(dir.c_str(), W_OK | X_OK) != 0) {
        throw UsageError(bad_flag("--out", results_out, "a file in an existing writable folder"));
      }
      o.out = out;
    }
    c.action = o;
  }
  leaf->connect(c, env);
  return c;
}

}  // namespace demctl
