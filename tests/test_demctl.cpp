// demctl as a user runs it: the real binary (DEMCTL_PATH, set by the build) as a subprocess with a time
// limit, in a fresh temporary folder that is removed afterwards.
//
// Bad input: every rejected flag exits non-zero, prints exactly one line on stderr naming the flag, the
// value and the allowed range, and writes nothing (neither --out nor anything in the working folder).
#include <gtest/gtest.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <optional>
#include <sstream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "process_support.hpp"
#include "progress.hpp"
#include "dem/job_report.hpp"
#include "dem/simd_target.hpp"
#include "file_write.hpp"

namespace fs = std::filesystem;

namespace {

struct RunResult {
  int exit_code = -1;  // exit status, or -1 when killed / not exited
  bool timed_out = false;
  std::string out, err;
};

/// Runs demctl with `args` in folder `cwd`, killing it after `timeout_s` seconds. Its output goes to
/// files beside `cwd` (not in it: the tests check that `cwd` stays empty).
RunResult run_demctl(const std::vector<std::string>& args, const fs::path& cwd, double timeout_s = 60.0,
                     const std::vector<std::string>& env = {}) {
  const fs::path out = cwd.parent_path() / ".demctl.out", err = cwd.parent_path() / ".demctl.err";
  fs::remove(out);
  fs::remove(err);
  std::vector<std::string> argv = {DEMCTL_PATH};
  argv.insert(argv.end(), args.begin(), args.end());
  test_support::Process p(argv, out, err, env, cwd);
  RunResult r;
  const std::optional<int> code = p.wait_for(std::chrono::duration<double>(timeout_s));
  r.timed_out = !code.has_value();
  if (code) r.exit_code = *code;
  p.kill_and_reap();
  r.out = p.out();
  r.err = p.err();
  return r;
}

/// A fresh temporary folder, removed with everything in it.
class DemctlTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string tmpl = (fs::temp_directory_path() / "test_demctl.XXXXXX").string();
    ASSERT_NE(::mkdtemp(tmpl.data()), nullptr);
    root_ = tmpl;
    work_ = root_ / "work";
    fs::create_directory(work_);
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(root_, ec);
  }
  fs::path root_, work_;
};

bool empty_dir(const fs::path& p) {
  return fs::is_directory(p) && fs::directory_iterator(p) == fs::directory_iterator();
}

int lines(const std::string& s) {
  int n = 0;
  for (char c : s) n += c == '\n';
  return n;
}

struct BadCase {
  const char* name;
  std::vector<std::string> args;  // without --out
  std::string flag;               // must appear in the message
  std::string value;              // must appear in the message ("" when no value, e.g. a missing flag)
  bool add_out = true;
};

// Readable case names in CTest and failure messages.
void PrintTo(const BadCase& c, std::ostream* os) { *os << c.name; }

class DemctlBadFlag : public DemctlTest, public ::testing::WithParamInterface<BadCase> {};

const std::vector<std::string> PB = {"run", "porosity-bounds"};
const std::vector<std::string> SA = {"run", "sample", "--rd", "50", "--sigma3", "100"};
const std::vector<std::string> TX = {"run", "triaxial", "--rd", "50", "--sigma3", "100"};

std::vector<std::string> cat(std::vector<std::string> a, const std::vector<std::string>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

}  // namespace

TEST_P(DemctlBadFlag, ExitsNonZeroWithOneLineAndWritesNothing) {
  const BadCase& c = GetParam();
  const fs::path out = root_ / "out";
  std::vector<std::string> args = c.args;
  if (c.add_out) args = cat(args, {"--out", out.string()});
  const RunResult r = run_demctl(args, work_);
  ASSERT_FALSE(r.timed_out);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.exit_code, -1) << "killed by a signal";
  EXPECT_EQ(lines(r.err), 1) << r.err;
  EXPECT_EQ(r.err.back(), '\n') << r.err;
  EXPECT_EQ(r.err.rfind("demctl: ", 0), 0u) << r.err;
  EXPECT_NE(r.err.find(c.flag), std::string::npos) << "flag " << c.flag << " not named: " << r.err;
  if (!c.value.empty()) {
    EXPECT_NE(r.err.find(" = " + c.value), std::string::npos) << r.err;
  }
  EXPECT_NE(r.err.find("allowed"), std::string::npos) << "no allowed range: " << r.err;
  EXPECT_TRUE(r.out.empty()) << r.out;
  EXPECT_FALSE(fs::exists(out)) << "--out was created on bad input";
  EXPECT_TRUE(empty_dir(work_)) << "something was written in the working folder";
}

INSTANTIATE_TEST_SUITE_P(
    Cases, DemctlBadFlag,
    ::testing::Values(
        BadCase{"ModelUnknown", cat(PB, {"--model", "5R"}), "--model", "5R"},
        BadCase{"ModelText", cat(PB, {"--model", "sphere"}), "--model", "sphere"},
        BadCase{"AngNegative", cat(PB, {"--ang", "-0.5"}), "--ang", "-0.5"},
        BadCase{"AngNegativeEquals", cat(PB, {"--ang=-0.5"}), "--ang", "-0.5"},
        BadCase{"AngNotANumber", cat(PB, {"--ang", "sharp"}), "--ang", "sharp"},
        BadCase{"AngCrossable3R", cat(PB, {"--model", "3R", "--ang", "1.8"}), "--ang", "1.8"},
        BadCase{"AngCrossable2R", cat(PB, {"--model", "2R", "--ang", "2.5"}), "--ang", "2.5"},
        BadCase{"AngCrossable3RWideGrading", cat(PB, {"--ang", "1.3", "--rmax-rmin", "4"}), "--ang", "1.3"},
        BadCase{"EcZero", cat(PB, {"--ec", "0"}), "--ec", "0"},
        BadCase{"EcNotANumber", cat(PB, {"--ec", "abc"}), "--ec", "abc"},
        BadCase{"EcInfinite", cat(PB, {"--ec", "inf"}), "--ec", "inf"},
        BadCase{"AlphaNegative", cat(PB, {"--alpha=-0.1"}), "--alpha", "-0.1"},
        BadCase{"Phi90", cat(PB, {"--phi", "90"}), "--phi", "90"},
        BadCase{"PhiNegative", cat(PB, {"--phi", "-5"}), "--phi", "-5"},
        BadCase{"DensityZero", cat(PB, {"--density", "0"}), "--density", "0"},
        BadCase{"DampingOne", cat(PB, {"--damping", "1"}), "--damping", "1"},
        BadCase{"ElementsZero", cat(PB, {"--elements", "0"}), "--elements", "0"},
        BadCase{"ElementsFraction", cat(PB, {"--elements", "1.5"}), "--elements", "1.5"},
        BadCase{"RmaxRminBelowOne", cat(PB, {"--rmax-rmin", "0.5"}), "--rmax-rmin", "0.5"},
        BadCase{"Sigma0Negative", cat(PB, {"--sigma0", "-1"}), "--sigma0", "-1"},
        BadCase{"GrowthRateZero", cat(PB, {"--growth-rate", "0"}), "--growth-rate", "0"},
        BadCase{"GrowthRateTooFast", cat(PB, {"--growth-rate", "0.02"}), "--growth-rate", "0.02"},
        BadCase{"RdTwice", {"run", "sample", "--rd", "50", "--rd", "60", "--sigma3", "100"}, "--rd", ""},
        BadCase{"SeedNegative", cat(PB, {"--seed", "-3"}), "--seed", "-3"},
        BadCase{"ThreadsZero", cat(PB, {"--threads", "0"}), "--threads", "0"},
        BadCase{"UnknownFlag", cat(PB, {"--foo", "3"}), "--foo", ""},
        BadCase{"SampleFlagOnBounds", cat(PB, {"--rd", "50"}), "--rd", ""},
        BadCase{"StrayArgument", cat(PB, {"extra"}), "extra", ""}, BadCase{"MissingOut", PB, "--out", "", false},
        BadCase{"MissingOutSample", SA, "--out", "", false},
        BadCase{"OutWithoutValue", cat(PB, {"--out"}), "--out", "", false},
        BadCase{"Rd120", {"run", "sample", "--rd", "120", "--sigma3", "100"}, "--rd", "120"},
        BadCase{"RdNegative", {"run", "sample", "--rd", "-5", "--sigma3", "100"}, "--rd", "-5"},
        BadCase{"RdMissing", {"run", "sample", "--sigma3", "100"}, "--rd", ""},
        BadCase{"RdAtUnknown", cat(SA, {"--rd-at", "foo"}), "--rd-at", "foo"},
        // calibrate checks its flags before it contacts a server (issue 21: replicates 1..10).
        BadCase{"CalibrateReplicatesZero", {"calibrate", "--experiment", "t", "--replicates", "0"}, "--replicates", "0", false},
        BadCase{"CalibrateReplicatesHundred", {"calibrate", "--experiment", "t", "--replicates", "100"}, "--replicates", "100", false},
        BadCase{"CalibratePassesZero", {"calibrate", "--experiment", "t", "--passes", "0"}, "--passes", "0", false},
        // Issue 21 part 2: the closing check's tolerance on psi, 0 < tol <= 10 deg.
        BadCase{"CalibrateTolPsiZero", {"calibrate", "--experiment", "t", "--tol-psi", "0"}, "--tol-psi", "0", false},
        BadCase{"CalibrateTolPsiEleven", {"calibrate", "--experiment", "t", "--tol-psi", "11"}, "--tol-psi", "11", false},
        BadCase{"RdAtUnknownTriaxial", cat(TX, {"--rd-at", "sigma0"}), "--rd-at", "sigma0"},
        BadCase{"RdAtOnBounds", cat(PB, {"--rd-at", "sigma3"}), "--rd-at", ""},
        BadCase{"Sigma3Negative", {"run", "sample", "--rd", "50", "--sigma3", "-200"}, "--sigma3", "-200"},
        BadCase{"Sigma3BelowSigma0", {"run", "sample", "--rd", "50", "--sigma3", "0.5"}, "--sigma3", "0.5"},
        BadCase{"Sigma3Missing", {"run", "sample", "--rd", "50"}, "--sigma3", ""},
        BadCase{"NMinWithoutNMax", cat(SA, {"--n-min", "0.4"}), "--n-min", "0.4"},
        BadCase{"NMaxBelowNMin", cat(SA, {"--n-min", "0.5", "--n-max", "0.4"}), "--n-max", "0.4"},
        BadCase{"NMaxOne", cat(SA, {"--n-min", "0.4", "--n-max", "1"}), "--n-max", "1"},
        BadCase{"FinalStrainZero", cat(TX, {"--final-strain", "0"}), "--final-strain", "0"},
        BadCase{"FinalStrainHuge", cat(TX, {"--final-strain", "95"}), "--final-strain", "95"},
        BadCase{"InertialNumberTooLarge", cat(TX, {"--inertial-number", "0.5"}), "--inertial-number", "0.5"},
        BadCase{"StrainRateAndInertialNumber", cat(TX, {"--strain-rate", "0.1", "--inertial-number", "1e-4"}),
                "--strain-rate", "0.1"},
        BadCase{"SampleIntervalAboveFinal", cat(TX, {"--final-strain", "5", "--sample-interval", "6"}),
                "--sample-interval", "6"},
        BadCase{"CyclesNotIncreasing", cat(TX, {"--cycles", "5,2"}), "--cycles", "5,2"},
        BadCase{"CyclesBeyondFinal", cat(TX, {"--final-strain", "5", "--cycles", "7"}), "--cycles", "7"},
        BadCase{"CyclesFractionOne", cat(TX, {"--cycles", "2:1"}), "--cycles", "2:1"},
        BadCase{"CyclesText", cat(TX, {"--cycles", "soon"}), "--cycles", "soon"},
        BadCase{"PackingMissing", {"run", "triaxial", "--sigma3", "100", "--packing", "/nonexistent/p.txt"},
                "--packing", "/nonexistent/p.txt"},
        BadCase{"PackingWithRd", {"run", "triaxial", "--rd", "50", "--sigma3", "100", "--packing", "/etc/hostname"},
                "--rd", "50"},
        BadCase{"TriaxialSigma3Missing", {"run", "triaxial", "--rd", "50"}, "--sigma3", ""},
        BadCase{"NoCommand", {}, "run", "", false}, BadCase{"RunWithoutJob", {"run"}, "porosity-bounds", "", false},
        BadCase{"UnknownJob", {"run", "shear", "--out", "x"}, "shear", "", false}),
    [](const ::testing::TestParamInfo<BadCase>& info) { return std::string(info.param.name); });

TEST_F(DemctlTest, OutIsAFileIsRejectedAndLeftAlone) {
  const fs::path file = root_ / "file";
  std::ofstream(file) << "keep";
  const RunResult r = run_demctl(cat(PB, {"--out", file.string()}), work_);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_EQ(lines(r.err), 1) << r.err;
  EXPECT_NE(r.err.find("--out = " + file.string()), std::string::npos) << r.err;
  std::ifstream in(file);
  std::string s;
  in >> s;
  EXPECT_EQ(s, "keep");
}

TEST_F(DemctlTest, ExistingOutFolderStaysEmptyOnBadInput) {
  const fs::path out = root_ / "out";
  fs::create_directory(out);
  const RunResult r = run_demctl({"run", "sample", "--rd", "120", "--sigma3", "100", "--out", out.string()}, work_);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_EQ(r.err, "demctl: --rd = 120: allowed 0..100 (%)\n");
  EXPECT_TRUE(empty_dir(out));
}

TEST_F(DemctlTest, ExistingResultIsNotReplacedWithoutForce) {
  const fs::path out = root_ / "out";
  fs::create_directory(out);
  std::ofstream(out / "result.json") << "{}";
  const RunResult r = run_demctl(cat(PB, {"--out", out.string()}), work_);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_EQ(lines(r.err), 1) << r.err;
  EXPECT_NE(r.err.find("--force"), std::string::npos) << r.err;
  EXPECT_EQ(std::distance(fs::directory_iterator(out), fs::directory_iterator()), 1);
}

TEST_F(DemctlTest, VersionPrintsTheProgramVersion) {
  const RunResult r = run_demctl({"--version"}, work_);
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_EQ(r.out, std::string("demctl ") + DEM_VERSION + "\n");
  EXPECT_TRUE(r.err.empty()) << r.err;
}

TEST_F(DemctlTest, HelpListsCommandsAndFlags) {
  const RunResult top = run_demctl({"--help"}, work_);
  EXPECT_EQ(top.exit_code, 0);
  EXPECT_NE(top.out.find("run"), std::string::npos) << top.out;
  const RunResult run = run_demctl({"run", "--help"}, work_);
  EXPECT_EQ(run.exit_code, 0);
  EXPECT_NE(run.out.find("porosity-bounds"), std::string::npos) << run.out;
  EXPECT_NE(run.out.find("sample"), std::string::npos) << run.out;
  const RunResult sample = run_demctl({"run", "sample", "--help"}, work_);
  EXPECT_EQ(sample.exit_code, 0);
  for (const char* flag : {"--rd", "--sigma3", "--n-min", "--model", "--ang", "--ec", "--alpha", "--phi", "--density",
                           "--elements", "--rmax-rmin", "--sigma0", "--seed", "--threads", "--growth-rate", "--out"}) {
    EXPECT_NE(sample.out.find(flag), std::string::npos) << flag << " missing from run sample --help";
  }
  EXPECT_TRUE(empty_dir(work_));
}

// In-process pieces of the client.

TEST(DemctlUnits, KeysCarryTheirUnits) {
  EXPECT_EQ(dem::unit_of_key("sigma0_kPa"), "kPa");
  EXPECT_EQ(dem::unit_of_key("contact_modulus_MPa"), "MPa");
  EXPECT_EQ(dem::unit_of_key("friction_deg"), "deg");
  EXPECT_EQ(dem::unit_of_key("rd_percent"), "%");
  EXPECT_EQ(dem::unit_of_key("rd"), "%");
  EXPECT_EQ(dem::unit_of_key("density_kg_per_m3"), "kg/m^3");
  EXPECT_EQ(dem::unit_of_key("wall_time_s"), "s");
  EXPECT_EQ(dem::unit_of_key("steps"), "count");
  EXPECT_EQ(dem::unit_of_key("porosity"), "1");
  nlohmann::json j = {{"n_min", 0.4}, {"path", {{{"mean_stress_kPa", 1.0}}}}, {"inputs", {{"seed", 1}}}};
  dem::add_units(j);
  EXPECT_EQ(j["units"]["n_min"], "1");
  EXPECT_EQ(j["units"]["path[].mean_stress_kPa"], "kPa");
  EXPECT_EQ(j["units"]["inputs.seed"], "integer");
}

TEST_F(DemctlTest, AtomicWriteLeavesOnlyTheFinalFile) {
  demctl::write_file_atomically(root_, "result.json", "{\"a\": 1}\n");
  demctl::write_file_atomically(root_, "result.json", "{\"a\": 2}\n");  // replaces
  std::ifstream in(root_ / "result.json");
  EXPECT_EQ(nlohmann::json::parse(in)["a"], 2);
  int files = 0;
  for (const auto& e : fs::directory_iterator(root_)) files += e.is_regular_file();
  EXPECT_EQ(files, 1) << "a temporary file was left behind";
  EXPECT_THROW(demctl::write_file_atomically(root_ / "missing", "result.json", "{}"), std::runtime_error);
}

TEST(DemctlProgress, LineShowsPhasePorosityStressAndEtaButNoneWhileStabilising) {
  dem::Progress p;
  p.phase = "refd-nmax";
  p.porosity = 0.51234;
  p.mean_stress = 980.0;
  p.fraction = 0.25;
  p.step = 1200;
  const std::string line = demctl::ProgressLine::format("1/3 porosity bounds", p, 125.0);
  EXPECT_NE(line.find("refd-nmax"), std::string::npos) << line;
  EXPECT_NE(line.find("n = 0.5123"), std::string::npos) << line;
  EXPECT_NE(line.find("0.98 kPa"), std::string::npos) << line;
  EXPECT_NE(line.find("25%"), std::string::npos) << line;
  EXPECT_NE(line.find("ETA 2m05s"), std::string::npos) << line;
  EXPECT_EQ(line.find("unbalanced"), std::string::npos) << "a phase that waits for no stable state: " << line;
  p.unbalanced = 0.0537;
  p.unbalanced_max = 0.01;
  const std::string waiting = demctl::ProgressLine::format("1/3 porosity bounds", p, 125.0);
  EXPECT_NE(waiting.find("unbalanced 0.054 (stable < 0.01, now 5.4x that)"), std::string::npos) << waiting;
  EXPECT_NE(waiting.find("step 1200, no ETA until stable"), std::string::npos) << waiting;
  EXPECT_EQ(waiting.find("2m05s"), std::string::npos) << "a stabilisation's length is not known: " << waiting;
  EXPECT_EQ(demctl::ProgressLine::format_duration(-1.0), "?");
  // The ETA's rate, on a clock given by the test: 20 % in 10 s leaves 40 s; a report a little behind
  // (a batch's older sample after the newest progress) keeps it; a large drop restarts it.
  demctl::ProgressLine eta_line(stderr, false);
  eta_line.begin_stage("2/2 triaxial");
  const auto t0 = demctl::ProgressLine::Clock::now();
  using std::chrono::seconds;
  EXPECT_NEAR(eta_line.advance(0.2, t0 + seconds(10)), 40.0, 0.1);
  EXPECT_NEAR(eta_line.advance(0.19, t0 + seconds(10)), 40.0, 0.1);  // out of order: the same rate
  EXPECT_NEAR(eta_line.advance(0.5, t0 + seconds(25)), 25.0, 0.1);
  EXPECT_EQ(eta_line.advance(0.1, t0 + seconds(26)), -1.0);  // restarted: no rate yet
  EXPECT_NEAR(eta_line.advance(0.3, t0 + seconds(36)), 35.0, 1e-9);
  EXPECT_EQ(demctl::ProgressLine::format_duration(3725.0), "1h02m");
}

// End to end, small: 150 frictional 1R elements with a fast radius growth (2e-4 per step; about 20 s
// on one thread here). Checks the file demctl writes, not the physics (test_sample_preparation does).
TEST_F(DemctlTest, PorosityBoundsEndToEndWritesResultJson) {
  const fs::path out = root_ / "bounds";
  const RunResult r = run_demctl({"run", "porosity-bounds", "--model", "1R", "--elements", "150", "--growth-rate",
                                  "2e-4", "--threads", "1", "--seed", "1", "--out", out.string()},
                                 work_, 300.0);
  ASSERT_FALSE(r.timed_out) << "demctl ran over 300 s";
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::ifstream in(out / "result.json");
  ASSERT_TRUE(in.good());
  const nlohmann::json j = nlohmann::json::parse(in);  // throws (fails the test) unless valid JSON
  const double n_min = j.at("n_min"), n_max = j.at("n_max");
  EXPECT_GT(n_min, 0.0);
  EXPECT_LT(n_min, n_max);
  EXPECT_LT(n_max, 1.0);
  EXPECT_EQ(j.at("version"), DEM_VERSION);
  EXPECT_EQ(j.at("seed"), 1);
  EXPECT_EQ(j.at("sign_convention"), dem::kSignConvention);
  const nlohmann::json& inputs = j.at("inputs");
  EXPECT_EQ(inputs.at("model"), "1R");
  EXPECT_EQ(inputs.at("elements"), 150);
  EXPECT_DOUBLE_EQ(inputs.at("growth_rate_per_step").get<double>(), 2e-4);
  EXPECT_EQ(inputs.at("threads"), 1);
  EXPECT_DOUBLE_EQ(inputs.at("contact_modulus_MPa").get<double>(), 800.0);  // defaults echoed too
  EXPECT_DOUBLE_EQ(inputs.at("friction_deg").get<double>(), 19.0);
  EXPECT_DOUBLE_EQ(inputs.at("alpha").get<double>(), 0.1);
  EXPECT_DOUBLE_EQ(inputs.at("sigma0_kPa").get<double>(), 1.0);
  EXPECT_DOUBLE_EQ(inputs.at("rmax_over_rmin").get<double>(), 2.0);
  EXPECT_DOUBLE_EQ(inputs.at("density_kg_per_m3").get<double>(), 2650.0);
  const nlohmann::json& path = j.at("refd_path");
  ASSERT_GE(path.size(), 2u);
  EXPECT_DOUBLE_EQ(path.front().at("friction_deg").get<double>(), 19.0);
  EXPECT_DOUBLE_EQ(path.back().at("friction_deg").get<double>(), 0.0);
  EXPECT_DOUBLE_EQ(path.front().at("porosity").get<double>(), n_max);
  EXPECT_DOUBLE_EQ(path.back().at("porosity").get<double>(), n_min);
  for (const auto& p : path) EXPECT_TRUE(p.contains("coordination"));
  EXPECT_EQ(j.at("units").at("inputs.sigma0_kPa"), "kPa");
  // Only result.json: the temporary file was renamed.
  EXPECT_EQ(std::distance(fs::directory_iterator(out), fs::directory_iterator()), 1);
  EXPECT_TRUE(empty_dir(work_));
}

// A small triaxial run with given bounds (no REFD bounds run): 100 1R elements, soft contacts, to
// 0.5% axial strain. samples.csv has the header and a row per sample; result.json the macro
// parameters; the same seed with 1 or 2 threads gives the same samples.csv, byte for byte.
// One binary, every instruction set this CPU has (DEM_SIMD restricts the process to one, down to
// scalar): a whole job (preparation and shear of 2R elements, 2 threads) gives the same samples.csv
// byte for byte, so a job resumed from a checkpoint on another CPU continues identically.
TEST_F(DemctlTest, TriaxialSamplesAreBitIdenticalOnEverySimdTarget) {
  const std::vector<std::string> job = {"run",        "triaxial", "--model",       "2R",   "--ang",          "0.5",
                                        "--elements", "80",       "--ec",          "10",   "--phi",          "30",
                                        "--growth-rate", "1e-3",  "--rd",          "50",   "--sigma3",       "20",
                                        "--n-min",    "0.40",     "--n-max",       "0.50", "--final-strain", "0.3",
                                        "--inertial-number", "5e-3", "--threads",  "2"};
  const auto slurp = [](const fs::path& p) {
    std::ifstream in(p);
    return std::string(std::istreambuf_iterator<char>(in), {});
  };
  std::string reference;
  for (dem::simd::Target t : dem::simd::supported()) {
    const std::string name = dem::simd::name(t);
    const fs::path out = root_ / name;
    const RunResult r = run_demctl(cat(job, {"--out", out.string()}), work_, 300.0, {"DEM_SIMD=" + name});
    ASSERT_FALSE(r.timed_out) << name;
    ASSERT_EQ(r.exit_code, 0) << name << ": " << r.err;
    EXPECT_EQ(r.err.find("DEM_SIMD"), std::string::npos) << name << " was not taken: " << r.err;
    const std::string csv = slurp(out / "samples.csv");
    ASSERT_GT(lines(csv), 3) << name;
    if (reference.empty()) {
      reference = csv;
    } else {
      EXPECT_EQ(csv, reference) << name << ": samples.csv differs from scalar's";
    }
  }
  // A target this CPU cannot run, or an unknown name, is reported and the best one is used.
  const fs::path other = root_ / "unknown";
  const RunResult r = run_demctl(cat(job, {"--out", other.string()}), work_, 300.0, {"DEM_SIMD=neon"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("DEM_SIMD = neon: allowed scalar, sse2, sse4, avx2, avx512"), std::string::npos) << r.err;
  EXPECT_EQ(slurp(other / "samples.csv"), reference);
}

TEST_F(DemctlTest, TriaxialEndToEndWritesSamplesAndResultAndIsReproducible) {
  const std::vector<std::string> job = {"run",       "triaxial", "--model",        "1R",   "--ang",          "0",
                                        "--elements", "100",     "--ec",           "10",   "--phi",          "30",
                                        "--growth-rate", "1e-3", "--rd",           "50",   "--sigma3",       "20",
                                        "--n-min",   "0.42",     "--n-max",        "0.47", "--final-strain", "0.5",
                                        "--inertial-number", "5e-3", "--sample-interval", "0.05", "--cycles", "0.3:0.5"};
  const fs::path a = root_ / "a", b = root_ / "b";
  const RunResult ra = run_demctl(cat(job, {"--threads", "1", "--out", a.string()}), work_, 300.0);
  ASSERT_FALSE(ra.timed_out);
  ASSERT_EQ(ra.exit_code, 0) << ra.err;
  const RunResult rb = run_demctl(cat(job, {"--threads", "2", "--out", b.string()}), work_, 300.0);
  ASSERT_EQ(rb.exit_code, 0) << rb.err;

  const auto slurp = [](const fs::path& p) {
    std::ifstream in(p);
    return std::string(std::istreambuf_iterator<char>(in), {});
  };
  const std::string csv = slurp(a / "samples.csv");
  EXPECT_EQ(csv, slurp(b / "samples.csv")) << "same seed, other thread count: samples.csv differs";
  EXPECT_EQ(csv.substr(0, csv.find('\n')),
            "step,time,eps1,eps3,epsv,sigma1,sigma3,q,p,porosity,z,rotation,unbalanced");
  // Rows: eps1 non-decreasing except through the unload-reload cycle, and the last one at 0.5%.
  std::istringstream rows(csv);
  std::string row;
  std::getline(rows, row);
  std::vector<double> eps1;
  while (std::getline(rows, row)) {
    std::istringstream cells(row);
    std::string cell;
    std::vector<double> v;
    while (std::getline(cells, cell, ',')) v.push_back(std::stod(cell));
    ASSERT_EQ(v.size(), 13u) << row;
    eps1.push_back(v[2]);
  }
  ASSERT_GE(eps1.size(), 10u);
  EXPECT_EQ(eps1.front(), 0.0);
  EXPECT_GE(eps1.back(), 0.005);
  int reversals = 0;
  for (std::size_t i = 2; i < eps1.size(); ++i)
    reversals += (eps1[i] - eps1[i - 1]) * (eps1[i - 1] - eps1[i - 2]) < 0.0;
  EXPECT_EQ(reversals, 2) << "one unload-reload cycle: down once, up again";

  std::ifstream in(a / "result.json");
  const nlohmann::json j = nlohmann::json::parse(in);
  for (const char* key : {"E0", "nu0", "phi_peak_deg", "phi_c_deg", "psi_deg", "mean_rotation", "sigma3_max_dev",
                          "inertial_number", "n_min", "n_max", "rd", "porosity", "coordination"})
    EXPECT_TRUE(j.contains(key) && j.at(key).is_number()) << key;
  EXPECT_GT(j.at("E0").get<double>(), 0.0);
  EXPECT_EQ(j.at("n_min"), 0.42);
  EXPECT_EQ(j.at("bounds_source"), "given n_min, n_max");
  EXPECT_DOUBLE_EQ(j.at("inertial_number").get<double>(), 5e-3);
  EXPECT_LE(j.at("sigma3_max_dev").get<double>(), 0.01);
  EXPECT_EQ(j.at("units").at("E0"), "Pa");
  EXPECT_EQ(j.at("inputs").at("cycles").size(), 1u);
  EXPECT_DOUBLE_EQ(j.at("inputs").at("final_strain_percent").get<double>(), 0.5);
  EXPECT_NE(ra.err.find("triaxial] eps1 = "), std::string::npos) << "no shear progress line: " << ra.err;
  EXPECT_TRUE(empty_dir(work_));
}
