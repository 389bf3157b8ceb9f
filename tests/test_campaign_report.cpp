// demctl's campaign pieces in-process (issue 7): the SVG plot writer, the campaign report files,
// calibrate's flag validation and predict's job specs. No server.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "calibrate_command.hpp"
#include "campaign_listing.hpp"
#include "campaign_report.hpp"
#include "convert.hpp"
#include "predict_command.hpp"
#include "svg_plot.hpp"
#include "temp_dir.hpp"

namespace {

namespace fs = std::filesystem;
using namespace demctl;

std::size_t count(const std::string& text, const std::string& what) {
  std::size_t n = 0;
  for (std::size_t pos = text.find(what); pos != std::string::npos; pos = text.find(what, pos + what.size())) ++n;
  return n;
}

/// Every tag closed in order (<a ...>...</a>, <b/>), declarations skipped; "" or the first problem.
std::string tag_problem(const std::string& xml) {
  std::vector<std::string> stack;
  std::size_t pos = 0;
  while ((pos = xml.find('<', pos)) != std::string::npos) {
    const std::size_t end = xml.find('>', pos);
    if (end == std::string::npos) return "unterminated tag at " + std::to_string(pos);
    const std::string tag = xml.substr(pos + 1, end - pos - 1);
    pos = end + 1;
    if (tag.empty()) return "empty tag";
    if (tag[0] == '?' || tag[0] == '!') continue;
    if (tag.find('<') != std::string::npos) return "'<' inside a tag: " + tag;
    if (tag[0] == '/') {
      const std::string name = tag.substr(1);
      if (stack.empty() || stack.back() != name) return "unexpected </" + name + ">";
      stack.pop_back();
      continue;
    }
    if (tag.back() == '/') continue;
    stack.push_back(tag.substr(0, tag.find_first_of(" \t\n")));
  }
  if (!stack.empty()) return "unclosed <" + stack.back() + ">";
  // Text between tags must not hold a bare '&' that is not an entity.
  for (std::size_t a = xml.find('&'); a != std::string::npos; a = xml.find('&', a + 1)) {
    const std::size_t semi = xml.find(';', a);
    if (semi == std::string::npos || semi - a > 6) return "bare & at " + std::to_string(a);
  }
  return "";
}

/// The number of x,y pairs in each polyline's points attribute.
std::vector<std::size_t> polyline_sizes(const std::string& svg) {
  std::vector<std::size_t> sizes;
  for (std::size_t pos = svg.find("<polyline"); pos != std::string::npos; pos = svg.find("<polyline", pos + 1)) {
    const std::size_t a = svg.find("points=\"", pos) + 8;
    const std::size_t b = svg.find('"', a);
    std::istringstream in(svg.substr(a, b - a));
    std::string pair;
    std::size_t n = 0;
    while (in >> pair) {
      EXPECT_NE(pair.find(','), std::string::npos) << pair;
      ++n;
    }
    sizes.push_back(n);
  }
  return sizes;
}

bool is_nice(double step) {
  const double mag = std::pow(10.0, std::floor(std::log10(step) + 1e-12));
  const double f = step / mag;
  return std::abs(f - 1) < 1e-9 || std::abs(f - 2) < 1e-9 || std::abs(f - 5) < 1e-9;
}

TEST(SvgPlot, WellFormedWithPolylinesLabelsAndEscapedText) {
  svg::Panel a{"q & <eps1>", "axial strain [%]", "q [kPa]", {}, svg::Corner::BottomRight};
  a.series.push_back({"experiment \"A\" <1>", {0, 1, 2, 3}, {0, 10, 15, 17}, {}});
  // A NaN breaks the line: two polylines of 2 points each.
  a.series.push_back({"model & co", {0, 1, NAN, 3, 4}, {0, 9, 1, 16, 18}, {"#ff0000", 2.0, true, false}});
  svg::Panel b{"volumetric", "axial strain [%]", "eps_v [%]", {}};
  b.series.push_back({"only", {0, 5, 10}, {-0.5, 0.2, 3.0}, {"", 1.0, false, true}});
  const std::string s = svg::render_svg({a, b}, 900, 400);

  EXPECT_EQ(tag_problem(s), "") << s;
  EXPECT_EQ(s.rfind("</svg>\n"), s.size() - 7);
  EXPECT_EQ(count(s, "<polyline"), 4u);
  EXPECT_EQ(polyline_sizes(s), (std::vector<std::size_t>{4, 2, 2, 3}));
  EXPECT_EQ(count(s, "<circle"), 3u);  // markers on `only`
  EXPECT_NE(s.find("q &amp; &lt;eps1&gt;"), std::string::npos);
  EXPECT_NE(s.find("experiment &quot;A&quot; &lt;1&gt;"), std::string::npos);
  EXPECT_NE(s.find("model &amp; co"), std::string::npos);
  EXPECT_EQ(s.find("<eps1>"), std::string::npos);
  for (const char* label : {"axial strain [%]", "q [kPa]", "eps_v [%]", "volumetric", "only"})
    EXPECT_NE(s.find(label), std::string::npos) << label;
  EXPECT_EQ(count(s, "class=\"legend\""), 3u);
  EXPECT_NE(s.find("stroke-dasharray"), std::string::npos);
  EXPECT_EQ(svg::xml_escape("a<b>&'\"\x01"), "a&lt;b&gt;&amp;&apos;&quot;");
}

TEST(SvgPlot, NiceTicks) {
  EXPECT_DOUBLE_EQ(svg::nice_step(10, 5), 2.0);
  EXPECT_DOUBLE_EQ(svg::nice_step(1000, 5), 200.0);
  EXPECT_DOUBLE_EQ(svg::nice_step(0.07, 5), 0.01);
  EXPECT_DOUBLE_EQ(svg::nice_step(0.09, 5), 0.02);
  EXPECT_DOUBLE_EQ(svg::nice_step(268, 5), 50.0);
  EXPECT_DOUBLE_EQ(svg::nice_step(23, 5), 5.0);
  struct Case {
    double lo, hi;
  };
  for (const Case c : {Case{0, 9.7}, Case{0.013, 0.087}, Case{-3, 250}, Case{-1.2, 0.8}, Case{5, 5}, Case{1e5, 3.4e6},
                       Case{0, 20}}) {
    const svg::Axis ax = svg::nice_axis(c.lo, c.hi);
    EXPECT_TRUE(is_nice(ax.step)) << c.lo << ".." << c.hi << ": step " << ax.step;
    EXPECT_LE(ax.lo, c.lo);
    EXPECT_GE(ax.hi, c.hi);
    EXPECT_LT(ax.lo, ax.hi);
    ASSERT_GE(ax.ticks.size(), 3u);
    EXPECT_LE(ax.ticks.size(), 12u);
    for (double t : ax.ticks) EXPECT_NEAR(t / ax.step, std::round(t / ax.step), 1e-6) << t;
  }
  const svg::Axis q = svg::nice_axis(0, 9.7);
  EXPECT_EQ(q.ticks, (std::vector<double>{0, 2, 4, 6, 8, 10}));
  const svg::Axis neg = svg::nice_axis(-3, 250);
  EXPECT_DOUBLE_EQ(neg.step, 50.0);
  EXPECT_DOUBLE_EQ(neg.lo, -50.0);
  EXPECT_DOUBLE_EQ(neg.hi, 250.0);
  EXPECT_EQ(svg::nice_axis(0, 20).ticks, (std::vector<double>{0, 5, 10, 15, 20}));
  EXPECT_EQ(svg::tick_label(0.25, 0.05), "0.25");
  EXPECT_EQ(svg::tick_label(200, 50), "200");
  EXPECT_EQ(svg::tick_label(-0.4, 0.2), "-0.4");
  EXPECT_EQ(svg::tick_label(1e-17, 0.2), "0.0");
}

// ---- the report -----------------------------------------------------------------------------------

dem::v1::ModelParameters params(int spheres, double ang, double alpha, double ec_mpa, double phi) {
  dem::v1::ModelParameters p;
  p.set_spheres_per_element(spheres);
  p.set_angularity(ang);
  p.set_stiffness_ratio(alpha);
  p.set_contact_modulus_pa(ec_mpa * 1e6);
  p.set_friction_deg(phi);
  return p;
}

dem::v1::MacroParameters macro(double e0_mpa, double nu0, double peak, double crit, double psi) {
  dem::v1::MacroParameters m;
  m.set_e0_pa(e0_mpa * 1e6);
  m.set_nu0(nu0);
  m.set_phi_peak_deg(peak);
  m.set_phi_c_deg(crit);
  m.set_psi_deg(psi);
  return m;
}

dem::v1::Campaign campaign() {
  dem::v1::Campaign c;
  c.set_id(7);
  c.set_name("campaigns/7");
  c.set_state(dem::v1::CAMPAIGN_STATE_SUCCEEDED);
  c.set_step(dem::v1::CALIBRATION_STEP_FRICTION);
  c.set_message("calibrated in 3 jobs");
  c.set_sweep("campaign-7");
  c.set_rounds(2);
  c.mutable_spec()->set_experiment("ticino-73-200");
  *c.mutable_target() = macro(120, 0.25, 41, 33, 12);
  *c.mutable_best() = params(3, 1.3, 0.1, 800, 19);
  c.set_best_job_id(12);
  const int rounds[] = {1, 1, 2};
  const dem::v1::JobState states[] = {dem::v1::JOB_STATE_SUCCEEDED, dem::v1::JOB_STATE_FAILED,
                                      dem::v1::JOB_STATE_SUCCEEDED};
  for (int i = 0; i < 3; ++i) {
    dem::v1::CampaignCandidate* k = c.add_candidates();
    k->set_index(i);
    k->set_round(rounds[i]);
    k->set_step(dem::v1::CALIBRATION_STEP_ANGULARITY);
    *k->mutable_params() = params(i == 2 ? 3 : 2, 1.0 + 0.1 * i, 0.1, 800, 25);
    k->set_job_id(10 + i);
    k->set_job_state(states[i]);
    if (states[i] == dem::v1::JOB_STATE_SUCCEEDED) *k->mutable_macro() = macro(100 + i, 0.2, 40 + i, 30 + i, 10);
    if (i == 1) k->set_error("worker lost, twice");
  }
  dem::v1::CampaignStepOutcome* s = c.add_steps();
  s->set_step(dem::v1::CALIBRATION_STEP_ANGULARITY);
  s->set_status("converged");
  *s->mutable_best() = params(3, 1.2, 0.1, 800, 25);
  s->set_best_job_id(12);
  s->set_target(33);
  s->set_reached(32.8);
  s->set_note("2R cannot reach phi_c = 33 deg at ang = 1.4: switched to 3R");
  dem::v1::CampaignStepOutcome* e0 = c.add_steps();
  e0->set_step(dem::v1::CALIBRATION_STEP_CONTACT_MODULUS);
  e0->set_status("resolution");
  e0->set_target(120e6);
  e0->set_reached(118e6);
  return c;
}

dem::v1::Experiment experiment() {
  dem::v1::Experiment e;
  e.set_name("ticino-73-200");
  e.set_sigma3_pa(200e3);
  e.set_rd(0.73);
  e.set_source("ticino.csv");
  for (int i = 0; i < 6; ++i) {
    dem::v1::ExperimentPoint* p = e.add_points();
    p->set_eps1(0.01 * i);
    p->set_q_pa(1e5 * i);
    p->set_eps_v(-0.001 + 0.002 * i);
  }
  *e.mutable_macro() = macro(120, 0.25, 41, 33, 12);
  return e;
}

std::vector<dem::v1::Sample> samples() {
  std::vector<dem::v1::Sample> s(4);
  for (int i = 0; i < 4; ++i) {
    s[i].set_seq(i + 1);
    s[i].set_eps1(0.02 * i);
    s[i].set_q_pa(2.5e5 * i);
    s[i].set_eps_v(0.003 * i);
  }
  return s;
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

std::vector<std::vector<std::string>> read_csv(const fs::path& p, std::vector<std::string>* comments = nullptr) {
  std::vector<std::vector<std::string>> rows;
  std::istringstream in(slurp(p));
  std::string line;
  while (std::getline(in, line)) {
    if (!line.empty() && line[0] == '#') {
      if (comments) comments->push_back(line);
      continue;
    }
    std::vector<std::string> row;
    std::string field;
    bool quoted = false;
    for (char ch : line) {
      if (ch == '"') {
        quoted = !quoted;
      } else if (ch == ',' && !quoted) {
        row.push_back(field);
        field.clear();
      } else {
        field += ch;
      }
    }
    row.push_back(field);
    rows.push_back(row);
  }
  return rows;
}

using TempDir = test_support::TempDir;

/// The report's one experiment, with the best job's (12) samples `model` (empty: no best job yet).
std::vector<ReportExperiment> with_model(const std::vector<dem::v1::Sample>& model) {
  return {{experiment(), model.empty() ? 0 : 12, model}};
}

std::vector<std::string> listing(const fs::path& dir) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

TEST(CampaignReport, WritesTheFourFiles) {
  TempDir tmp;
  const fs::path dir = tmp.path() / "report";  // created by the writer
  const auto written = write_campaign_report(dir, campaign(), with_model(samples()), nullptr, false);
  ASSERT_EQ(written.size(), 4u);
  EXPECT_EQ(listing(dir), (std::vector<std::string>{"calibrated.json", "curves.csv", "curves.svg", "history.csv"}));

  const nlohmann::json j = nlohmann::json::parse(slurp(dir / "calibrated.json"));
  EXPECT_EQ(j["campaign"]["id"], 7);
  EXPECT_EQ(j["campaign"]["state"], "succeeded");
  EXPECT_EQ(j["campaign"]["message"], "calibrated in 3 jobs");
  EXPECT_EQ(j["experiment"]["name"], "ticino-73-200");
  EXPECT_DOUBLE_EQ(j["experiment"]["sigma3_kPa"].get<double>(), 200.0);
  EXPECT_DOUBLE_EQ(j["experiment"]["rd_percent"].get<double>(), 73.0);
  EXPECT_DOUBLE_EQ(j["targets"]["phi_c_deg"].get<double>(), 33.0);
  EXPECT_DOUBLE_EQ(j["targets"]["E0_MPa"].get<double>(), 120.0);
  EXPECT_EQ(j["calibrated"]["paper"]["model"], "3R");
  EXPECT_DOUBLE_EQ(j["calibrated"]["paper"]["ang"].get<double>(), 1.3);
  EXPECT_DOUBLE_EQ(j["calibrated"]["paper"]["E_c_MPa"].get<double>(), 800.0);
  EXPECT_DOUBLE_EQ(j["calibrated"]["paper"]["phi_mu_deg"].get<double>(), 19.0);
  EXPECT_DOUBLE_EQ(j["calibrated"]["si"]["contact_modulus_Pa"].get<double>(), 800e6);
  EXPECT_NEAR(j["calibrated"]["si"]["friction_rad"].get<double>(), 19.0 * M_PI / 180.0, 1e-15);
  ASSERT_EQ(j["steps"].size(), 2u);
  EXPECT_EQ(j["steps"][0]["status"], "converged");
  EXPECT_EQ(j["steps"][0]["step"], "ang -> phi_c");
  EXPECT_DOUBLE_EQ(j["steps"][0]["reached"].get<double>(), 32.8);
  EXPECT_EQ(j["steps"][0]["note"], "2R cannot reach phi_c = 33 deg at ang = 1.4: switched to 3R");
  EXPECT_DOUBLE_EQ(j["steps"][1]["target"].get<double>(), 120.0);  // E0 in MPa
  EXPECT_EQ(j["steps"][1]["unit"], "MPa");
  EXPECT_EQ(j["best_job"]["id"], 12);
  EXPECT_DOUBLE_EQ(j["best_job"]["macro"]["phi_c_deg"].get<double>(), 32.0);  // candidate 2's

  const auto history = read_csv(dir / "history.csv");
  ASSERT_EQ(history.size(), 4u);
  EXPECT_EQ(history[0][0], "index");
  EXPECT_EQ(history[0][6], "E_c_MPa");
  // 16, then replicates and their spread, then the early stop's reason
  for (const auto& row : history) EXPECT_EQ(row.size(), 27u);
  EXPECT_EQ(history[0][24], "early_stop_reason");
  EXPECT_EQ(history[0][25], "experiment");  // one experiment: a row per candidate, each naming it
  EXPECT_EQ(history[3][25], "ticino-73-200");
  EXPECT_EQ(history[3][26], "");  // not stopped early: no bound
  EXPECT_EQ(history[0][16], "replicates");
  EXPECT_EQ(history[3][16], "1");
  EXPECT_EQ(history[3][18], "12");
  EXPECT_EQ(history[3][19], "");  // one replicate: no spread
  EXPECT_EQ(history[1][3], "2R");
  EXPECT_EQ(history[3][3], "3R");
  EXPECT_EQ(history[3][8], "12");
  EXPECT_EQ(history[3][9], "succeeded");
  EXPECT_DOUBLE_EQ(std::stod(history[3][12]), 102.0);
  EXPECT_EQ(history[2][9], "failed");
  EXPECT_EQ(history[2][10], "");  // no macro for a failed job
  EXPECT_EQ(history[2][15], "worker lost, twice");

  std::vector<std::string> comments;
  const auto curves = read_csv(dir / "curves.csv", &comments);
  EXPECT_FALSE(comments.empty());
  ASSERT_EQ(curves.size(), 1u + 6u + 4u);
  EXPECT_EQ(curves[0], (std::vector<std::string>{"source", "eps1", "q_kPa", "eps_v", "experiment"}));
  int experiment_rows = 0, model_rows = 0;
  for (std::size_t i = 1; i < curves.size(); ++i) {
    ASSERT_EQ(curves[i].size(), 5u);
    EXPECT_EQ(curves[i][4], "ticino-73-200");
    (curves[i][0] == "experiment" ? experiment_rows : model_rows)++;
  }
  EXPECT_EQ(experiment_rows, 6);
  EXPECT_EQ(model_rows, 4);
  EXPECT_DOUBLE_EQ(std::stod(curves[6][2]), 500.0);   // 5e5 Pa
  EXPECT_DOUBLE_EQ(std::stod(curves[10][1]), 0.06);   // last model sample
  EXPECT_DOUBLE_EQ(std::stod(curves[10][2]), 750.0);

  const std::string svg = slurp(dir / "curves.svg");
  EXPECT_EQ(tag_problem(svg), "");
  EXPECT_EQ(count(svg, "<polyline"), 4u);  // 2 panels x (experiment, model)
  EXPECT_EQ(polyline_sizes(svg), (std::vector<std::size_t>{6, 4, 6, 4}));
  EXPECT_NE(svg.find("q [kPa]"), std::string::npos);
  EXPECT_NE(svg.find("dilation positive"), std::string::npos);
  EXPECT_NE(svg.find("model (job 12, 3R)"), std::string::npos);
}

// Issue 21: replicates and intervals in `campaign show` (table and JSON) and calibrated.json: each
// step's parameter as value +- interval, or why there is none; candidates' means +- their spread.
TEST(CampaignReport, ShowsValuePlusMinusIntervalAndReplicates) {
  dem::v1::Campaign c = campaign();
  c.mutable_spec()->mutable_settings()->set_replicates(3);
  c.mutable_spec()->mutable_settings()->set_budget(24);
  c.set_jobs(9);
  dem::v1::CampaignCandidate& k = *c.mutable_candidates(2);
  for (int r = 0; r < 3; ++r) {
    dem::v1::CampaignReplicate& w = *k.add_replicates();
    w.set_replicate(r);
    w.set_seed(5 + r);
    w.set_job_id(12 + 10 * r);
    w.set_job_state(dem::v1::JOB_STATE_SUCCEEDED);
  }
  k.set_replicates_succeeded(3);
  *k.mutable_macro_sd() = macro(2, 0.01, 0.4, 0.3, 0.5);
  dem::v1::CampaignStepOutcome& a = *c.mutable_steps(0);
  a.set_reached_sd(0.3);
  a.set_reached_replicates(3);
  dem::v1::ParameterInterval& iv = *a.mutable_interval();
  iv.set_available(true);
  iv.set_estimate(1.21);
  iv.set_low(1.16);
  iv.set_high(1.26);
  iv.set_confidence(0.95);
  iv.set_replicates(3);
  iv.set_dof(6);
  iv.set_method("95 % delta method (inverse regression): ...");
  dem::v1::CampaignStepOutcome& e = *c.mutable_steps(1);
  e.mutable_interval()->set_available(true);
  e.mutable_interval()->set_estimate(400e6);
  e.mutable_interval()->set_low(380e6);
  e.mutable_interval()->set_high(420e6);
  e.mutable_interval()->set_confidence(0.95);

  const std::string text = campaign_details(c);
  EXPECT_NE(text.find("ang = 1.21 +- 0.05 (95 %)"), std::string::npos) << text;
  EXPECT_NE(text.find("E_c = 400 MPa +- 5 % (380..420 MPa, 95 %)"), std::string::npos) << text;
  EXPECT_NE(text.find("32.8 deg +- 0.3 deg (sd of 3)"), std::string::npos) << text;
  EXPECT_NE(text.find("3 candidates x 3 replicates, 9 of 24 jobs"), std::string::npos) << text;
  EXPECT_NE(text.find("3/3 ok (jobs 12,22,32)"), std::string::npos) << text;
  EXPECT_NE(text.find("32.00 +- 0.30"), std::string::npos) << text;  // phi_c mean +- sd

  const nlohmann::json j = campaign_json(c);
  EXPECT_EQ(j["settings"]["replicates"], 3);
  EXPECT_EQ(j["jobs"], 9);
  const nlohmann::json& ji = j["steps"][0]["interval"];
  EXPECT_EQ(ji["available"], true);
  EXPECT_EQ(ji["parameter"], "ang");
  EXPECT_DOUBLE_EQ(ji["estimate"].get<double>(), 1.21);
  EXPECT_NEAR(ji["half_width"].get<double>(), 0.05, 1e-12);
  EXPECT_DOUBLE_EQ(ji["confidence"].get<double>(), 0.95);
  EXPECT_EQ(ji["text"], "ang = 1.21 +- 0.05 (95 %)");
  EXPECT_DOUBLE_EQ(j["steps"][0]["reached_sd"].get<double>(), 0.3);
  EXPECT_DOUBLE_EQ(j["steps"][1]["interval"]["low"].get<double>(), 380.0);  // MPa
  EXPECT_NEAR(j["steps"][1]["interval"]["relative_half_width"].get<double>(), 0.05, 1e-12);
  EXPECT_EQ(j["candidates"][2]["replicates"].size(), 3u);
  EXPECT_EQ(j["candidates"][2]["replicates"][1]["seed"], 6);
  EXPECT_DOUBLE_EQ(j["candidates"][2]["macro_sd"]["phi_c_deg"].get<double>(), 0.3);

  const nlohmann::json cal = calibrated_json(c, {experiment()}, nullptr);
  EXPECT_EQ(cal["intervals"]["ang"]["text"], "ang = 1.21 +- 0.05 (95 %)");
  EXPECT_DOUBLE_EQ(cal["intervals"]["E_c"]["high"].get<double>(), 420.0);
  EXPECT_EQ(cal["campaign"]["jobs"], 9);
  EXPECT_EQ(cal["campaign"]["replicates"], 3);

  // One replicate: no interval, said so.
  dem::v1::Campaign one = campaign();
  one.mutable_steps(0)->mutable_interval()->set_method("no interval (1 replicate)");
  EXPECT_NE(campaign_details(one).find("no interval (1 replicate)"), std::string::npos);
  EXPECT_EQ(calibrated_json(one, {experiment()}, nullptr)["intervals"]["ang"]["text"], "no interval (1 replicate)");
  EXPECT_EQ(campaign_json(one)["steps"][0]["interval"]["available"], false);
}

TEST(CampaignReport, RefusesToOverwriteWithoutForce) {
  TempDir tmp;
  write_campaign_report(tmp.path(), campaign(), with_model(samples()), nullptr, false);
  const std::string before = slurp(tmp.path() / "history.csv");
  dem::v1::Campaign changed = campaign();
  changed.mutable_candidates()->RemoveLast();
  EXPECT_THROW(write_campaign_report(tmp.path(), changed, with_model(samples()), nullptr, false), UsageError);
  EXPECT_THROW(check_report_dir(tmp.path(), false), UsageError);
  EXPECT_EQ(slurp(tmp.path() / "history.csv"), before);
  EXPECT_EQ(listing(tmp.path()).size(), 4u);  // no temporary file left behind
  write_campaign_report(tmp.path(), changed, with_model(samples()), nullptr, true);
  EXPECT_NE(slurp(tmp.path() / "history.csv"), before);
  EXPECT_EQ(listing(tmp.path()).size(), 4u);

  // One existing file is enough to refuse, and then nothing is written.
  TempDir other;
  { std::ofstream(other.path() / "curves.svg") << "mine"; }
  try {
    write_campaign_report(other.path(), campaign(), with_model(samples()), nullptr, false);
    ADD_FAILURE() << "no error";
  } catch (const UsageError& e) {
    EXPECT_NE(std::string(e.what()).find("curves.svg"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("--force"), std::string::npos) << e.what();
  }
  EXPECT_EQ(listing(other.path()), (std::vector<std::string>{"curves.svg"}));
  EXPECT_EQ(slurp(other.path() / "curves.svg"), "mine");
  // A file where the folder should be.
  EXPECT_THROW(check_report_dir(other.path() / "curves.svg", true), UsageError);
}

TEST(CampaignReport, WithoutBestJobTheCurvesHoldTheExperimentOnly) {
  TempDir tmp;
  dem::v1::Campaign c = campaign();
  c.set_state(dem::v1::CAMPAIGN_STATE_RUNNING);
  c.set_best_job_id(0);
  write_campaign_report(tmp.path(), c, with_model({}), nullptr, false);
  const auto curves = read_csv(tmp.path() / "curves.csv");
  EXPECT_EQ(curves.size(), 7u);
  EXPECT_EQ(count(slurp(tmp.path() / "curves.svg"), "<polyline"), 2u);
  EXPECT_TRUE(nlohmann::json::parse(slurp(tmp.path() / "calibrated.json"))["best_job"].is_null());
}

// ---- calibrate and predict ------------------------------------------------------------------------

/// Parses `demctl calibrate ARGS` with CalibrateFlags and validates.
CalibrateOptions calibrate(std::vector<std::string> args) {
  CLI::App app{"t", "demctl"};
  CLI::App* sub = app.add_subcommand("calibrate");
  CalibrateFlags flags(sub);
  args.insert(args.begin(), "calibrate");
  std::vector<const char*> argv = {"demctl"};
  for (const std::string& a : args) argv.push_back(a.c_str());
  app.parse(static_cast<int>(argv.size()), argv.data());
  return flags.options("calibrate");
}

std::string calibrate_error(std::vector<std::string> args) {
  try {
    calibrate(std::move(args));
  } catch (const UsageError& e) {
    return e.what();
  }
  return "";
}

// Issue 21 part 2: a campaign whose closing check switched 2R -> 3R: eight steps, each named with its
// model in the table, the switch in step (d)'s note, and the calibrated model's intervals in
// calibrated.json (the 3R pass's, not the 2R one's).
// Issue 21 part 5: runs used, early stops and failures in show, --format json and calibrated.json; an
// early-stopped candidate is marked with its reason and its phi_peak shown as the bound only (a
// replicate that ended first has a macro, which the planner does not use: neither does the table).
TEST(CampaignReport, CountsAndMarksEarlyStoppedCandidates) {
  dem::v1::Campaign c = campaign();
  c.mutable_spec()->mutable_settings()->set_early_stop(true);
  c.set_jobs(3);
  c.set_early_stops(1);
  c.set_failed_candidates(1);
  dem::v1::CampaignCandidate& k = *c.mutable_candidates(2);
  k.set_step(dem::v1::CALIBRATION_STEP_FRICTION);
  k.mutable_early_stop()->set_bound(44.25);
  k.mutable_early_stop()->set_reason("phi_peak >= 44.25 deg by eps1 = 1.10 %: above target + tolerance 41.50 deg");
  const std::string text = campaign_details(c);
  EXPECT_NE(text.find("runs:"), std::string::npos) << text;
  EXPECT_NE(text.find("3 used, 1 stopped early, 1 failed"), std::string::npos) << text;
  EXPECT_NE(text.find("early-stopped"), std::string::npos) << text;
  EXPECT_NE(text.find("EARLY STOP"), std::string::npos) << text;
  EXPECT_NE(text.find(">= 44.25"), std::string::npos) << text;
  EXPECT_NE(text.find("above target + tolerance 41.50 deg"), std::string::npos) << text;
  EXPECT_EQ(text.find("42.00"), std::string::npos) << "the stopped candidate's own phi_peak is not shown\n" << text;
  const nlohmann::json j = campaign_json(c);
  EXPECT_EQ(j["early_stops"], 1);
  EXPECT_EQ(j["failed_candidates"], 1);
  EXPECT_EQ(j["settings"]["early_stop"], true);
  EXPECT_DOUBLE_EQ(j["candidates"][2]["early_stop"]["bound"].get<double>(), 44.25);
  EXPECT_TRUE(j["candidates"][0]["early_stop"].is_null());
  const nlohmann::json cal = calibrated_json(c, {experiment()}, nullptr);
  EXPECT_EQ(cal["campaign"]["early_stops"], 1);
  EXPECT_EQ(cal["campaign"]["failed_candidates"], 1);
  EXPECT_EQ(cal["campaign"]["runs"], "3 used, 1 stopped early, 1 failed");
  EXPECT_NE(history_csv(c).find(",early_stop_reason,experiment,early_stop_bound_deg\n"), std::string::npos);
  EXPECT_NE(history_csv(c).find("above target + tolerance 41.50 deg"), std::string::npos);
  // A campaign stored before early stop: off, no column.
  const dem::v1::Campaign old = campaign();
  EXPECT_NE(campaign_details(old).find("early stop off"), std::string::npos);
  EXPECT_EQ(campaign_details(old).find("EARLY STOP"), std::string::npos);
  EXPECT_EQ(campaign_json(old)["settings"]["early_stop"], false);
}

TEST(CampaignReport, ShowsTheClosingChecksModelSwitch) {
  dem::v1::Campaign c = campaign();
  c.clear_steps();
  c.mutable_spec()->mutable_settings()->set_planner_revision(1);
  c.mutable_spec()->mutable_settings()->set_tolerance_psi_deg(2.0);
  c.set_message("calibrated in 30 jobs; psi = 11.5 deg (3R), the experiment's 12 deg: within 2 deg");
  const dem::v1::CalibrationStep order[] = {dem::v1::CALIBRATION_STEP_ANGULARITY, dem::v1::CALIBRATION_STEP_STIFFNESS_RATIO,
                                            dem::v1::CALIBRATION_STEP_CONTACT_MODULUS, dem::v1::CALIBRATION_STEP_FRICTION};
  for (int pass = 0; pass < 2; ++pass)
    for (int i = 0; i < 4; ++i) {
      dem::v1::CampaignStepOutcome* s = c.add_steps();
      s->set_step(order[i]);
      s->set_status("converged");
      *s->mutable_best() = params(2 + pass, pass == 0 ? 1.35 : 1.2, 0.1, 800, 19);
      s->set_best_job_id(12);
      s->mutable_interval()->set_method(pass == 0 ? "2R pass" : "3R pass");
      if (i == 3)
        s->set_note(pass == 0 ? "psi = 6 deg (2R), the experiment's 12 deg: outside the tolerance of 2 deg: switched to 3R, all four steps again"
                              : "psi = 11.5 deg (3R), the experiment's 12 deg: within the tolerance of 2 deg");
    }
  const std::string text = campaign_details(c);
  EXPECT_NE(text.find("2R ang -> phi_c"), std::string::npos) << text;
  EXPECT_NE(text.find("3R phi_mu -> phi_peak"), std::string::npos) << text;
  EXPECT_NE(text.find("switched to 3R, all four steps again"), std::string::npos) << text;
  const nlohmann::json j = campaign_json(c);
  ASSERT_EQ(j["steps"].size(), 8u);
  EXPECT_EQ(j["steps"][3]["model"], "2R");
  EXPECT_EQ(j["steps"][4]["model"], "3R");
  EXPECT_NE(j["steps"][3]["note"].get<std::string>().find("switched to 3R"), std::string::npos);
  EXPECT_DOUBLE_EQ(j["settings"]["tolerance_psi_deg"].get<double>(), 2.0);
  EXPECT_EQ(j["settings"]["planner_revision"], 1);
  const nlohmann::json cal = calibrated_json(c, {experiment()}, nullptr);
  ASSERT_EQ(cal["steps"].size(), 8u);
  EXPECT_NE(cal["steps"][3]["note"].get<std::string>().find("switched to 3R"), std::string::npos);
  EXPECT_EQ(cal["intervals"]["ang"]["method"], "3R pass");
  // A campaign stored before the check: no tolerance shown.
  dem::v1::Campaign old = campaign();
  EXPECT_TRUE(campaign_json(old)["settings"]["tolerance_psi_deg"].is_null());
  EXPECT_EQ(campaign_details(old).find("2R ang -> phi_c"), std::string::npos);
}

// Issue 21 part 3: a campaign with a second pass on 2R: eight steps, each named with its pass in the
// table (one model: no model name), the reason in pass 1's step (d) note, each step's pass in
// --format json and calibrated.json, max_passes in the settings, and the intervals of the pass
// that gave the calibrated parameters: pass 2's when it ended, pass 1's when the budget ended pass 2.
TEST(CampaignReport, ShowsTheSecondPass) {
  dem::v1::Campaign c = campaign();
  c.clear_steps();
  c.mutable_spec()->mutable_settings()->set_planner_revision(2);
  c.mutable_spec()->mutable_settings()->set_max_passes(4);
  *c.mutable_best() = params(2, 0.95, 0.3, 400, 27.5);
  c.set_best_job_id(31);
  const dem::v1::CalibrationStep order[] = {dem::v1::CALIBRATION_STEP_ANGULARITY, dem::v1::CALIBRATION_STEP_STIFFNESS_RATIO,
                                            dem::v1::CALIBRATION_STEP_CONTACT_MODULUS, dem::v1::CALIBRATION_STEP_FRICTION};
  for (int pass = 1; pass <= 2; ++pass)
    for (int i = 0; i < 4; ++i) {
      dem::v1::CampaignStepOutcome* s = c.add_steps();
      s->set_step(order[i]);
      s->set_pass_number(pass);
      s->set_status("converged");
      *s->mutable_best() = pass == 1 ? params(2, 1.07, 0.3, 400, 25.4) : params(2, 0.95, 0.3, 400, 27.5);
      s->set_best_job_id(pass == 1 ? 21 : 31);
      s->mutable_interval()->set_method("pass " + std::to_string(pass));
      if (i == 3)
        s->set_note(pass == 1 ? "phi_c = 31.2 deg after phi_mu -> phi_peak (step (a) reached 30.1; target 30 +- 0.5 deg): "
                                "second pass of the four steps from these values"
                              : "phi_c = 30.2 deg after phi_mu -> phi_peak of pass 2 (target 30 +- 0.5 deg): within the "
                                "tolerance");
    }
  const std::string text = campaign_details(c);
  EXPECT_NE(text.find("pass 1 ang -> phi_c"), std::string::npos) << text;
  EXPECT_NE(text.find("pass 2 phi_mu -> phi_peak"), std::string::npos) << text;
  EXPECT_EQ(text.find("2R pass"), std::string::npos) << text;  // one model: not named
  EXPECT_NE(text.find("target 30 +- 0.5 deg): second pass"), std::string::npos) << text;
  const nlohmann::json j = campaign_json(c);
  ASSERT_EQ(j["steps"].size(), 8u);
  EXPECT_EQ(j["steps"][3]["pass"], 1);
  EXPECT_EQ(j["steps"][4]["pass"], 2);
  EXPECT_EQ(j["steps"][4]["step"], "ang -> phi_c");
  EXPECT_EQ(j["settings"]["max_passes"], 4);
  EXPECT_EQ(j["settings"]["planner_revision"], 2);
  const nlohmann::json cal = calibrated_json(c, {experiment()}, nullptr);
  ASSERT_EQ(cal["steps"].size(), 8u);
  EXPECT_EQ(cal["steps"][7]["pass"], 2);
  EXPECT_NE(cal["steps"][3]["note"].get<std::string>().find("second pass"), std::string::npos);
  for (const char* p : {"ang", "alpha", "E_c", "phi_mu"}) EXPECT_EQ(cal["intervals"][p]["method"], "pass 2") << p;

  // The budget ended during pass 2 (its step (b)): the result is pass 1's calibration, and so are
  // the intervals, not those of pass 2's steps that ran.
  dem::v1::Campaign cut = c;
  while (cut.steps_size() > 6) cut.mutable_steps()->RemoveLast();
  cut.mutable_steps(5)->set_status("budget spent");
  *cut.mutable_best() = c.steps(3).best();
  cut.set_best_job_id(21);
  const nlohmann::json cc = calibrated_json(cut, {experiment()}, nullptr);
  for (const char* p : {"ang", "alpha", "E_c", "phi_mu"}) EXPECT_EQ(cc["intervals"][p]["method"], "pass 1") << p;
  EXPECT_NE(campaign_details(cut).find("pass 2 alpha -> nu0"), std::string::npos);

  // Steps of a server before the second pass (no pass on the wire) are pass 1, and a campaign stored
  // before revision 2 has no max_passes.
  dem::v1::Campaign old = campaign();
  EXPECT_EQ(campaign_json(old)["steps"][0]["pass"], 1);
  EXPECT_TRUE(campaign_json(old)["settings"]["max_passes"].is_null());
  EXPECT_EQ(campaign_details(old).find("pass 1"), std::string::npos);
}

TEST(Calibrate, DefaultsAndSpec) {
  const CalibrateOptions o = calibrate({"--experiment", "ticino", "--elements", "500", "--seed", "3"});
  EXPECT_EQ(o.spec.experiment(), "ticino");
  const dem::v1::JobSpec& b = o.spec.base();
  EXPECT_EQ(b.kind(), dem::v1::JOB_KIND_TRIAXIAL);
  EXPECT_EQ(b.sample().spheres_per_element(), 2);
  EXPECT_DOUBLE_EQ(b.sample().angularity(), 1.0);
  EXPECT_DOUBLE_EQ(b.material().stiffness_ratio(), 0.1);
  EXPECT_DOUBLE_EQ(b.material().contact_modulus_pa(), 800e6);
  EXPECT_DOUBLE_EQ(b.material().friction_deg(), 25.0);
  EXPECT_EQ(b.sample().elements(), 500);
  EXPECT_EQ(b.sample().seed(), 3u);
  EXPECT_EQ(b.rd(), 0.0);
  EXPECT_EQ(b.sigma3_pa(), 0.0);
  EXPECT_EQ(b.triaxial().final_strain(), 0.0);
  EXPECT_EQ(o.spec.settings().budget(), 24);
  EXPECT_EQ(o.spec.settings().candidates_per_round(), 2);
  EXPECT_EQ(o.spec.settings().replicates(), 1);  // one replicate per candidate unless asked
  EXPECT_FALSE(o.spec.settings().no_model_switch());
  // Early stop on unless asked off, and sent either way (the server reads absent as its default).
  ASSERT_TRUE(o.spec.settings().has_early_stop());
  EXPECT_TRUE(o.spec.settings().early_stop());
  EXPECT_FALSE(calibrate({"--experiment", "t", "--no-early-stop"}).spec.settings().early_stop());
  EXPECT_EQ(calibrate({"--experiment", "t", "--replicates", "3"}).spec.settings().replicates(), 3);
  EXPECT_DOUBLE_EQ(o.spec.settings().tolerance_psi_deg(), 2.0);  // the closing check's default
  EXPECT_DOUBLE_EQ(calibrate({"--experiment", "t", "--tol-psi", "3.5"}).spec.settings().tolerance_psi_deg(), 3.5);
  EXPECT_EQ(o.spec.settings().max_passes(), 4);  // the second pass's default cap
  EXPECT_EQ(calibrate({"--experiment", "t", "--passes", "1"}).spec.settings().max_passes(), 1);

  const CalibrateOptions p = calibrate({"--experiment", "t", "--model", "3R", "--ang", "0.5", "--budget", "40",
                                        "--candidates", "4", "--tol-e0", "2", "--ec-range", "10:5000",
                                        "--final-strain", "15", "--no-model-switch"});
  EXPECT_EQ(p.spec.base().sample().spheres_per_element(), 3);
  EXPECT_DOUBLE_EQ(p.spec.base().triaxial().final_strain(), 0.15);
  EXPECT_EQ(p.spec.settings().budget(), 40);
  EXPECT_EQ(p.spec.settings().candidates_per_round(), 4);
  EXPECT_DOUBLE_EQ(p.spec.settings().tolerance_e0(), 0.02);
  EXPECT_DOUBLE_EQ(p.spec.settings().contact_modulus_pa().min(), 10e6);
  EXPECT_DOUBLE_EQ(p.spec.settings().contact_modulus_pa().max(), 5000e6);
  EXPECT_TRUE(p.spec.settings().no_model_switch());
}

TEST(Calibrate, BadFlagsNameFlagValueAndRange) {
  EXPECT_NE(calibrate_error({}).find("--experiment is missing"), std::string::npos);
  EXPECT_EQ(calibrate_error({"--experiment", "t", "--budget", "0"}), "--budget = 0: allowed an integer 1..1000");
  EXPECT_EQ(calibrate_error({"--experiment", "t", "--candidates", "17"}), "--candidates = 17: allowed an integer 1..16");
  EXPECT_EQ(calibrate_error({"--experiment", "t", "--replicates", "0"}), "--replicates = 0: allowed an integer 1..10");
  EXPECT_EQ(calibrate_error({"--experiment", "t", "--replicates", "100"}), "--replicates = 100: allowed an integer 1..10");
  EXPECT_EQ(calibrate_error({"--experiment", "t", "--replicates", "two"}), "--replicates = two: allowed an integer 1..10");
  EXPECT_EQ(calibrate_error({"--experiment", "t", "--model", "4R"}), "--model = 4R: allowed 2R, 3R");
  EXPECT_NE(calibrate_error({"--experiment", "t", "--rd", "50"}).find("--rd = 50: allowed not a flag of calibrate"),
            std::string::npos);
  EXPECT_NE(calibrate_error({"--experiment", "t", "--sigma3", "100"}).find("--sigma3 = 100"), std::string::npos);
  EXPECT_NE(calibrate_error({"--experiment", "t", "--rd-at", "sigma3"}).find("--rd-at = sigma3: allowed not a flag of calibrate"),
            std::string::npos);
  EXPECT_NE(calibrate_error({"--experiment", "t", "--ang-range", "1:0.5"}).find("--ang-range = 1:0.5: allowed MIN:MAX"),
            std::string::npos);
  EXPECT_NE(calibrate_error({"--experiment", "t", "--phi", "50"}).find("--phi = 50: allowed inside --phi-range = 15:45"),
            std::string::npos);
  EXPECT_NE(calibrate_error({"--experiment", "t", "--tol-nu0", "0"}).find("--tol-nu0 = 0"), std::string::npos);
  EXPECT_EQ(calibrate_error({"--experiment", "t", "--tol-psi", "0"}), "--tol-psi = 0: allowed 0 < tol <= 10 (deg)");
  EXPECT_EQ(calibrate_error({"--experiment", "t", "--tol-psi", "12"}), "--tol-psi = 12: allowed 0 < tol <= 10 (deg)");
  EXPECT_EQ(calibrate_error({"--experiment", "t", "--tol-psi", "-1"}), "--tol-psi = -1: allowed 0 < tol <= 10 (deg)");
  EXPECT_EQ(calibrate_error({"--experiment", "t", "--passes", "0"}), "--passes = 0: allowed an integer 1..10");
  EXPECT_EQ(calibrate_error({"--experiment", "t", "--passes", "11"}), "--passes = 11: allowed an integer 1..10");
  EXPECT_NE(calibrate_error({"--experiment", "bad name"}).find("--experiment = 'bad name'"), std::string::npos);
  EXPECT_NE(calibrate_error({"--experiment", "t", "--elements", "0"}).find("--elements = 0"), std::string::npos);
}

// Issue 21 part 6: several experiments, by repeating --experiment or by a comma list; the same name
// twice and a bad name refused naming the flag and the value.
TEST(Calibrate, SeveralExperimentsByRepeatOrCommaList) {
  const CalibrateOptions a = calibrate({"--experiment", "low", "--experiment", "high"});
  EXPECT_EQ(a.spec.experiment(), "low");
  ASSERT_EQ(a.spec.more_experiments_size(), 1);
  EXPECT_EQ(a.spec.more_experiments(0), "high");
  const CalibrateOptions b = calibrate({"--experiment", "low,high,mid"});
  ASSERT_EQ(b.spec.more_experiments_size(), 2);
  EXPECT_EQ(b.spec.more_experiments(1), "mid");
  EXPECT_EQ(calibrate({"--experiment", "one"}).spec.more_experiments_size(), 0);
  EXPECT_EQ(calibrate_error({"--experiment", "low", "--experiment", "low"}),
            "--experiment = low: allowed each experiment once (it was given twice)");
  EXPECT_EQ(calibrate_error({"--experiment", "a,b,a"}), "--experiment = a: allowed each experiment once (it was given twice)");
  EXPECT_NE(calibrate_error({"--experiment", "low,bad name"}).find("--experiment = 'bad name'"), std::string::npos);
  EXPECT_NE(calibrate_error({"--experiment", "a,b,c,d,e,f,g,h,i"}).find("allowed at most 8 experiments"), std::string::npos);
}

// The display of a two-experiment campaign: each experiment's targets, per-experiment values in the
// candidates' columns and the steps' table, and the JSON.
TEST(CampaignReport, ShowsEachExperimentOfASeveralExperimentCampaign) {
  dem::v1::Campaign c = campaign();
  for (const char* name : {"low", "high"}) {
    dem::v1::CampaignExperiment& x = *c.add_experiments();
    x.set_name(name);
    x.set_sigma3_pa(std::string(name) == "low" ? 100e3 : 300e3);
    x.set_rd(0.7);
    x.set_final_strain(0.1);
    x.mutable_target()->set_phi_c_deg(std::string(name) == "low" ? 30.0 : 31.0);
  }
  for (dem::v1::CampaignCandidate& k : *c.mutable_candidates()) {
    k.clear_experiments();
    for (int e = 0; e < 2; ++e) {
      dem::v1::CandidateExperiment& x = *k.add_experiments();
      x.set_experiment(e == 0 ? "low" : "high");
      x.set_job_state(dem::v1::JOB_STATE_SUCCEEDED);
      x.mutable_macro()->set_phi_c_deg(e == 0 ? 29.5 : 31.25);
    }
  }
  for (dem::v1::CampaignStepOutcome& s : *c.mutable_steps()) {
    for (int e = 0; e < 2; ++e) {
      dem::v1::StepExperimentOutcome& x = *s.add_experiments();
      x.set_experiment(e == 0 ? "low" : "high");
      x.set_target(e == 0 ? 30.0 : 31.0);
      x.set_reached(e == 0 ? 29.75 : 30.75);
    }
  }
  const std::string text = campaign_details(c);
  EXPECT_NE(text.find("experiments:"), std::string::npos) << text;
  EXPECT_NE(text.find("low (sigma3 100 kPa"), std::string::npos) << text;
  EXPECT_NE(text.find("targets at high:"), std::string::npos) << text;
  EXPECT_NE(text.find("29.50 / 31.25"), std::string::npos) << text;
  EXPECT_NE(text.find("PER EXPERIMENT"), std::string::npos) << text;
  const nlohmann::json j = campaign_json(c);
  ASSERT_EQ(j["experiments"].size(), 2u);
  EXPECT_EQ(j["experiments"][1]["name"], "high");
  EXPECT_DOUBLE_EQ(j["experiments"][1]["sigma3_kPa"].get<double>(), 300.0);
  ASSERT_EQ(j["steps"][0]["experiments"].size(), 2u);
  EXPECT_EQ(j["steps"][0]["experiments"][1]["experiment"], "high");
  ASSERT_EQ(j["candidates"][0]["experiments"].size(), 2u);
  EXPECT_DOUBLE_EQ(j["candidates"][0]["experiments"][1]["macro"]["phi_c_deg"].get<double>(), 31.25);
}

/// The fixture's campaign on two experiments, "ticino-73-200" (the fixture's) and "ticino-73-100":
/// each candidate with two replicates at each (jobs 10+i, 20+i at the first, 30+i, 40+i at the
/// second), the best candidate's (2) first replicate at the second failed; candidate 1 stopped early.
dem::v1::Campaign two_experiment_campaign() {
  dem::v1::Campaign c = campaign();
  c.mutable_spec()->add_more_experiments("ticino-73-100");
  for (const char* name : {"ticino-73-200", "ticino-73-100"}) {
    dem::v1::CampaignExperiment& x = *c.add_experiments();
    x.set_name(name);
    x.set_sigma3_pa(std::string(name) == "ticino-73-200" ? 200e3 : 100e3);
    x.set_rd(0.73);
    x.set_final_strain(std::string(name) == "ticino-73-200" ? 0.1 : 0.08);
  }
  for (dem::v1::CampaignCandidate& k : *c.mutable_candidates()) {
    const int i = k.index();
    k.clear_macro();
    k.set_job_state(dem::v1::JOB_STATE_SUCCEEDED);
    k.clear_error();
    for (int e = 0; e < 2; ++e) {
      dem::v1::CandidateExperiment& x = *k.add_experiments();
      x.set_experiment(e == 0 ? "ticino-73-200" : "ticino-73-100");
      x.set_job_state(dem::v1::JOB_STATE_SUCCEEDED);
      *x.mutable_macro() = macro(e == 0 ? 100 + i : 70 + i, 0.2, 40 + i - 2 * e, 30 + i, 10 + 2 * e);
      *x.mutable_macro_sd() = macro(1, 0.01, 0.5, 0.25, 0.1);
      x.set_replicates_succeeded(e == 1 && i == 2 ? 1 : 2);
      for (int r = 0; r < 2; ++r) {
        dem::v1::CampaignReplicate& w = *k.add_replicates();
        w.set_replicate(r);
        w.set_experiment(e);
        w.set_job_id(10 + i + 10 * (2 * e + r));
        w.set_job_state(e == 1 && i == 2 && r == 0 ? dem::v1::JOB_STATE_FAILED : dem::v1::JOB_STATE_SUCCEEDED);
      }
    }
    if (i == 2) k.mutable_experiments(1)->clear_macro_sd();  // one replicate there: no spread
    *k.mutable_macro() = k.experiments(0).macro();
    if (i == 1) {
      k.mutable_early_stop()->set_bound(43.0);
      k.mutable_early_stop()->set_reason("phi_peak above target + tolerance at both");
      k.mutable_early_stop()->add_experiment_bounds(43.0);
      k.mutable_early_stop()->add_experiment_bounds(41.5);
    }
  }
  return c;
}

dem::v1::Experiment second_experiment() {
  dem::v1::Experiment e = experiment();
  e.set_name("ticino-73-100");
  e.set_sigma3_pa(100e3);
  e.mutable_points()->RemoveLast();  // 5 points: told apart from the first's 6
  *e.mutable_macro() = macro(75, 0.24, 43, 33, 14);
  return e;
}

TEST(CampaignReport, EachExperimentInCalibratedJsonHistoryAndCurves) {
  const dem::v1::Campaign c = two_experiment_campaign();
  // The best candidate (2) at each: its replicates there and the job whose curve is drawn (at the
  // second experiment the first replicate failed: the second's job, 42).
  const std::vector<CandidateAt> at = candidate_at_experiments(c, c.candidates(2));
  ASSERT_EQ(at.size(), 2u);
  EXPECT_EQ(at[0].model_job_id, 12);
  EXPECT_EQ(at[1].model_job_id, 42);
  EXPECT_EQ(at[1].replicate_jobs, (std::vector<std::int64_t>{32, 42}));
  EXPECT_EQ(at[1].job_id, 32);

  TempDir tmp;
  std::vector<dem::v1::Sample> second = samples();
  second.pop_back();  // 3 samples
  write_campaign_report(tmp.path(), c, {{experiment(), 12, samples()}, {second_experiment(), 42, second}}, nullptr,
                        false);
  const nlohmann::json j = nlohmann::json::parse(slurp(tmp.path() / "calibrated.json"));
  EXPECT_EQ(j["experiment"]["name"], "ticino-73-200");  // the first, as with one experiment
  ASSERT_EQ(j["experiments"].size(), 2u);
  const nlohmann::json& b = j["experiments"][1];
  EXPECT_EQ(b["name"], "ticino-73-100");
  EXPECT_DOUBLE_EQ(b["sigma3_kPa"].get<double>(), 100.0);
  EXPECT_DOUBLE_EQ(b["final_strain"].get<double>(), 0.08);
  EXPECT_DOUBLE_EQ(b["targets"]["E0_MPa"].get<double>(), 75.0);           // its own targets
  EXPECT_DOUBLE_EQ(j["experiments"][0]["targets"]["E0_MPa"].get<double>(), 120.0);
  EXPECT_DOUBLE_EQ(b["calibrated"]["macro"]["E0_MPa"].get<double>(), 72.0);  // candidate 2 there
  EXPECT_DOUBLE_EQ(b["calibrated"]["macro"]["phi_peak_deg"].get<double>(), 40.0);
  EXPECT_TRUE(b["calibrated"]["macro_sd"].is_null());  // one replicate succeeded there
  EXPECT_EQ(b["calibrated"]["replicates_succeeded"], 1);
  EXPECT_EQ(b["calibrated"]["curve_job_id"], 42);
  EXPECT_DOUBLE_EQ(j["experiments"][0]["calibrated"]["macro_sd"]["phi_c_deg"].get<double>(), 0.25);

  // history.csv: a row per candidate per experiment, in the experiments' order.
  const auto history = read_csv(tmp.path() / "history.csv");
  ASSERT_EQ(history.size(), 1u + 3u * 2u);
  for (const auto& row : history) ASSERT_EQ(row.size(), 27u);
  EXPECT_EQ(history[5][0], "2");
  EXPECT_EQ(history[5][25], "ticino-73-200");
  EXPECT_EQ(history[6][25], "ticino-73-100");
  EXPECT_EQ(history[6][8], "32");            // its first replicate's job there
  EXPECT_EQ(history[6][18], "32;42");
  EXPECT_EQ(history[6][17], "1");
  EXPECT_DOUBLE_EQ(std::stod(history[6][12]), 72.0);
  EXPECT_DOUBLE_EQ(std::stod(history[5][12]), 102.0);
  EXPECT_EQ(history[6][19], "");             // no spread of one replicate
  // Candidate 1 stopped early: no values, each experiment's bound on its row.
  EXPECT_EQ(history[3][10], "");
  EXPECT_DOUBLE_EQ(std::stod(history[3][26]), 43.0);
  EXPECT_DOUBLE_EQ(std::stod(history[4][26]), 41.5);

  // curves.csv: each experiment's points and the model at it, named.
  std::vector<std::string> comments;
  const auto curves = read_csv(tmp.path() / "curves.csv", &comments);
  int rows[2][2] = {{0, 0}, {0, 0}};
  for (std::size_t i = 1; i < curves.size(); ++i)
    ++rows[curves[i][4] == "ticino-73-100"][curves[i][0] == "model"];
  EXPECT_EQ(rows[0][0], 6);
  EXPECT_EQ(rows[0][1], 4);
  EXPECT_EQ(rows[1][0], 5);
  EXPECT_EQ(rows[1][1], 3);
  ASSERT_GE(comments.size(), 3u);
  EXPECT_NE(comments[1].find("ticino-73-100 (sigma3 = 100 kPa"), std::string::npos) << comments[1];
  EXPECT_NE(comments[1].find("job 42 (the best candidate at ticino-73-100; 3 samples)"), std::string::npos)
      << comments[1];

  // curves.svg: per panel each experiment and its model, a colour each.
  const std::string svg = slurp(tmp.path() / "curves.svg");
  EXPECT_EQ(tag_problem(svg), "");
  EXPECT_EQ(polyline_sizes(svg), (std::vector<std::size_t>{6, 4, 5, 3, 6, 4, 5, 3}));
  EXPECT_NE(svg.find("model at ticino-73-100 (job 42, 3R)"), std::string::npos);
  EXPECT_NE(svg.find("experiment ticino-73-100 (sigma3 = 100 kPa)"), std::string::npos);
  EXPECT_NE(svg.find("(RD = 73 %)"), std::string::npos);

  // campaign show --format json keeps each experiment's early-stop bound.
  const nlohmann::json cj = campaign_json(c);
  EXPECT_EQ(cj["candidates"][1]["early_stop"]["experiment_bounds"], (std::vector<double>{43.0, 41.5}));
  EXPECT_EQ(cj["candidates"][1]["early_stop"]["reason"], "phi_peak above target + tolerance at both");
}

TEST(Predict, JobsFromTheCalibratedParameters) {
  dem::v1::Campaign c = campaign();
  dem::JobSpec base;
  base.kind = dem::JobKind::Triaxial;
  base.sample.elements = 300;
  base.sample.seed = 9;
  base.rd = 0.73;
  base.sigma3 = 200e3;
  base.triaxial.final_strain = 0.1;
  *c.mutable_spec()->mutable_base() = dem::wire::to_proto(base);
  PredictOptions o;
  o.campaign = 7;
  o.rd_percent = 47;
  o.sigma3_kpa = {100, 300};
  o.final_strain_percent = 20;
  const std::vector<JobOptions> jobs = predict_jobs(c, o);
  ASSERT_EQ(jobs.size(), 2u);
  for (std::size_t i = 0; i < 2; ++i) {
    const dem::JobSpec& s = jobs[i].spec;
    EXPECT_EQ(s.sample.spheres_per_element, 3);
    EXPECT_DOUBLE_EQ(s.sample.angularity, 1.3);
    EXPECT_DOUBLE_EQ(s.material.friction_deg, 19.0);
    EXPECT_DOUBLE_EQ(s.material.contact_modulus, 800e6);
    EXPECT_EQ(s.sample.elements, 300);
    EXPECT_EQ(s.sample.seed, 9u);
    EXPECT_DOUBLE_EQ(s.rd, 0.47);
    EXPECT_DOUBLE_EQ(s.triaxial.final_strain, 0.2);
  }
  EXPECT_DOUBLE_EQ(jobs[0].spec.sigma3, 100e3);
  EXPECT_DOUBLE_EQ(jobs[1].spec.sigma3, 300e3);

  c.set_state(dem::v1::CAMPAIGN_STATE_RUNNING);
  try {
    predict_jobs(c, o);
    ADD_FAILURE() << "no error";
  } catch (const ServiceError& e) {
    EXPECT_NE(std::string(e.what()).find("is running"), std::string::npos) << e.what();
  }
}

}  // namespace
