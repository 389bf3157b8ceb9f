#include "campaign_command.hpp"

#include <cstdint>
#include <string>
#include <vector>

#include "campaign_listing.hpp"
#include "campaign_report.hpp"
#include "cli_support.hpp"
#include "convert.hpp"
#include "job_flags.hpp"
#include "listing.hpp"
#include "service_command.hpp"

namespace demctl {

namespace {

using nlohmann::json;

int list_campaigns(ServiceClient& client, bool as_json) {
  dem::v1::ListCampaignsRequest request;
  dem::v1::ListCampaignsResponse response;
  auto context = ServiceClient::call_context();
  client.check(client.stub().ListCampaigns(context.get(), request, &response));
  if (as_json) {
    json all = json::array();
    for (const dem::v1::Campaign& c : response.campaigns()) {
      json j = campaign_json(c);
      j.erase("candidates");  // ListCampaigns does not carry them
      all.push_back(j);
    }
    print(all.dump(2) + "\n");
    return 0;
  }
  std::vector<std::vector<std::string>> rows = {{"ID", "STATE", "EXPERIMENT", "STEP", "ROUNDS", "BEST", "MESSAGE"}};
  for (const dem::v1::Campaign& c : response.campaigns()) {
    rows.push_back({std::to_string(c.id()), dem::wire::state_name(c.state()), c.spec().experiment(), step_name(c.step()),
                    std::to_string(c.rounds()), c.has_best() ? params_text(c.best()) : "-",
                    c.message().empty() ? "-" : c.message()});
  }
  print(text_table(rows));
  return 0;
}

int show_campaign(ServiceClient& client, std::int64_t id, bool as_json) {
  const dem::v1::Campaign c = get_campaign(client, id);
  print(as_json ? campaign_json(c).dump(2) + "\n" : campaign_details(c));
  return 0;
}

int cancel_campaign(ServiceClient& client, std::int64_t id) {
  dem::v1::CancelCampaignRequest request;
  request.set_id(id);
  dem::v1::Campaign c;
  auto context = ServiceClient::call_context();
  client.check(client.stub().CancelCampaign(context.get(), request, &c));
  print("campaign " + std::to_string(c.id()) + ": " + dem::wire::state_name(c.state()) +
        (c.message().empty() ? "" : " (" + c.message() + ")") + "\n");
  return 0;
}

/// `demctl campaign show ID`.
struct ShowFlags {
  explicit ShowFlags(CLI::App& campaign)
      : leaf(campaign, "show", "a campaign: state, targets, steps, candidates, best"),
        id(leaf.app(), "ID", "campaign id"),
        format(leaf.app(), {"table", "json"}) {}
  CLI::App* app() const { return leaf.app(); }

  Run check() const {
    leaf.reject_extras();
    const std::int64_t campaign = parse_id(leaf, id, "campaign");
    const bool as_json = format.value() == "json";
    return leaf.run([campaign, as_json](ServiceClient& client) { return show_campaign(client, campaign, as_json); });
  }

  ServiceLeaf leaf;
  TextOption id;
  FormatFlag format;
};

/// `demctl campaign cancel ID`.
struct CancelFlags {
  explicit CancelFlags(CLI::App& campaign)
      : leaf(campaign, "cancel", "cancel a campaign (and its unfinished jobs)"),
        id(leaf.app(), "ID", "campaign id") {}
  CLI::App* app() const { return leaf.app(); }

  Run check() const {
    leaf.reject_extras();
    const std::int64_t campaign = parse_id(leaf, id, "campaign");
    return leaf.run([campaign](ServiceClient& client) { return cancel_campaign(client, campaign); });
  }

  ServiceLeaf leaf;
  TextOption id;
};

/// `demctl campaign report ID --out DIR`.
struct ReportFlags {
  explicit ReportFlags(CLI::App& campaign)
      : leaf(campaign, "report", "write calibrated.json, history.csv, curves.csv, curves.svg into DIR"),
        id(leaf.app(), "ID", "campaign id"),
        out(leaf.app(), "--out", "report folder (required; created if missing)", "DIR"),
        force(leaf.app(), "--force", "replace the report files already in DIR") {
    leaf.app()->footer(
        "calibrated.json: the calibrated parameters (SI and paper units), state, experiment, targets, steps, best job "
        "and its macro parameters, and per experiment its targets and the calibrated candidate's values there. "
        "history.csv: one row per candidate per experiment. curves.csv: every curve in one file, columns "
        "source,eps1,q_kPa,eps_v,experiment (source experiment | model = the best candidate's job at that "
        "experiment; strains as fractions, eps_v dilation positive). curves.svg: q-eps1 and eps_v-eps1 (in %), "
        "experiment vs model, a colour per experiment when there are several. Every file is written to a "
        "temporary file first and renamed once all are written.");
  }
  CLI::App* app() const { return leaf.app(); }

  Run check() const {
    leaf.reject_extras();
    CampaignReportOptions o;
    o.id = parse_id(leaf, id, "campaign");
    if (!out.given() || out.text.find_first_not_of(" \t") == std::string::npos)
      throw UsageError("--out is missing: allowed a folder path (required; created if missing)");
    o.out = out.text;
    o.force = force.on;
    check_report_dir(o.out, o.force);
    return leaf.run([o](ServiceClient& client) { return campaign_report_command(client, o); });
  }

  ServiceLeaf leaf;
  TextOption id, out;
  BoolFlag force;
};

}  // namespace

Command add_campaign_command(CLI::App& app) {
  const std::string subcommands = "list, show ID, cancel ID, report ID --out DIR";
  CLI::App* campaign = add_command(app, "campaign", "calibration campaigns: " + subcommands);
  return command_group(campaign,
                       {list_command(*campaign, "list the campaigns", list_campaigns), make_command<ShowFlags>(*campaign),
                        make_command<CancelFlags>(*campaign), make_command<ReportFlags>(*campaign)},
                       [campaign, subcommands] { return no_command_message(campaign, subcommands); });
}

}  // namespace demctl
