#include "predict_command.hpp"

#include <cstdio>
#include <sstream>
#include <stdexcept>

#include "campaign_listing.hpp"
#include "cli_support.hpp"
#include "convert.hpp"
#include "dem/calibration.hpp"
#include "listing.hpp"
#include "service_command.hpp"
#include "submit_command.hpp"
#include "sweep_command.hpp"
#include "sweep_expand.hpp"
#include "watch_command.hpp"

namespace demctl {

std::vector<JobOptions> predict_jobs(const dem::v1::Campaign& c, const PredictOptions& o) {
  if (c.state() != dem::v1::CAMPAIGN_STATE_SUCCEEDED) {
    throw ServiceError(kExitFailed, "campaign " + std::to_string(c.id()) + " is " + dem::wire::state_name(c.state()) +
                                        ": predict needs a succeeded campaign (its calibrated parameters)");
  }
  if (!c.has_best()) throw ServiceError(kExitFailed, "campaign " + std::to_string(c.id()) + " has no calibrated parameters");
  dem::JobSpec base;
  dem::calibration::Parameters best;
  try {
    base = dem::wire::from_proto(c.spec().base());
    best = dem::wire::from_proto(c.best());
  } catch (const std::exception& e) {
    throw ServiceError(kExitFailed, "campaign " + std::to_string(c.id()) + ": cannot read its spec: " + one_line(e.what()));
  }
  std::vector<JobOptions> jobs;
  for (double sigma3 : o.sigma3_kpa) {
    JobOptions j;
    j.kind = dem::JobKind::Triaxial;
    j.model = model_name(best.spheres_per_element);
    j.rd_percent = o.rd_percent;
    j.sigma3_kpa = sigma3;
    j.spec = dem::calibration::candidate_spec(base, best);
    j.spec.rd = o.rd_percent / 100.0;
    j.spec.sigma3 = 1e3 * sigma3;
    j.spec.triaxial.final_strain = o.final_strain_percent / 100.0;
    // Sampling no coarser than the run: the intervals must fit within the final strain.
    if (j.spec.triaxial.sample_interval > j.spec.triaxial.final_strain)
      j.spec.triaxial.sample_interval = j.spec.triaxial.final_strain;
    if (j.spec.triaxial.initial_sample_interval > j.spec.triaxial.sample_interval)
      j.spec.triaxial.initial_sample_interval = j.spec.triaxial.sample_interval;
    std::erase_if(j.spec.triaxial.cycles, [&](const dem::LoadCycle& cy) { return cy.at_strain >= j.spec.triaxial.final_strain; });
    try {
      j.spec.validate();
    } catch (const std::invalid_argument& e) {
      throw ServiceError(kExitUsage, "--sigma3 = " + num(sigma3) + " (--rd " + num(o.rd_percent) + "): " + one_line(e.what()));
    }
    jobs.push_back(std::move(j));
  }
  return jobs;
}

namespace {

int predict(ServiceClient& client, const PredictOptions& o) {
  const dem::v1::Campaign c = get_campaign(client, o.campaign);
  SweepOptions sweep;
  sweep.kind = dem::JobKind::Triaxial;
  sweep.jobs = predict_jobs(c, o);
  sweep.name = o.name;
  const dem::v1::ModelParameters& b = c.best();
  std::fprintf(stderr, "demctl: predicting with campaign %lld: %s\n", static_cast<long long>(c.id()),
               params_text(b).c_str());
  if (!o.watch) return sweep_command(client, sweep);  // each job id, then the sweep name as the last line
  // As sweep_command, keeping the ids to follow them; the sweep name stays the last line of stdout.
  std::vector<std::int64_t> ids;
  for (const JobOptions& job : sweep.jobs) {
    ids.push_back(submit_job(client, job, sweep.name));
    std::printf("%lld\n", static_cast<long long>(ids.back()));
    std::fflush(stdout);
  }
  std::printf("%s\n", sweep.name.c_str());
  std::fflush(stdout);
  int rc = 0;
  for (std::int64_t id : ids) {
    WatchOptions w;
    w.id = id;
    const int r = watch_command(client, w, stderr);
    if (r != 0 && rc == 0) rc = r;
  }
  return rc;
}

struct PredictFlags {
  explicit PredictFlags(CLI::App& app)
      : leaf(app, "predict", "triaxial jobs with a campaign's calibrated parameters, as one sweep; "
                                           "prints each job id, then the sweep name as the last line"),
        campaign(leaf.app(), "--campaign", "a succeeded campaign (required)", "ID"),
        rd(leaf.app(), "--rd", "target relative density RD [%], 0..100 (required)", "PERCENT"),
        sigma3(leaf.app(), "--sigma3",
               "confining stress(es) sigma_3 [kPa], a comma list, each 0 < sigma3 <= 1e6 (required)", "KPA[,KPA...]"),
        final_strain(leaf.app(), "--final-strain", "stop at this axial strain eps1 [%], 0 < eps1 <= 90", "PCT"),
        name(leaf.app(), "--name", "sweep name (default predict-<ID>-<UTC yyyymmdd-hhmmss>)", "SWEEP"),
        watch(leaf.app(), "--watch",
              "then follow the jobs one after the other as `demctl watch` does (summaries on stderr; exit 0 only "
              "when every job succeeded)") {
    final_strain.option->default_str("20");
    leaf.app()->footer("Each job is the campaign's triaxial job (sample, REFD and shear settings) with its calibrated "
                       "model, ang, alpha, E_c and phi_mu, at --rd and one --sigma3.");
  }
  CLI::App* app() const { return leaf.app(); }

  Run check() const {
    leaf.reject_extras();
    PredictOptions o;
    if (!campaign.given()) throw UsageError("--campaign is missing: allowed a campaign id, required by predict");
    o.campaign = parse_integer("--campaign", campaign.text, 1, "a campaign id, an integer >= 1");
    if (!rd.given()) throw UsageError("--rd is missing: allowed 0..100 (%), required by predict");
    o.rd_percent = parse_real("--rd", rd.text, "0..100 (%)", [](double v) { return v >= 0 && v <= 100; });
    if (!sigma3.given())
      throw UsageError("--sigma3 is missing: allowed KPA[,KPA...], each 0 < sigma3 <= 1e6 (kPa), required by predict");
    o.sigma3_kpa = sigma3_list(sigma3.text);
    if (final_strain.given())
      o.final_strain_percent = parse_real("--final-strain", final_strain.text, "0 < eps1 <= 90 (%)",
                                          [](double v) { return v > 0 && v <= 90; });
    if (name.given()) {
      check_name("--name", name.text);
      o.name = name.text;
    } else {
      o.name = utc_stamp_name("predict-" + std::to_string(o.campaign) + "-");
    }
    o.watch = watch.on;
    return leaf.run([o](ServiceClient& client) { return predict(client, o); });
  }

  /// --sigma3 KPA[,KPA...]: at most kMaxSweepJobs, each 0 < sigma3 <= 1e6.
  static std::vector<double> sigma3_list(const std::string& text) {
    std::vector<double> values;
    std::string item;
    std::stringstream in(text);
    const std::string allowed = "a list KPA[,KPA...], each 0 < sigma3 <= 1e6 (kPa)";
    while (std::getline(in, item, ',')) {
      try {
        values.push_back(parse_real("--sigma3", item, allowed, [](double v) { return v > 0 && v <= 1e6; }));
      } catch (const UsageError&) {
        throw UsageError(bad_flag("--sigma3", text, allowed + " ('" + item + "' is not)"));
      }
    }
    if (text.empty() || text.back() == ',' || values.size() > kMaxSweepJobs)
      throw UsageError(bad_flag("--sigma3", text.empty() ? "''" : text,
                                "a list KPA[,KPA...] of at most " + std::to_string(kMaxSweepJobs) +
                                    ", each 0 < sigma3 <= 1e6 (kPa)"));
    return values;
  }

  ServiceLeaf leaf;
  TextOption campaign, rd, sigma3, final_strain, name;
  BoolFlag watch;
};

}  // namespace

Command add_predict_command(CLI::App& app) { return make_command<PredictFlags>(app); }

}  // namespace demctl
