// dem-worker's in-process pieces: flag validation, backoff, the event -> wire conversion and the
// Complete request. No server (test_worker_service runs the worker against an in-process fake one).
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "backoff.hpp"
#include "convert.hpp"
#include "job_runner.hpp"
#include "worker_options.hpp"

namespace {

using dem::worker::OptionsResult;
using dem::worker::parse_worker_options;

OptionsResult parse(std::vector<std::string> args, const char* env = nullptr) {
  args.insert(args.begin(), "dem-worker");
  std::vector<const char*> argv;
  for (const std::string& a : args) argv.push_back(a.c_str());
  return parse_worker_options(static_cast<int>(argv.size()), argv.data(), env);
}

TEST(WorkerOptions, Defaults) {
  const OptionsResult r = parse({});
  ASSERT_TRUE(r.options) << r.err_text;
  EXPECT_EQ(r.options->server, "127.0.0.1:50051");
  EXPECT_EQ(r.options->threads, dem::worker::default_threads());
  EXPECT_EQ(r.options->name, dem::worker::default_worker_name());
  EXPECT_NE(r.options->name.find(':'), std::string::npos);
  EXPECT_EQ(r.options->lease_wait_ms, 10000);
  EXPECT_EQ(r.options->max_jobs, 0);
}

TEST(WorkerOptions, EnvironmentGivesTheServerAndTheFlagWins) {
  EXPECT_EQ(parse({}, "dem.example.org:7000").options->server, "dem.example.org:7000");
  EXPECT_EQ(parse({}, "").options->server, "127.0.0.1:50051");
  EXPECT_EQ(parse({"--server", "10.0.0.2:50052"}, "dem.example.org:7000").options->server, "10.0.0.2:50052");
}

TEST(WorkerOptions, AllFlags) {
  const OptionsResult r = parse({"--server", "[::1]:6000", "--threads", "8", "--name", "node7", "--lease-wait-ms",
                                 "30000", "--max-jobs", "3"});
  ASSERT_TRUE(r.options) << r.err_text;
  EXPECT_EQ(r.options->server, "[::1]:6000");
  EXPECT_EQ(r.options->threads, 8);
  EXPECT_EQ(r.options->name, "node7");
  EXPECT_EQ(r.options->lease_wait_ms, 30000);
  EXPECT_EQ(r.options->max_jobs, 3);
  EXPECT_TRUE(parse({"--server", "unix:/tmp/dem.sock"}).options);
  EXPECT_TRUE(parse({"--server", "dns:///dem:50051"}).options);
  EXPECT_TRUE(parse({"--lease-wait-ms", "0"}).options);
}

struct Bad {
  std::vector<std::string> args;
  std::string flag, value;
};

TEST(WorkerOptions, BadValuesGiveOneLineNamingFlagValueAndRange) {
  const std::vector<Bad> cases = {
      {{"--threads", "0"}, "--threads", "'0'"},          {{"--threads", "1025"}, "--threads", "'1025'"},
      {{"--threads", "two"}, "--threads", "'two'"},      {{"--threads", "2.5"}, "--threads", "'2.5'"},
      {{"--lease-wait-ms", "-1"}, "--lease-wait-ms", "'-1'"},
      {{"--lease-wait-ms", "30001"}, "--lease-wait-ms", "'30001'"},
      {{"--max-jobs", "-2"}, "--max-jobs", "'-2'"},      {{"--server", "localhost"}, "--server", "'localhost'"},
      {{"--server", "host:0"}, "--server", "'host:0'"},  {{"--server", "host:99999"}, "--server", "'host:99999'"},
      {{"--server", ":50051"}, "--server", "':50051'"},  {{"--server", ""}, "--server", "''"},
      {{"--name", ""}, "--name", "''"},                  {{"--bogus", "1"}, "--bogus", ""},
      {{"--threads"}, "--threads", ""},                  {{"stray"}, "stray", ""},
  };
  for (const Bad& c : cases) {
    const OptionsResult r = parse(c.args);
    std::string line;
    for (const auto& a : c.args) line += a + " ";
    EXPECT_FALSE(r.options) << line;
    EXPECT_EQ(r.exit_code, 2) << line;
    ASSERT_FALSE(r.err_text.empty()) << line;
    EXPECT_EQ(r.err_text.rfind("dem-worker: ", 0), 0u) << r.err_text;
    EXPECT_EQ(r.err_text.find('\n'), r.err_text.size() - 1) << r.err_text;  // one line
    EXPECT_NE(r.err_text.find(c.flag), std::string::npos) << r.err_text;
    if (!c.value.empty()) {
      EXPECT_NE(r.err_text.find(c.value), std::string::npos) << r.err_text;
    }
    EXPECT_NE(r.err_text.find("allowed"), std::string::npos) << r.err_text;
  }
}

TEST(WorkerOptions, HelpAndVersion) {
  const OptionsResult help = parse({"--help"});
  EXPECT_FALSE(help.options);
  EXPECT_EQ(help.exit_code, 0);
  for (const char* flag : {"--server", "--threads", "--name", "--lease-wait-ms", "--max-jobs"}) {
    EXPECT_NE(help.out_text.find(flag), std::string::npos) << flag;
  }
  const OptionsResult version = parse({"--version"});
  EXPECT_EQ(version.exit_code, 0);
  EXPECT_NE(version.out_text.find(DEM_VERSION), std::string::npos);
}

TEST(Backoff, DoublesWithJitterUpToTheCapAndResets) {
  using ms = std::chrono::milliseconds;
  dem::worker::Backoff b(ms(100), ms(5000), 42);
  long base = 100;
  for (int i = 0; i < 12; ++i) {
    const long d = static_cast<long>(b.next().count());
    EXPECT_GE(d, base / 2) << i;
    EXPECT_LE(d, base) << i;
    base = std::min(5000L, base * 2);
  }
  EXPECT_EQ(b.base(), ms(5000));
  b.reset();
  EXPECT_LE(b.next(), ms(100));
}

TEST(WireEvents, NumbersSamplesFromOneAndKeepsTheStage) {
  std::vector<dem::v1::Sample> samples;
  std::vector<dem::v1::Progress> progress;
  int checks = 0;
  dem::worker::WireEvents w([&](dem::v1::Sample s) { samples.push_back(std::move(s)); },
                            [&](dem::v1::Progress p) { progress.push_back(std::move(p)); }, [&] { ++checks; });
  const dem::JobEvents e = w.events();
  e.on_stage("4/4 triaxial");
  dem::Progress p;
  p.phase = "compress";
  p.porosity = 0.41;
  e.on_progress(p);
  dem::TriaxialSample s;
  s.q = 1.0 / 3.0;  // not representable in decimal: must arrive exact
  s.eps1 = 1e-300;
  s.porosity = 0.4;
  s.step = 77;
  e.on_sample(s);
  e.on_sample(s);
  e.on_shear(s, 0.25);
  EXPECT_EQ(checks, 5);
  ASSERT_EQ(samples.size(), 2u);
  EXPECT_EQ(samples[0].seq(), 1);
  EXPECT_EQ(samples[1].seq(), 2);
  EXPECT_EQ(samples[0].q_pa(), 1.0 / 3.0);
  EXPECT_EQ(samples[0].eps1(), 1e-300);
  EXPECT_EQ(w.samples(), 2);
  ASSERT_EQ(progress.size(), 3u);
  EXPECT_EQ(progress[0].stage(), "4/4 triaxial");
  EXPECT_EQ(progress[1].stage(), "4/4 triaxial");
  EXPECT_EQ(progress[1].phase(), "compress");
  EXPECT_EQ(progress[1].porosity(), 0.41);
  EXPECT_EQ(progress[2].phase(), "shear");
  EXPECT_EQ(progress[2].fraction(), 0.25);
  EXPECT_EQ(progress[2].q_pa(), 1.0 / 3.0);
  EXPECT_EQ(progress[2].eps1(), 1e-300);
  EXPECT_EQ(progress[2].mean_stress_pa(), 0.0);  // p of the state (unset here)
  EXPECT_EQ(progress[2].porosity(), 0.4);
  EXPECT_EQ(progress[2].step(), 77);
}

TEST(WireEvents, ACheckThatThrowsStopsBeforeTheSampleIsSent) {
  int sent = 0;
  dem::worker::WireEvents w([&](dem::v1::Sample) { ++sent; }, [](dem::v1::Progress) {},
                            [] { throw dem::JobCancelled("cancelled"); });
  const dem::JobEvents e = w.events();
  EXPECT_THROW(e.on_sample(dem::TriaxialSample{}), dem::JobCancelled);
  EXPECT_THROW(e.on_progress(dem::Progress{}), dem::JobCancelled);
  EXPECT_EQ(sent, 0);
}

TEST(CompleteRequest, CarriesBoundsMacroPorosityAndRd) {
  dem::JobSpec spec;
  spec.kind = dem::JobKind::Triaxial;
  spec.rd = 0.5;
  spec.sigma3 = 100e3;
  dem::JobOutcome out;
  out.bounds.n_min = 0.35;
  out.bounds.n_max = 0.45;
  out.bounds_known = true;
  out.isotropic.emplace();
  out.isotropic->porosity = 0.40;
  out.triaxial.emplace();
  out.triaxial->macro.E0 = 123e6;
  out.triaxial->macro.phi_peak_deg = 33.5;
  dem::TriaxialSample last;
  last.rotation = 0.0625;
  last.rotation_path = 0.375;
  out.triaxial->samples = {dem::TriaxialSample{}, last};
  const dem::v1::CompleteRequest req = dem::worker::make_complete_request("L1", 7, spec, out);
  EXPECT_EQ(req.lease_id(), "L1");
  EXPECT_EQ(req.job_id(), 7);
  EXPECT_EQ(req.bounds().n_min(), 0.35);
  EXPECT_EQ(req.bounds().n_max(), 0.45);
  EXPECT_EQ(req.macro().e0_pa(), 123e6);
  EXPECT_EQ(req.macro().phi_peak_deg(), 33.5);
  EXPECT_EQ(req.macro().mean_rotation_rad(), 0.0625);
  EXPECT_EQ(req.macro().mean_rotation_path_rad(), 0.375);
  EXPECT_EQ(req.porosity(), 0.40);
  EXPECT_EQ(req.rd_reached(), *out.rd());
  ASSERT_FALSE(req.result_json().empty());
  EXPECT_EQ(req.result_json().back(), '\n');
  EXPECT_NE(req.result_json().find("dem-worker"), std::string::npos);
  EXPECT_NE(req.result_json().find("job 7"), std::string::npos);
}

}  // namespace
