// `demctl plot` and `demctl sweep list` (and --format json on every listing command).
//
// In-process: the legend of what differs (legend_labels), the figure (plot_svg on svg_plot.hpp: two
// panels, one series per job and panel, legend texts, axis labels, samples at the expected pixel
// coordinates), PNG rendering with rsvg-convert (signature and IHDR size), run folders.
// Real processes (tests/service_fixture.hpp): dem-server and a dem-worker on 127.0.0.1 with an
// ephemeral port, demctl as a subprocess; every process is killed and reaped, every wait bounded.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <set>
#include <sstream>

#include "dem/job_report.hpp"
#include "plot_command.hpp"
#include "service_fixture.hpp"
#include "svg_plot.hpp"

namespace {

using namespace service_test;

std::size_t count(const std::string& text, const std::string& what) {
  std::size_t n = 0;
  for (std::size_t pos = text.find(what); pos != std::string::npos; pos = text.find(what, pos + what.size())) ++n;
  return n;
}

struct Polyline {
  int series = -1;  ///< data-series
  std::string stroke;
  std::vector<std::pair<double, double>> second;  ///< the points
};

/// Every polyline, in document order.
std::vector<Polyline> polylines(const std::string& svg) {
  std::vector<Polyline> out;
  for (std::size_t pos = svg.find("<polyline"); pos != std::string::npos; pos = svg.find("<polyline", pos + 1)) {
    const std::size_t end = svg.find("/>", pos);
    const std::string tag = svg.substr(pos, end - pos);
    const std::size_t ds = tag.find("data-series=\"");
    const int series = ds == std::string::npos ? -1 : std::stoi(tag.substr(ds + 13));
    const std::size_t a = tag.find("points=\"") + 8;
    std::istringstream in(tag.substr(a, tag.find('"', a) - a));
    std::vector<std::pair<double, double>> pts;
    std::string pair;
    while (in >> pair) {
      const std::size_t comma = pair.find(',');
      pts.emplace_back(std::stod(pair.substr(0, comma)), std::stod(pair.substr(comma + 1)));
    }
    const std::size_t st = tag.find("stroke=\"") + 8;
    out.push_back({series, tag.substr(st, tag.find('"', st) - st), pts});
  }
  return out;
}

std::string slurp(const fs::path& p) { return read_text(p); }

/// PNG: the signature, then the IHDR chunk's width and height; nullopt when not a PNG.
std::optional<std::pair<std::uint32_t, std::uint32_t>> png_size(const fs::path& p) {
  const std::string s = slurp(p);
  static const unsigned char sig[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  if (s.size() < 24 || s.compare(0, 8, std::string(reinterpret_cast<const char*>(sig), 8)) != 0 ||
      s.compare(12, 4, "IHDR") != 0)
    return std::nullopt;
  const auto be32 = [&](std::size_t at) {
    std::uint32_t v = 0;
    for (std::size_t i = 0; i < 4; ++i) v = (v << 8) | static_cast<unsigned char>(s[at + i]);
    return v;
  };
  return std::make_pair(be32(16), be32(20));
}

dem::JobSpec base_spec() {
  dem::JobSpec s;
  s.kind = dem::JobKind::Triaxial;
  s.sigma3 = 100e3;
  s.rd = 0.47;
  return s;
}

const std::string kSigma3 = "\u03c3\u2083";  // σ₃

// --- legend_labels -------------------------------------------------------------------------------

TEST(PlotLegend, OnlySigma3Differs) {
  dem::JobSpec a = base_spec(), b = base_spec();
  b.sigma3 = 200e3;
  EXPECT_EQ(demctl::legend_labels({"job 3", "job 4"}, {a, b}),
            (std::vector<std::string>{"job 3: " + kSigma3 + " = 100 kPa", "job 4: " + kSigma3 + " = 200 kPa"}));
  EXPECT_EQ(demctl::shared_conditions({a, b}), "RD = 47 %, model 3R");
}

TEST(PlotLegend, SeveralFieldsInThePapersUnitsAndOrder) {
  dem::JobSpec a = base_spec(), b = base_spec(), c = base_spec();
  b.rd = 0.73;
  b.sample.spheres_per_element = 2;
  b.material.contact_modulus = 400e6;
  c.material.friction_deg = 25.0;
  c.sample.seed = 7;
  c.sample.elements = 1000;
  c.material.stiffness_ratio = 0.3;
  c.sample.angularity = 1.3001;  // told apart from 1.3 with as many digits as it takes
  c.triaxial.inertial_number = 1e-3;
  const std::vector<std::string> got = demctl::legend_labels({"job 1", "job 2", "run-c"}, {a, b, c});
  const std::string phi = "\u03c6_\u03bc", alpha = "\u03b1";
  EXPECT_EQ(got[0], "job 1: RD = 47 %, model 3R, ang = 1.3, " + alpha + " = 0.1, E_c = 800 MPa, " + phi +
                        " = 19\u00b0, 8000 elements, seed = 1, I = 0.00017");
  EXPECT_EQ(got[1], "job 2: RD = 73 %, model 2R, ang = 1.3, " + alpha + " = 0.1, E_c = 400 MPa, " + phi +
                        " = 19\u00b0, 8000 elements, seed = 1, I = 0.00017");
  EXPECT_EQ(got[2], "run-c: RD = 47 %, model 3R, ang = 1.3001, " + alpha + " = 0.3, E_c = 800 MPa, " + phi +
                        " = 25\u00b0, 1000 elements, seed = 7, I = 0.001");
  EXPECT_EQ(demctl::shared_conditions({a, b, c}), kSigma3 + " = 100 kPa");
  // A strain rate instead of an inertial number.
  dem::JobSpec d = base_spec();
  d.triaxial.strain_rate = 0.5;
  const std::vector<std::string> rate = demctl::legend_labels({"job 1", "job 9"}, {a, d});
  EXPECT_EQ(rate[0], "job 1: I = 0.00017, d\u03b5\u2081/dt = -");
  EXPECT_EQ(rate[1], "job 9: I = -, d\u03b5\u2081/dt = 0.5 /s");
}

TEST(PlotLegend, NothingDiffersGivesTheNamesAndSeedsWhenOnlyTheyDiffer) {
  const dem::JobSpec a = base_spec();
  EXPECT_EQ(demctl::legend_labels({"job 5"}, {a}), (std::vector<std::string>{"job 5"}));
  EXPECT_EQ(demctl::legend_labels({"job 5", "job 6"}, {a, a}), (std::vector<std::string>{"job 5", "job 6"}));
  dem::JobSpec b = a;
  b.sample.seed = 2;
  EXPECT_EQ(demctl::legend_labels({"job 5", "job 6"}, {a, b}),
            (std::vector<std::string>{"job 5: seed = 1", "job 6: seed = 2"}));
  EXPECT_EQ(demctl::legend_labels({}, {}), std::vector<std::string>{});
  EXPECT_EQ(demctl::shared_conditions({}), "");
}

TEST(PlotLegend, RunFolderInputsReadBackAsTheSameSpec) {
  dem::JobSpec s = base_spec();
  s.sample.spheres_per_element = 2;
  s.sample.angularity = 0.7;
  s.sample.elements = 321;
  s.sample.seed = 99;
  s.material.contact_modulus = 12.5e6;
  s.material.friction_deg = 31.5;
  s.material.stiffness_ratio = 0.25;
  s.triaxial.inertial_number = 2.5e-3;
  s.triaxial.final_strain = 0.05;
  s.triaxial.cycles = {{0.01, 0.5}};
  s.bounds = dem::PorosityBounds{};
  s.bounds->n_min = 0.41;
  s.bounds->n_max = 0.48;
  s.bounds_given = true;
  const dem::JobSpec back = demctl::spec_from_inputs(dem::job_inputs_json(s));
  EXPECT_EQ(demctl::legend_labels({"a", "b"}, {s, back}), (std::vector<std::string>{"a", "b"}));
  EXPECT_DOUBLE_EQ(back.sigma3, s.sigma3);
  EXPECT_EQ(back.sample.seed, 99u);
}

// --- the figure ----------------------------------------------------------------------------------

demctl::PlotCurve curve(const std::string& name, double sigma3, std::vector<double> eps1, std::vector<double> q,
                        std::vector<double> eps_v) {
  demctl::PlotCurve c;
  c.name = name;
  c.spec = base_spec();
  c.spec.sigma3 = sigma3;
  c.eps1 = std::move(eps1);
  c.q_pa = std::move(q);
  c.eps_v = std::move(eps_v);
  return c;
}

TEST(PlotSvg, TwoPanelsOneSeriesPerJobLegendAxesAndCoordinates) {
  std::vector<demctl::PlotCurve> curves = {
      curve("job 1", 100e3, {0, 0.025, 0.05, 0.075, 0.1}, {0, 40e3, 50e3, 80e3, 100e3}, {-0.01, 0, 0.01, 0.02, 0.03}),
      curve("job 2", 200e3, {0, 0.05, 0.1}, {0, 30e3, 60e3}, {0, 0.005, 0.01})};
  curves[1].note = "running, 3 samples so far";
  const std::string s = demctl::plot_svg(curves, 1100, 450);
  EXPECT_EQ(count(s, "class=\"panel\""), 2u);
  const auto lines = polylines(s);
  ASSERT_EQ(lines.size(), 4u) << s;
  // Panel 1 (q): series 0 then 1; panel 2 (eps_v): the same; one point per sample.
  EXPECT_EQ(lines[0].series, 0);
  EXPECT_EQ(lines[1].series, 1);
  EXPECT_EQ(lines[2].series, 0);
  EXPECT_EQ(lines[3].series, 1);
  EXPECT_EQ(lines[0].second.size(), 5u);
  EXPECT_EQ(lines[1].second.size(), 3u);
  EXPECT_EQ(lines[2].second.size(), 5u);
  EXPECT_EQ(lines[3].second.size(), 3u);
  // Axes from nice_axis: eps1 0..10 %, q 0..100 kPa, eps_v -1..3 %. Plot areas (1100 x 450, two
  // panels of 550): x 70..530 and 620..1080, y 395 (bottom) .. 40 (top). The third sample of job 1
  // (eps1 5 %, q 50 kPa, eps_v 1 %) is at the middle of each area.
  EXPECT_NEAR(lines[0].second[2].first, 300.0, 0.01);
  EXPECT_NEAR(lines[0].second[2].second, 217.5, 0.01);
  EXPECT_NEAR(lines[2].second[2].first, 850.0, 0.01);
  EXPECT_NEAR(lines[2].second[2].second, 217.5, 0.01);
  // The first sample (0, 0, eps_v -1 %) at the lower left corners.
  EXPECT_NEAR(lines[0].second[0].first, 70.0, 0.01);
  EXPECT_NEAR(lines[0].second[0].second, 395.0, 0.01);
  EXPECT_NEAR(lines[2].second[0].second, 395.0, 0.01);
  // The legend (in the q panel, one entry per job) says what differs, and that job 2 is running.
  EXPECT_EQ(count(s, "class=\"legend\""), 2u);
  EXPECT_NE(s.find(">job 1: " + kSigma3 + " = 100 kPa</text>"), std::string::npos) << s;
  EXPECT_NE(s.find(">job 2: " + kSigma3 + " = 200 kPa (running, 3 samples so far)</text>"), std::string::npos) << s;
  for (const std::string label : {"axial strain \u03b5\u2081 [%]", "q [kPa]", "\u03b5v [%] (dilation positive)",
                                  "deviator q (RD = 47 %, model 3R)", "volumetric strain (RD = 47 %, model 3R)"})
    EXPECT_NE(s.find(">" + label + "<"), std::string::npos) << label;
  // The same colour for a job in both panels.
  EXPECT_EQ(lines[0].stroke, lines[2].stroke);
  EXPECT_EQ(lines[1].stroke, lines[3].stroke);
  EXPECT_NE(lines[0].stroke, lines[1].stroke);
}

TEST(PlotSvg, PngHasTheSignatureAndTheRequestedSize) {
  const auto rsvg = demctl::svg::find_program("rsvg-convert");
  if (!rsvg) GTEST_SKIP() << "rsvg-convert not installed (Debian librsvg2-bin)";
  std::string tmpl = (fs::temp_directory_path() / "test_plot.XXXXXX").string();
  ASSERT_NE(::mkdtemp(tmpl.data()), nullptr);
  const fs::path dir = tmpl;
  const std::string svg =
      demctl::plot_svg({curve("job 1", 100e3, {0, 0.01, 0.02}, {0, 10e3, 15e3}, {0, -0.001, 0.002})}, 640, 300);
  demctl::write_plot(dir / "f.png", svg, true, 640, 300, false, *rsvg);
  const auto size = png_size(dir / "f.png");
  ASSERT_TRUE(size.has_value()) << "not a PNG";
  EXPECT_EQ(size->first, 640u);
  EXPECT_EQ(size->second, 300u);
  // Not over an existing file without force; with it, replaced.
  EXPECT_THROW(demctl::write_plot(dir / "f.png", svg, true, 800, 400, false, *rsvg), demctl::UsageError);
  EXPECT_EQ(png_size(dir / "f.png")->first, 640u);
  demctl::write_plot(dir / "f.png", svg, true, 800, 400, true, *rsvg);
  EXPECT_EQ(png_size(dir / "f.png")->first, 800u);
  // Only the figure is left (the temporary SVG and PNG are gone).
  EXPECT_EQ(std::distance(fs::directory_iterator(dir), fs::directory_iterator()), 1);
  // A failing rsvg-convert: its message, no file.
  EXPECT_THROW(demctl::svg::svg_to_png("not svg", dir / "g.png", 100, 100, *rsvg), std::runtime_error);
  EXPECT_FALSE(fs::exists(dir / "g.png") && fs::file_size(dir / "g.png") > 0);
  fs::remove_all(dir);
}

TEST(PlotSvg, ATinyOvershootAddsNoAxisStep) {
  // q = -8.9 Pa at eps1 = 0 (a servo's first sample) on a 0..4 kPa curve: the axis still starts at 0.
  const demctl::svg::Axis q = demctl::svg::nice_axis(-0.0089, 4.02);
  EXPECT_DOUBLE_EQ(q.lo, 0.0);
  EXPECT_DOUBLE_EQ(q.hi, 4.0);  // the same at the top
  // A real overshoot (5 % of a step) still does.
  EXPECT_DOUBLE_EQ(demctl::svg::nice_axis(-0.05, 4.02).lo, -1.0);
  EXPECT_DOUBLE_EQ(demctl::svg::nice_axis(0, 4.05).hi, 5.0);
}

TEST(PlotSvg, OutExtensionDecidesTheFormat) {
  EXPECT_FALSE(demctl::plot_out_is_png("a/b.svg"));
  EXPECT_TRUE(demctl::plot_out_is_png("b.PNG"));
  try {
    demctl::plot_out_is_png("fig.pdf");
    ADD_FAILURE() << "fig.pdf accepted";
  } catch (const demctl::UsageError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("--out = fig.pdf"), std::string::npos) << m;
    EXPECT_NE(m.find(".svg"), std::string::npos) << m;
    EXPECT_NE(m.find(".png"), std::string::npos) << m;
  }
}

// --- real processes ------------------------------------------------------------------------------

class PlotServiceTest : public ServiceTest {
 protected:
  /// demctl with extra environment (e.g. PATH), to its end.
  Result demctl_env(const std::vector<std::string>& args, const std::vector<std::string>& env) {
    std::vector<std::string> all = {"DEMCTL_SERVER=" + address_};
    all.insert(all.end(), env.begin(), env.end());
    Process p(cat({DEMCTL_PATH}, args), file("demctl.out"), file("demctl.err"), all);
    Result r;
    r.code = p.wait_or_kill(60s);
    r.out = p.out();
    r.err = p.err();
    return r;
  }
  json json_of(const std::vector<std::string>& args) {
    const Result r = demctl(args);
    if (r.code != 0) throw std::runtime_error(args.front() + " failed: " + r.err);
    try {
      return json::parse(r.out);
    } catch (const std::exception& e) {
      throw std::runtime_error(args.front() + " --format json is not JSON: " + r.out);
    }
  }
};

TEST_F(PlotServiceTest, TwoJobsAtTwoSigma3AsSvgAndPngAndTheErrors) {
  const auto t0 = test_support::Clock::now();
  start_server();
  start_workers(1);
  const Result sweep = demctl(cat(cat({"sweep", "triaxial"}, kSmall), {"--rd", "50", "--sigma3", "20,30", "--name", "plot-grid"}));
  ASSERT_EQ(sweep.code, 0) << sweep.err;
  const std::vector<std::string> out = lines_of(sweep.out);
  ASSERT_EQ(out.size(), 3u) << sweep.out;
  const std::string a = out[0], b = out[1];
  const auto done = [](const json& j) { return j.at("state") == "succeeded" || j.at("state") == "failed"; };
  const json ja = wait_job(std::stol(a), done, 120s), jb = wait_job(std::stol(b), done, 120s);
  ASSERT_EQ(ja.at("state"), "succeeded") << ja.dump();
  ASSERT_EQ(jb.at("state"), "succeeded") << jb.dump();

  // SVG: two panels, a curve per job with one point per sample, legend on sigma3 only.
  const fs::path svg = root_ / "x.svg";
  const Result plotted = demctl({"plot", a, b, "--out", svg.string()});
  ASSERT_EQ(plotted.code, 0) << plotted.err;
  EXPECT_NE(plotted.out.find("wrote " + svg.string()), std::string::npos) << plotted.out;
  const std::string s = slurp(svg);
  const auto lines = polylines(s);
  ASSERT_EQ(lines.size(), 4u);
  EXPECT_EQ(lines[0].second.size(), ja.at("sample_count").get<std::size_t>());
  EXPECT_EQ(lines[1].second.size(), jb.at("sample_count").get<std::size_t>());
  EXPECT_EQ(lines[2].second.size(), ja.at("sample_count").get<std::size_t>());
  EXPECT_NE(s.find(">job " + a + ": " + kSigma3 + " = 20 kPa</text>"), std::string::npos) << s;
  EXPECT_NE(s.find(">job " + b + ": " + kSigma3 + " = 30 kPa</text>"), std::string::npos) << s;
  EXPECT_NE(s.find("(RD = 50 %, model 1R)"), std::string::npos);

  // PNG at the default and at a given size.
  const fs::path png = root_ / "x.png";
  const Result rendered = demctl({"plot", a, b, "--out", png.string()});
  ASSERT_EQ(rendered.code, 0) << rendered.err;
  auto size = png_size(png);
  ASSERT_TRUE(size) << "not a PNG";
  EXPECT_EQ(*size, std::make_pair(1100u, 450u));
  // An existing file is not replaced without --force (exit 2, file unchanged), with it it is.
  const std::string before = slurp(png);
  const Result again = demctl({"plot", a, "--out", png.string(), "--size", "800x300"});
  EXPECT_EQ(again.code, 2);
  EXPECT_NE(again.err.find("--out = " + png.string()), std::string::npos) << again.err;
  EXPECT_NE(again.err.find("--force"), std::string::npos) << again.err;
  EXPECT_EQ(slurp(png), before);
  const Result forced = demctl({"plot", a, "--out", png.string(), "--size", "800x300", "--force"});
  ASSERT_EQ(forced.code, 0) << forced.err;
  EXPECT_EQ(*png_size(png), std::make_pair(800u, 300u));

  // Errors: unknown id (4), bad extension (2), a porosity-bounds job (2), no --out (2), a bad --size.
  const Result unknown = demctl({"plot", a, "999", "--out", (root_ / "u.svg").string()});
  EXPECT_EQ(unknown.code, 4) << unknown.err;
  EXPECT_NE(unknown.err.find("999"), std::string::npos) << unknown.err;
  EXPECT_FALSE(fs::exists(root_ / "u.svg"));
  const Result ext = demctl({"plot", a, "--out", (root_ / "x.pdf").string()});
  EXPECT_EQ(ext.code, 2);
  EXPECT_EQ(ext.err, "demctl: --out = " + (root_ / "x.pdf").string() +
                         ": allowed a file name ending in .svg or .png (the extension decides the format)\n");
  const json bounds_jobs = jobs({"--kind", "porosity-bounds"});
  ASSERT_EQ(bounds_jobs.size(), 1u);
  const std::string bounds_id = std::to_string(bounds_jobs[0].at("id").get<long>());
  const Result kind = demctl({"plot", bounds_id, "--out", (root_ / "k.svg").string()});
  EXPECT_EQ(kind.code, 2) << kind.err;
  EXPECT_NE(kind.err.find("job " + bounds_id + " is a porosity-bounds job"), std::string::npos) << kind.err;
  EXPECT_EQ(demctl({"plot", a}).code, 2);
  EXPECT_EQ(demctl({"plot", a, "--out", (root_ / "s.svg").string(), "--size", "10x10"}).code, 2);
  EXPECT_EQ(demctl({"plot", "--out", (root_ / "s.svg").string()}).code, 2);

  // PNG without rsvg-convert: exit 2 naming --out and saying SVG works without it.
  const Result no_rsvg = demctl_env({"plot", a, "--out", (root_ / "n.png").string()}, {"PATH=/nonexistent"});
  EXPECT_EQ(no_rsvg.code, 2);
  EXPECT_NE(no_rsvg.err.find("--out = " + (root_ / "n.png").string()), std::string::npos) << no_rsvg.err;
  EXPECT_NE(no_rsvg.err.find("rsvg-convert"), std::string::npos) << no_rsvg.err;
  EXPECT_NE(no_rsvg.err.find(".svg works without it"), std::string::npos) << no_rsvg.err;

  // A running job: the samples so far, said so in the legend and on stderr; a queued one: an error.
  const long running = submit(cat({"triaxial"}, kLong));
  wait_job(running, [](const json& j) { return j.at("state") == "running" && j.at("sample_count").get<long>() >= 3; },
           120s);
  const Result live = demctl({"plot", std::to_string(running), a, "--out", (root_ / "live.svg").string()});
  ASSERT_EQ(live.code, 0) << live.err;
  EXPECT_NE(live.err.find("job " + std::to_string(running) + " is running: plotting its"), std::string::npos) << live.err;
  EXPECT_NE(slurp(root_ / "live.svg").find("samples so far)</text>"), std::string::npos);
  const long queued = submit(cat({"triaxial"}, kLong));  // behind the running job on the one worker
  const Result waiting = demctl({"plot", std::to_string(queued), "--out", (root_ / "q.svg").string()});
  EXPECT_EQ(waiting.code, 1);
  EXPECT_NE(waiting.err.find("job " + std::to_string(queued) + " is queued"), std::string::npos) << waiting.err;
  EXPECT_EQ(demctl({"cancel", std::to_string(queued)}).code, 0);
  EXPECT_EQ(demctl({"cancel", std::to_string(running)}).code, 0);
  std::printf("[ timing ] two jobs, plots and errors: %.1f s\n",
              std::chrono::duration<double>(test_support::Clock::now() - t0).count());
}

TEST_F(PlotServiceTest, RunFoldersNeedNoServer) {
  address_ = "127.0.0.1:" + std::to_string(closed_port());
  const fs::path run = root_ / "run-a";
  const Result r = demctl({"run", "triaxial", "--model", "1R", "--ang", "0", "--elements", "100", "--ec", "10", "--phi",
                           "30", "--growth-rate", "1e-3", "--rd", "50", "--sigma3", "20", "--n-min", "0.42", "--n-max",
                           "0.47", "--final-strain", "0.5", "--inertial-number", "5e-3", "--threads", "1", "--out",
                           run.string()},
                          300s);
  ASSERT_EQ(r.code, 0) << r.err;
  std::size_t samples = 0;
  {
    std::ifstream in(run / "samples.csv");
    std::string line;
    while (std::getline(in, line)) ++samples;
    --samples;  // the header
  }
  const fs::path svg = root_ / "run.svg";
  const Result plotted = demctl({"plot", run.string() + "/", "--out", svg.string()});
  ASSERT_EQ(plotted.code, 0) << plotted.err;
  const std::string s = slurp(svg);
  const auto lines = polylines(s);
  ASSERT_EQ(lines.size(), 2u);
  EXPECT_EQ(lines[0].second.size(), samples);
  EXPECT_NE(s.find(">" + run.string() + "</text>"), std::string::npos) << "one curve: its name alone";
  EXPECT_NE(s.find("(" + kSigma3 + " = 20 kPa, RD = 50 %, model 1R)"), std::string::npos);
  // The same folder twice: still nothing differs.
  ASSERT_EQ(demctl({"plot", run.string(), run.string(), "--out", (root_ / "twice.png").string()}).code, 0);
  EXPECT_TRUE(png_size(root_ / "twice.png"));

  // A folder without samples.csv, a missing one, a job id with no server.
  fs::create_directories(root_ / "empty");
  const Result empty = demctl({"plot", (root_ / "empty").string(), "--out", (root_ / "e.svg").string()});
  EXPECT_EQ(empty.code, 2);
  EXPECT_NE(empty.err.find((root_ / "empty").string() + ": no result.json in it"), std::string::npos) << empty.err;
  EXPECT_EQ(demctl({"plot", (root_ / "nope").string(), "--out", (root_ / "e.svg").string()}).code, 2);
  const Result unreachable = demctl({"plot", run.string(), "5", "--out", (root_ / "e.svg").string()});
  EXPECT_EQ(unreachable.code, 3) << unreachable.err;
  EXPECT_FALSE(fs::exists(root_ / "e.svg"));
}

TEST_F(PlotServiceTest, SweepListAndEveryListingCommandAsJson) {
  start_server();
  // Nothing yet: empty arrays.
  for (const std::vector<std::string>& cmd : {std::vector<std::string>{"sweep", "list"}, {"jobs"}, {"experiment", "list"},
                                             {"campaign", "list"}}) {
    const json j = json_of(cat(cmd, {"--format", "json"}));
    EXPECT_TRUE(j.is_array() && j.empty()) << cmd.front() << ": " << j.dump();
  }
  EXPECT_EQ(demctl({"sweep", "list"}).out, "NAME  JOBS  CREATED (UTC)\n");
  // A sweep (jobs queued, no worker: nothing runs), an experiment, a campaign.
  ASSERT_EQ(demctl(cat(cat({"sweep", "triaxial"}, kSmall), {"--rd", "50", "--sigma3", "20,30,40", "--name", "s-1"})).code, 0);
  ASSERT_EQ(demctl(cat(cat({"sweep", "triaxial"}, kSmall), {"--rd", "60", "--sigma3", "20", "--name", "s-2"})).code, 0);
  const json sweeps = json_of({"sweep", "list", "--format", "json"});
  ASSERT_EQ(sweeps.size(), 2u) << sweeps.dump();
  EXPECT_EQ(sweeps[0].at("name"), "s-1");
  EXPECT_EQ(sweeps[0].at("jobs"), 3);
  EXPECT_EQ(sweeps[1].at("name"), "s-2");
  EXPECT_EQ(sweeps[1].at("jobs"), 1);
  EXPECT_GT(sweeps[0].at("create_time_ms").get<long>(), 1'600'000'000'000L);
  const Result table = demctl({"sweep", "list"});
  ASSERT_EQ(table.code, 0);
  EXPECT_EQ(lines_of(table.out).size(), 3u) << table.out;
  EXPECT_EQ(table.out.rfind("NAME  JOBS  CREATED (UTC)\ns-1   3     ", 0), 0u) << table.out;
  EXPECT_EQ(demctl({"sweep", "list", "--format", "yaml"}).code, 2);

  {
    std::ofstream csv(root_ / "exp.csv");
    csv << "eps1,q,eps_v\n";
    for (int i = 0; i <= 60; ++i) {
      const double e = 0.05 * i;  // percent
      csv << e << "," << 60.0 * e / (0.4 + e) << "," << -0.3 * e + 0.1 * e * e << "\n";
    }
  }
  const json imported = json_of({"experiment", "import", (root_ / "exp.csv").string(), "--sigma3", "20", "--rd", "50",
                                  "--name", "exp-1", "--format", "json"});
  EXPECT_EQ(imported.at("name"), "exp-1");
  EXPECT_TRUE(imported.contains("macro")) << imported.dump();
  EXPECT_EQ(demctl({"experiment", "import", (root_ / "exp.csv").string(), "--sigma3", "20", "--rd", "50", "--name",
                    "exp-2", "--format", "table"})
                .code,
            2);
  const Result started = demctl(cat({"calibrate", "--experiment", "exp-1", "--budget", "2", "--candidates", "1"},
                                    {"--elements", "100", "--growth-rate", "1e-3"}));
  ASSERT_EQ(started.code, 0) << started.err;
  const std::string campaign = lines_of(started.out).back();
  const std::string job = std::to_string(jobs()[0].at("id").get<long>());

  const std::vector<std::vector<std::string>> listings = {
      {"jobs"},           {"show", job},        {"sweep", "list"},        {"sweep", "show", "s-1"},
      {"experiment", "list"}, {"experiment", "show", "exp-1"}, {"campaign", "list"}, {"campaign", "show", campaign}};
  for (const auto& cmd : listings) {
    SCOPED_TRACE(cmd.front() + (cmd.size() > 1 ? " " + cmd[1] : ""));
    const json j = json_of(cat(cmd, {"--format", "json"}));
    EXPECT_TRUE(j.is_array() ? !j.empty() : j.is_object()) << j.dump();
    // The same key style everywhere: snake case, units as suffixes (_kPa, _MPa, _ms), no spaces, dashes or dots.
    std::function<void(const json&)> keys = [&](const json& v) {
      if (v.is_object())
        for (const auto& [k, x] : v.items()) {
          EXPECT_EQ(k.find_first_of(" -."), std::string::npos) << k;
          keys(x);
        }
      if (v.is_array())
        for (const json& x : v) keys(x);
    };
    keys(j);
  }
  EXPECT_EQ(json_of({"sweep", "show", "s-1", "--format", "json"}).size(), 3u);
  EXPECT_EQ(demctl({"campaign", "cancel", campaign}).code, 0);
}

}  // namespace
