#include "service_options.hpp"

#include <unistd.h>

#include <charconv>
#include <cstdlib>
#include <ctime>

#include "cli_support.hpp"
#include "convert.hpp"
#include "server_address.hpp"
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
  throw UsageError(bad_flag("--kind", text, "porosity-bounds, sample, triaxial"));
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

std::string default_sweep_name() {
  const std::time_t now = std::time(nullptr);
  std::tm utc{};
  gmtime_r(&now, &utc);
  char buf[64];
  std::strftime(buf, sizeof buf, "sweep-%Y%m%d-%H%M%S", &utc);
  return buf;
}

const char* ServiceCommands::names() { return "submit, watch, jobs, show, cancel, results, sweep"; }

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
  std::string results_format, results_out;
  CLI::Option *results_format_opt = nullptr, *results_out_opt = nullptr;

  CLI::App* sweep = nullptr;
  std::vector<JobLeaf> sweep_jobs;
  std::string sweep_name[3];
  CLI::Option* sweep_name_opt[3] = {nullptr, nullptr, nullptr};
  PositionalLeaf sweep_show;
  std::string sweep_show_format;
  CLI::Option* sweep_show_format_opt = nullptr;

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
  m.jobs_kind_opt->type_name("porosity-bounds|sample|triaxial");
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
  m.results.app->footer("csv: the samples, as `demctl run triaxial` writes samples.csv; json: the job's "
                        "result.json (the same keys as `demctl run` writes).");

  m.sweep = app.add_subcommand("sweep", "submit a grid of jobs as one named sweep, or show one (sweep show NAME)");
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
        "cycles of one job; used by every job, cycles cannot be swept) and --packing. Prints each job id, "
        "then the sweep name as the last line.");
  }
  m.sweep_show.init(m.sweep->add_subcommand("show", "summarise a sweep: one row per job"), "sweep show");
  m.sweep_show.add_arg("NAME", "sweep name");
  m.sweep_show_format_opt = add_format(m.sweep_show.app, m.sweep_show_format, "table|json");
}

ServiceCommands::~ServiceCommands() = default;

bool ServiceCommands::parsed() const {
  const Impl& m = *impl_;
  return m.submit->parsed() || m.watch.app->parsed() || m.jobs.app->parsed() || m.show.app->parsed() ||
         m.cancel.app->parsed() || m.results.app->parsed() || m.sweep->parsed();
}

ServiceCommand ServiceCommands::command(const char* env_server) const { return impl_->build(env_server); }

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
  if (sweep->parsed()) {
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
    const JobLeaf& l = chosen_job(sweep_jobs, sweep, "sweep", ", or show NAME");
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
    if (results_format_opt->count() == 0) throw UsageError("--format is missing: allowed csv, json (required by results)");
    o.csv = parse_format(results_format_opt, results_format, {"csv", "json"}) == "csv";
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
