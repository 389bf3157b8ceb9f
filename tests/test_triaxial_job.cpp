// Whole triaxial jobs (dem::run_job, the code `demctl run` and the workers share) on samples prepared at
// a relative density: a dense sample dilates, a loose one contracts; bounds handed over from an
// earlier porosity-bounds job give the same sample as bounds found in the job; bad specs are named.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <numbers>
#include <stdexcept>
#include <string>
#include <vector>

#include "dem/input_error.hpp"
#include "dem/job.hpp"
#include "dem/job_report.hpp"
#include "dem/packing_io.hpp"
#include "test_support.hpp"

namespace {

using dem::JobKind;
using dem::JobOutcome;
using dem::JobSpec;

using dem::test::seconds_since;

// 1R spheres, phi_mu 30 deg, a soft contact (E_c 100 MPa: sigma3/E_c = 2e-4 at 20 kPa, so few steps per
// percent of strain) and a fast REFD: cheap enough for CI, frictional enough to dilate when dense.
JobSpec small_triaxial(int elements, double rd) {
  JobSpec s;
  s.kind = JobKind::Triaxial;
  s.material.contact_modulus = 100e6;
  s.material.friction_deg = 30.0;
  s.sample.spheres_per_element = 1;
  s.sample.angularity = 0.0;
  s.sample.elements = elements;
  s.sample.seed = 3;
  s.refd.growth_rate = 2e-4;
  s.refd.friction_steps = 5;
  s.rd = rd;
  s.sigma3 = 20e3;
  // The strain per step these tests were written for: Roux's I = 2e-3 sqrt(pi/6) at the time step
  // safety 0.3, so 0.3 / 0.45 of it at the shear's.
  s.triaxial.inertial_number =
      2e-3 * std::sqrt(std::numbers::pi / 6.0) * 0.3 / dem::TriaxialParams::kShearTimeStepSafety;
  s.triaxial.final_strain = 0.06;
  s.triaxial.sample_interval = 2e-3;
  s.triaxial.initial_sample_interval = 5e-4;
  return s;
}

const dem::PorosityBounds& bounds_300() {
  static const dem::PorosityBounds b = [] {
    const auto t0 = std::chrono::steady_clock::now();
    JobSpec s = small_triaxial(300, 0.0);
    s.kind = JobKind::PorosityBounds;
    const JobOutcome o = dem::run_job(s);
    std::printf("bounds: n_max %.4f n_min %.4f (%.1f s)\n", o.bounds.n_max, o.bounds.n_min, seconds_since(t0));
    return o.bounds;
  }();
  return b;
}

JobOutcome shear(double rd, double inertial_number = 0.0) {
  const auto t0 = std::chrono::steady_clock::now();
  JobSpec s = small_triaxial(300, rd);
  if (inertial_number > 0.0) s.triaxial.inertial_number = inertial_number;
  s.bounds = bounds_300();
  const JobOutcome o = dem::run_job(s);
  const dem::TriaxialResult& t = *o.triaxial;
  double min_ev = 0.0;
  for (const dem::TriaxialSample& x : t.samples) min_ev = std::min(min_ev, x.eps_v);
  std::printf("RD %.0f%%, I %.3g: reached RD %.1f%%, n %.4f; eps_v min %.4f end %.4f, q_end %.0f Pa, phi_peak %.1f, "
              "psi %.1f, sigma3 within %.2f %% (%.1f s)\n",
              100 * rd, t.inertial_number, 100 * *o.rd(), o.porosity(), min_ev, t.samples.back().eps_v,
              t.samples.back().q, t.macro.phi_peak_deg, t.macro.psi_deg, 100 * t.sigma3_max_deviation,
              seconds_since(t0));
  return o;
}

/// Each RD sheared once per test binary.
const JobOutcome& shear_at(double rd) {
  static std::map<double, JobOutcome> done;
  auto it = done.find(rd);
  if (it == done.end()) it = done.emplace(rd, shear(rd)).first;
  return it->second;
}

/// Prepared near the RD (at sigma_0): +-6% here, wider than the +-2% test_sample_preparation asks at
/// RD 50 and 75, because near n_min the last friction decrements of a 300-element sample collapse by
/// several % of RD at once (seen: RD 90 -> 84.6%). The compression to sigma_3 then densifies it a
/// little (sigma3/E_c = 2e-4 here), which the reported RD shows.
void check_rd(const JobOutcome& o, double rd) {
  EXPECT_NEAR(o.prepared->rd, rd, 0.06);
  EXPECT_TRUE(o.warnings().empty()) << o.warnings().front();  // within dem::kMaxRdMiss
  EXPECT_GE(*o.rd(), o.prepared->rd - 1e-3);
  EXPECT_LE(*o.rd(), o.prepared->rd + 0.15);
}

TEST(TriaxialJob, DenseSampleDilates) {
  const JobOutcome& o = shear_at(0.9);
  const dem::TriaxialResult& t = *o.triaxial;
  check_rd(o, 0.9);
  EXPECT_GE(t.samples.back().eps1, 0.06);
  EXPECT_LE(t.sigma3_max_deviation, 0.01);
  EXPECT_GT(t.samples.back().eps_v, 0.0) << "a dense sample ends dilated (eps_v > 0 is dilation)";
  EXPECT_GT(t.macro.psi_deg, 0.0);
}

// The rotation path of a shear: 0 at its start, never decreasing, and never below the net rotation
// (a sum of rotations is at least their composition's angle; 1e-12 rad for rounding). The elements
// turn back and forth, so at the end it is well above the net angle (seen at 300 elements, RD 90 % to 6 %: 0.64 rad net, 1.55 path).
TEST(TriaxialJob, RotationPathGrowsAndBoundsTheNetRotation) {
  const dem::TriaxialResult& t = *shear_at(0.9).triaxial;
  ASSERT_GE(t.samples.size(), 10u);
  EXPECT_EQ(t.samples.front().rotation_path, 0.0);
  for (std::size_t k = 1; k < t.samples.size(); ++k) {
    EXPECT_GE(t.samples[k].rotation_path, t.samples[k - 1].rotation_path) << "sample " << k;
    EXPECT_GE(t.samples[k].rotation_path, t.samples[k].rotation - 1e-12) << "sample " << k;
  }
  std::printf("rotation at the end: net %.4f rad, path %.4f rad\n", t.samples.back().rotation,
              t.samples.back().rotation_path);
  EXPECT_GT(t.samples.back().rotation_path, 1.1 * t.samples.back().rotation);
}

TEST(TriaxialJob, LooseSampleContractsFirst) {
  const JobOutcome& o = shear_at(0.1);
  const dem::TriaxialResult& t = *o.triaxial;
  check_rd(o, 0.1);
  EXPECT_LE(t.sigma3_max_deviation, 0.01);
  // Contraction first: within the first 2% of axial strain eps_v goes negative.
  double min_early = 0.0;
  for (const dem::TriaxialSample& x : t.samples)
    if (x.eps1 <= 0.02) min_early = std::min(min_early, x.eps_v);
  EXPECT_LT(min_early, -1e-4) << "a loose sample contracts first";
  // And less dilatant than the dense one at the same strain.
  const JobOutcome& dense = shear_at(0.9);
  EXPECT_LT(t.samples.back().eps_v, dense.triaxial->samples.back().eps_v);
  EXPECT_LT(t.macro.phi_peak_deg, dense.triaxial->macro.phi_peak_deg);
}

// Issue 20: a dense sample that dilates fast must not escape the lateral servo. Sheared at I = 3e-3
// (3.1 times the rate above), the servo before the fix (gain 0.45, and 0.0225 on the summed stress
// errors scaled by the wall's stiffness of the moment, so that each contact gained or lost on a wall
// jolted the whole integral speed) let sigma3 stray by 1.54 % here (0.38 % now), and
// the sample still dilates.
TEST(TriaxialJob, DenseSampleHoldsSigma3WhenShearedFast) {
  const JobOutcome o = shear(0.9, 3e-3);
  const dem::TriaxialResult& t = *o.triaxial;
  EXPECT_EQ(t.inertial_number, 3e-3);
  EXPECT_GE(t.samples.back().eps1, 0.06);
  EXPECT_LE(t.sigma3_max_deviation, 0.01);
  EXPECT_GT(t.samples.back().eps_v, 0.0) << "a dense sample ends dilated (eps_v > 0 is dilation)";
}

// What the service relies on: a triaxial job given the bounds (with their REFD path) of an earlier
// porosity-bounds job computes exactly what the same job computes when it finds the bounds itself.
TEST(TriaxialJob, HandedOverBoundsGiveTheSameSamples) {
  JobSpec s = small_triaxial(100, 0.5);
  s.refd.growth_rate = 1e-3;
  s.material.contact_modulus = 10e6;  // fewer steps: this test is about equality, not physics
  s.triaxial.final_strain = 0.005;
  const JobOutcome alone = dem::run_job(s);
  ASSERT_TRUE(alone.bounds_found);
  JobSpec bounds_job = s;
  bounds_job.kind = JobKind::PorosityBounds;
  JobSpec handed = s;
  handed.bounds = dem::run_job(bounds_job).bounds;
  handed.sample.threads = 2;  // and the thread count changes nothing
  const JobOutcome with_bounds = dem::run_job(handed);
  EXPECT_FALSE(with_bounds.bounds_found);
  EXPECT_EQ(dem::samples_csv(alone.triaxial->samples), dem::samples_csv(with_bounds.triaxial->samples));
  EXPECT_EQ(alone.isotropic->porosity, with_bounds.isotropic->porosity);
}

// A sweep's jobs share one preparation job's sample (issue 18, part 3): a triaxial job started from
// that prepared state (loaded as a checkpoint resume loads it) computes, byte for byte, the
// samples.csv of the same job preparing its own sample; a prepared sample of another RD is refused.
TEST(TriaxialJob, SharedPreparedSampleGivesTheSameSamples) {
  const auto t0 = std::chrono::steady_clock::now();
  JobSpec s = small_triaxial(150, 0.5);
  s.sample.spheres_per_element = 2;
  s.sample.angularity = 0.5;
  s.refd.growth_rate = 1e-3;
  s.material.contact_modulus = 10e6;  // fewer steps: this test is about equality, not physics
  s.triaxial.final_strain = 0.005;
  JobSpec bounds_job = s;
  bounds_job.kind = JobKind::PorosityBounds;
  s.bounds = dem::run_job(bounds_job).bounds;
  const JobOutcome own = dem::run_job(s);

  JobSpec prep = s;
  prep.kind = JobKind::Preparation;
  prep.sigma3 = 0.0;  // not an input of a preparation
  std::vector<std::string> prep_stages;
  dem::JobEvents prep_events;
  prep_events.on_stage = [&](const std::string& st) { prep_stages.push_back(st); };
  const JobOutcome prepared = dem::run_job(prep, prep_events);
  EXPECT_EQ(prep_stages, (std::vector<std::string>{"1/1 sample at RD"}));
  ASSERT_FALSE(prepared.prepared_state.empty());
  EXPECT_FALSE(prepared.isotropic);
  EXPECT_EQ(prepared.porosity(), prepared.prepared->porosity);

  JobSpec shared = s;
  shared.prepared_sample = prepared.prepared_state;
  shared.prepared_sample_source = "preparation job 7";
  shared.sample.threads = 2;  // the thread count changes nothing either
  std::vector<std::string> stages;
  dem::JobEvents events;
  events.on_stage = [&](const std::string& st) { stages.push_back(st); };
  const JobOutcome with_shared = dem::run_job(shared, events);
  EXPECT_EQ(stages, (std::vector<std::string>{"1/2 isotropic compression", "2/2 triaxial"}));
  EXPECT_TRUE(with_shared.prepared_shared);
  EXPECT_FALSE(own.prepared_shared);
  ASSERT_TRUE(own.triaxial && with_shared.triaxial);
  ASSERT_FALSE(own.triaxial->samples.empty());
  EXPECT_EQ(dem::samples_csv(own.triaxial->samples), dem::samples_csv(with_shared.triaxial->samples));
  EXPECT_EQ(own.isotropic->porosity, with_shared.isotropic->porosity);
  EXPECT_EQ(own.prepared->steps, with_shared.prepared->steps);
  EXPECT_EQ(own.prepared->porosity, with_shared.prepared->porosity);

  // result.json says where the sample came from.
  const dem::RunRecord record{"test", "shared", {}};
  EXPECT_EQ(dem::job_result_json(shared, with_shared, record).at("prepared_sample_source"), "preparation job 7");
  EXPECT_EQ(dem::job_result_json(s, own, record).at("prepared_sample_source"), "this job (prepare_sample)");
  EXPECT_EQ(dem::job_result_json(prep, prepared, record).at("prepared_sample_source"), "this job (prepare_sample)");

  // A prepared sample of another RD (or material, seed, ...) is refused before any step.
  JobSpec other = shared;
  other.rd = 0.6;
  try {
    dem::run_job(other);
    ADD_FAILURE() << "a prepared sample of another RD was accepted";
  } catch (const dem::CheckpointError& e) {
    EXPECT_NE(std::string(e.what()).find("prepared sample of another"), std::string::npos) << e.what();
  }
  // Without bounds it cannot be checked against them: named.
  JobSpec no_bounds = shared;
  no_bounds.bounds.reset();
  try {
    dem::run_job(no_bounds);
    ADD_FAILURE() << "a prepared sample without bounds was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("prepared_sample: given without bounds"), std::string::npos) << e.what();
  }
  std::printf("shared prepared sample: %zu bytes, %zu samples (%.1f s)\n", prepared.prepared_state.size(),
              own.triaxial->samples.size(), seconds_since(t0));
  EXPECT_LT(seconds_since(t0), 120.0);
}

TEST(TriaxialJob, BadSpecsNameTheField) {
  const auto message = [](auto change) {
    JobSpec s = small_triaxial(100, 0.5);
    change(s);
    try {
      dem::run_job(s);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  EXPECT_NE(message([](JobSpec& s) { s.rd = 1.5; }).find("rd = 1.5: allowed [0, 1]"), std::string::npos);
  EXPECT_NE(message([](JobSpec& s) { s.sigma3 = -1; }).find("sigma3_pa = -1"), std::string::npos);
  EXPECT_NE(message([](JobSpec& s) { s.triaxial.final_strain = 0; }).find("final_strain = 0"), std::string::npos);
  EXPECT_NE(message([](JobSpec& s) { s.sample.elements = 0; }).find("elements = 0"), std::string::npos);
  EXPECT_NE(message([](JobSpec& s) { s.isotropic.tolerance = 0; }).find("isotropic.tolerance = 0"),
            std::string::npos);
  EXPECT_NE(message([](JobSpec& s) {
              s.kind = JobKind::Sample;
              s.packing = "0 0 0 1 -1\n";
            }).find("packing"),
            std::string::npos);
  EXPECT_NE(message([](JobSpec& s) {
              dem::PorosityBounds b;
              b.n_min = 0.5;
              b.n_max = 0.4;
              s.bounds = b;
            }).find("bounds.n_max = 0.4"),
            std::string::npos);
}

// The refusal is data as well as text: the field by its wire name (the one dem-server and demctl
// show), the value and what is allowed, for the server to map to a status and demctl to a flag.
TEST(TriaxialJob, ARefusedInputNamesItsFieldValueAndRangeAsData) {
  const auto refusal = [](auto change) {
    JobSpec s = small_triaxial(100, 0.5);
    change(s);
    try {
      s.validate();
    } catch (const dem::InputError& e) {
      return std::vector<std::string>{e.field(), e.value(), e.allowed(), e.what()};
    }
    return std::vector<std::string>{"accepted"};
  };
  EXPECT_EQ(refusal([](JobSpec& s) { s.refd.sigma0 = 0; }),
            (std::vector<std::string>{"refd.sigma0_pa", "0", "> 0 and finite", "refd.sigma0_pa = 0: allowed > 0 and finite"}));
  EXPECT_EQ(refusal([](JobSpec& s) { s.sample.elements = 9001; }).at(0), "accepted");  // below the default limit
  dem::JobLimits limits;
  limits.max_elements = 9000;
  limits.elements_source = "on this server (--max-elements)";
  JobSpec s = small_triaxial(100, 0.5);
  s.sample.elements = 9001;
  try {
    s.validate(limits);
    ADD_FAILURE() << "accepted";
  } catch (const dem::InputError& e) {
    EXPECT_EQ(std::string(e.what()), "sample.elements = 9001: allowed 1..9000 on this server (--max-elements)");
  }
  EXPECT_EQ(refusal([](JobSpec& s) { s.triaxial.cycles.push_back({2.0, 0.5}); }).at(0), "triaxial.cycles[0].at_strain");
  EXPECT_EQ(refusal([](JobSpec& s) { s.sigma3 = 1e14; }).at(0), "sigma3_pa");
  EXPECT_EQ(refusal([](JobSpec& s) { s.material.density = -1; }).at(0), "material.density_kg_per_m3");
}

// A campaign's base job leaves rd, sigma3 and the final strain to the experiment: it is checked
// without them (no stand-in values), everything else as for a job.
TEST(TriaxialJob, ACampaignBaseIsCheckedWithoutWhatTheExperimentGives) {
  JobSpec base = small_triaxial(100, 0.5);
  base.rd = 0.0;
  base.sigma3 = 0.0;
  base.triaxial.final_strain = 0.0;
  EXPECT_NO_THROW(base.validate_campaign_base());
  EXPECT_THROW(base.validate(), dem::InputError);  // as a job it misses sigma3
  const auto field = [&base](auto change) {
    JobSpec b = base;
    change(b);
    try {
      b.validate_campaign_base();
    } catch (const dem::InputError& e) {
      return e.field();
    }
    return std::string("accepted");
  };
  EXPECT_EQ(field([](JobSpec& b) { b.material.friction_deg = 95; }), "material.friction_deg");
  EXPECT_EQ(field([](JobSpec& b) { b.sample.spheres_per_element = 3; b.sample.angularity = 1.8; }), JobSpec::kCrossingField);
  EXPECT_EQ(field([](JobSpec& b) { b.triaxial.sample_interval = 0.95; }), "triaxial.sample_interval");  // > any final strain
  EXPECT_EQ(field([](JobSpec& b) { b.triaxial.final_strain = 0.05; b.triaxial.sample_interval = 0.06; }),
            "triaxial.sample_interval");  // given: its own
  EXPECT_EQ(field([](JobSpec& b) { b.isotropic.tolerance = 2; }), "isotropic.tolerance");
}

// A target the bounds make unreachable (issue 23: given n_min = 0, an RD 50 % sample was prepared at
// 0.55 % and the job succeeded without a word): the job still succeeds, with a warning naming the
// RD reached, the target and the bounds, in the outcome and in result.json.
TEST(TriaxialJob, ASampleFarFromItsTargetRdSucceedsWithAWarning) {
  JobSpec s = small_triaxial(100, 0.5);
  s.kind = JobKind::Sample;
  dem::PorosityBounds b;
  b.n_min = 0.0;  // no packing of these spheres is that dense: RD 50 % is n = 0.24 or so, beyond reach
  b.n_max = 0.47;
  s.bounds = b;
  s.bounds_given = true;
  const JobOutcome o = dem::run_job(s);
  ASSERT_TRUE(o.prepared.has_value());
  EXPECT_GT(std::abs(o.prepared->rd - 0.5), dem::kMaxRdMiss) << o.prepared->rd;
  const std::vector<std::string> w = o.warnings();
  ASSERT_EQ(w.size(), 1u);
  std::printf("warning: %s\n", w[0].c_str());
  char reached[64];
  std::snprintf(reached, sizeof reached, "the sample reached RD %.1f %%", 100.0 * o.prepared->rd);
  EXPECT_NE(w[0].find(reached), std::string::npos) << w[0];
  EXPECT_NE(w[0].find("against the target 50.0 %"), std::string::npos) << w[0];
  EXPECT_NE(w[0].find("n_min = 0.0000, n_max = 0.4700"), std::string::npos) << w[0];
  const auto j = dem::job_result_json(s, o, dem::RunRecord{});
  ASSERT_TRUE(j.at("warnings").is_array());
  ASSERT_EQ(j["warnings"].size(), 1u);
  EXPECT_EQ(j["warnings"][0], w[0]);
}

// A packing made elsewhere: compressed to sigma3, then sheared; the RD is unknown without bounds.
TEST(TriaxialJob, FromAPackingText) {
  std::string text = "# box 0 0 0 0.4 0.4 0.4\n";
  char line[128];
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j)
      for (int k = 0; k < 4; ++k) {
        const double jitter = 1e-3 * ((i * 7 + j * 3 + k) % 5);
        std::snprintf(line, sizeof line, "%.6f %.6f %.6f %.6f -1\n", 0.05 + 0.1 * i + jitter, 0.05 + 0.1 * j,
                      0.05 + 0.1 * k, 0.045 + 0.001 * ((i + j + k) % 3));
        text += line;
      }
  JobSpec s = small_triaxial(100, 0.0);
  s.packing = text;
  s.packing_name = "lattice";
  s.triaxial.final_strain = 0.01;
  const JobOutcome o = dem::run_job(s);
  EXPECT_EQ(o.packing_elements, 64);
  EXPECT_FALSE(o.rd().has_value());
  EXPECT_FALSE(o.prepared.has_value());
  EXPECT_LE(o.isotropic->max_stress_error, 0.01);
  EXPECT_GE(o.triaxial->samples.back().eps1, 0.01);
  EXPECT_GT(o.triaxial->samples.back().q, 0.0);
}


// A clump of tangent spheres as YADE writes it (../shared/bench/clu24k.txt lines 97-99, 10 digits):
// its spheres come back 6e-11 m (2.7e-9 of a radius) apart and are one body; moved 1 % of the radius
// sum apart (ten times kClumpTouchTolerance), the same clump is refused naming its line.
TEST(PackingFile, TangentClumpSpheresToTheFilesPrecisionAreOneBody) {
  const std::string a = "9.202723138e-01 3.772453804e-01 7.566734949e-01 2.281700224e-02 133\n";
  const std::string b = "9.475541602e-01 4.133029243e-01 7.505077220e-01 2.281700224e-02 133\n";
  const std::string c = "9.321572763e-01 3.899140465e-01 7.144749767e-01 2.281700224e-02 133\n";
  const dem::Packing pk = dem::parse_packing_text(a + b + c, "clu24k-excerpt");
  ASSERT_EQ(pk.spheres.size(), 3u);
  // b moved away from a along a->b by 1 % of 2 r: apart from a and from c.
  const double ab[3] = {9.475541602e-01 - 9.202723138e-01, 4.133029243e-01 - 3.772453804e-01,
                        7.505077220e-01 - 7.566734949e-01};
  const double len = std::sqrt(ab[0] * ab[0] + ab[1] * ab[1] + ab[2] * ab[2]);
  const double shift = 10 * dem::kClumpTouchTolerance * 2 * 2.281700224e-02 / len;
  char moved[160];
  std::snprintf(moved, sizeof moved, "%.9e %.9e %.9e 2.281700224e-02 133\n", 9.475541602e-01 + shift * ab[0],
                4.133029243e-01 + shift * ab[1], 7.505077220e-01 + shift * ab[2]);
  try {
    dem::parse_packing_text(a + c + moved, "clu24k-excerpt");
    ADD_FAILURE() << "a clump apart by 1 % of its spheres' size was read";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("line 3: sphere of clump 133 is apart from the clump's sphere on line 1"),
              std::string::npos)
        << e.what();
  }
}

}  // namespace

namespace {

// VTK snapshots (dem/vtk_snapshot.hpp) at eps1 = 0, 0.2% and 0.4%: one frame each, taken at the first
// step with eps1 >= target, so within one step's strain of it (checked against the sample interval,
// which is many steps); the samples are bit-identical to the run without snapshots, and so is the
// checkpoint fingerprint. A run resumed from a checkpoint taken after snapshot 1 emits only
// snapshot 2, byte-identical to the uninterrupted run's.
JobSpec snapshot_spec() {
  JobSpec s = small_triaxial(100, 0.5);
  s.refd.growth_rate = 1e-3;
  s.material.contact_modulus = 10e6;  // few steps: this test is about equality, not physics
  s.triaxial.final_strain = 0.005;
  return s;
}

TEST(TriaxialJob, SnapshotsDoNotChangeTheRun) {
  const auto t0 = std::chrono::steady_clock::now();
  JobSpec plain = snapshot_spec();
  JobSpec snap = plain;
  snap.triaxial.snapshot_strains = {0.0, 0.002, 0.004};
  EXPECT_EQ(dem::job_spec_fingerprint(plain), dem::job_spec_fingerprint(snap));
  const JobOutcome without = dem::run_job(plain);
  std::vector<dem::TriaxialSnapshot> got;
  dem::JobEvents events;
  events.on_snapshot = [&](const dem::TriaxialSnapshot& s) { got.push_back(s); };
  const auto t1 = std::chrono::steady_clock::now();
  const JobOutcome with = dem::run_job(snap, events);
  std::printf("runs %.1f s + %.1f s\n", seconds_since(t0) - seconds_since(t1), seconds_since(t1));
  EXPECT_EQ(dem::samples_csv(without.triaxial->samples), dem::samples_csv(with.triaxial->samples));
  ASSERT_EQ(got.size(), 3u);
  const double interval = snap.triaxial.initial_sample_interval;  // eps1 < 1%: the fine interval
  for (int k = 0; k < 3; ++k) {
    const dem::TriaxialSnapshot& s = got[k];
    EXPECT_EQ(s.index, k);
    EXPECT_EQ(s.eps1_target, snap.triaxial.snapshot_strains[k]);
    EXPECT_GE(s.eps1, s.eps1_target);
    EXPECT_LE(s.eps1 - s.eps1_target, interval) << "snapshot " << k;
    if (k > 0) {
      EXPECT_GT(s.step, got[k - 1].step);
    }
    EXPECT_NE(s.particles_vtp.find("NumberOfPoints=\"100\""), std::string::npos) << "one point per sphere (1R)";
    EXPECT_NE(s.walls_vtp.find("NumberOfPolys=\"6\""), std::string::npos);
  }
  EXPECT_EQ(got[0].step, 0);
  EXPECT_EQ(got[0].eps1, 0.0);

  // Resume after snapshot 1: only snapshot 2 comes again, the same bytes.
  std::string blob;
  bool want = false;
  dem::JobEvents first;
  first.on_snapshot = [&](const dem::TriaxialSnapshot& s) {
    if (s.index == 1) want = true;
  };
  first.checkpoint_due = [&] { return want && blob.empty(); };
  first.on_checkpoint = [&](const dem::CheckpointInfo&, std::string b) {
    blob = std::move(b);
    throw dem::JobCancelled("stop after the checkpoint");
  };
  EXPECT_THROW(dem::run_job(snap, first), dem::JobCancelled);
  ASSERT_FALSE(blob.empty());
  std::vector<dem::TriaxialSnapshot> resumed;
  dem::JobEvents again;
  again.on_snapshot = [&](const dem::TriaxialSnapshot& s) { resumed.push_back(s); };
  const JobOutcome after = dem::run_job(snap, again, blob);
  EXPECT_EQ(dem::samples_csv(after.triaxial->samples), dem::samples_csv(with.triaxial->samples));
  ASSERT_EQ(resumed.size(), 1u);
  EXPECT_EQ(resumed[0].index, 2);
  EXPECT_EQ(resumed[0].step, got[2].step);
  EXPECT_EQ(resumed[0].particles_vtp, got[2].particles_vtp);
  EXPECT_EQ(resumed[0].walls_vtp, got[2].walls_vtp);
}

TEST(TriaxialJob, BadSnapshotStrainsNameTheField) {
  const auto message = [](std::vector<double> strains, JobKind kind = JobKind::Triaxial) {
    JobSpec s = snapshot_spec();
    s.kind = kind;
    s.triaxial.snapshot_strains = std::move(strains);
    try {
      s.validate();
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  EXPECT_EQ(message({0.0, 0.001, 0.005}), "accepted");
  EXPECT_NE(message({-0.001}).find("snapshot_strains[0] = -0.001: allowed [0, final_strain = 0.005]"),
            std::string::npos);
  EXPECT_NE(message({0.0, 0.006}).find("snapshot_strains[1] = 0.006"), std::string::npos);
  EXPECT_NE(message({0.002, 0.001}).find("snapshot_strains[1] = 0.001: allowed > snapshot_strains[0] = 0.002"),
            std::string::npos);
  EXPECT_NE(message({0.001, 0.001}).find("snapshot_strains[1] = 0.001"), std::string::npos);
  EXPECT_NE(message({0.0}, JobKind::Sample).find("snapshot_strains: given for a sample job"), std::string::npos);
  EXPECT_NE(message(std::vector<double>(1001, 0.0)).find("triaxial.snapshot_strains = 1001 strains: allowed at most 1000"), std::string::npos);
}

// ---- issue 20: the RD at sigma3 (JobSpec::rd_at) ------------------------------------------------

// The search itself, on made-up attempts: attempt 2 moves the target by the miss, later ones follow
// the secant, targets stay in [0, 1], and a search that is over finishes with the closest.
TEST(RdAtSigma3, NextTargetMovesByTheMissThenBySecantClamped) {
  using dem::RdAttempt;
  const auto at = [](double target, double reached) { return RdAttempt{target, target, reached, 1}; };
  EXPECT_EQ(dem::next_rd_target(0.5, {}), 0.5);  // attempt 1: the target itself
  EXPECT_DOUBLE_EQ(*dem::next_rd_target(0.5, {at(0.5, 0.6)}), 0.4);
  EXPECT_FALSE(dem::next_rd_target(0.5, {at(0.5, 0.504)}));  // within 0.5 point: over
  EXPECT_TRUE(dem::next_rd_target(0.5, {at(0.5, 0.506)}));
  // Secant through (0.5, 0.6) and (0.4, 0.52): slope 0.8, 0.02 short -> 0.4 - 0.025.
  EXPECT_DOUBLE_EQ(*dem::next_rd_target(0.5, {at(0.5, 0.6), at(0.4, 0.52)}), 0.375);
  // No rising line through the last two: the miss again.
  EXPECT_DOUBLE_EQ(*dem::next_rd_target(0.5, {at(0.5, 0.6), at(0.4, 0.6)}), 0.3);
  // Clamped: RD 0 at sigma3 below the loosest sample's.
  EXPECT_EQ(*dem::next_rd_target(0.0, {at(0.1, 0.15)}), 0.0);
  EXPECT_FALSE(dem::next_rd_target(0.0, {at(0.0, 0.12)}));  // at the clamp already: over, it is the closest
  EXPECT_EQ(*dem::next_rd_target(1.0, {at(0.95, 0.9)}), 1.0);
  // Four attempts and the last is not the closest: the closest once more, then over.
  const std::vector<RdAttempt> four = {at(0.5, 0.6), at(0.4, 0.49), at(0.41, 0.515), at(0.405, 0.52)};
  EXPECT_EQ(*dem::next_rd_target(0.5, four), 0.4);
  std::vector<RdAttempt> five = four;
  five.push_back(at(0.4, 0.49));
  EXPECT_FALSE(dem::next_rd_target(0.5, five));
}

JobSpec rd_at_sample(double rd, dem::RdAt at) {
  JobSpec s = small_triaxial(300, rd);
  s.kind = JobKind::Sample;
  s.rd_at = at;
  s.bounds = bounds_300();
  return s;
}

// The setup of small_triaxial (300 1R elements) drifts most: prepared at RD 50 %, it is 55 % at
// sigma3 = 20 kPa. With rd_at Sigma3 the job prepares it again until the RD at sigma3 is within the
// tolerance, reports every attempt and both RDs, and computes the same on two threads.
TEST(RdAtSigma3, ASampleJobReachesTheRdAtSigma3) {
  const auto t0 = std::chrono::steady_clock::now();
  const JobOutcome prepared = dem::run_job(rd_at_sample(0.5, dem::RdAt::Preparation));
  EXPECT_TRUE(prepared.rd_attempts.empty());
  EXPECT_GT(std::abs(*prepared.rd_at_sigma3() - 0.5), 0.01) << "no case for the test: RD at sigma3 "
                                                             << *prepared.rd_at_sigma3();
  EXPECT_NEAR(*prepared.rd_prepared(), 0.5, 0.02);

  JobSpec spec = rd_at_sample(0.5, dem::RdAt::Sigma3);
  std::vector<std::string> stages;
  dem::JobEvents events;
  events.on_stage = [&](const std::string& st) { stages.push_back(st); };
  const JobOutcome o = dem::run_job(spec, events);
  ASSERT_TRUE(o.isotropic && o.prepared);
  std::printf("rd_at prepared: RD %.2f %% at sigma0, %.2f %% at sigma3; rd_at sigma3:", 100 * *prepared.rd_prepared(),
              100 * *prepared.rd_at_sigma3());
  for (const dem::RdAttempt& a : o.rd_attempts)
    std::printf(" [target %.2f %%: %.2f %% at sigma0, %.2f %% at sigma3, %ld steps]", 100 * a.target_rd,
                100 * a.rd_prepared, 100 * a.rd_at_sigma3, a.steps);
  std::printf(" (%.1f s)\n", seconds_since(t0));
  EXPECT_NEAR(*o.rd(), 0.5, 0.01);
  EXPECT_LE(std::abs(*o.rd_at_sigma3() - 0.5), dem::kRdAtSigma3Tolerance);
  EXPECT_TRUE(o.warnings().empty()) << o.warnings().front();
  // The attempts: the first at the target itself (the Preparation mode's sample, bit for bit), the
  // last the sample the job went on with.
  ASSERT_GE(o.rd_attempts.size(), 2u);
  ASSERT_LE(o.rd_attempts.size(), static_cast<std::size_t>(dem::kRdAtSigma3MaxAttempts) + 1);
  EXPECT_EQ(o.rd_attempts[0].target_rd, 0.5);
  EXPECT_EQ(o.rd_attempts[0].rd_prepared, *prepared.rd_prepared());
  EXPECT_EQ(o.rd_attempts[0].rd_at_sigma3, *prepared.rd_at_sigma3());
  EXPECT_EQ(o.rd_attempts[0].steps, prepared.prepared->steps + prepared.isotropic->steps);
  EXPECT_LT(o.rd_attempts[1].target_rd, 0.5) << "a sample that densifies is prepared looser";
  const dem::RdAttempt& last = o.rd_attempts.back();
  EXPECT_EQ(last.target_rd, o.prepared->target_rd);
  EXPECT_EQ(last.rd_prepared, *o.rd_prepared());
  EXPECT_EQ(last.rd_at_sigma3, *o.rd_at_sigma3());
  EXPECT_EQ(stages.front(), "1/2 sample at RD (attempt 1)");
  EXPECT_EQ(stages.back(), "2/2 isotropic compression (attempt " + std::to_string(o.rd_attempts.size()) + ")");
  EXPECT_EQ(stages.size(), 2 * o.rd_attempts.size());
  EXPECT_EQ(o.stage_times.size(), stages.size());

  // result.json: both RDs, where the target was meant, the attempts.
  const auto j = dem::job_result_json(spec, o, dem::RunRecord{});
  EXPECT_EQ(j.at("rd_at"), "sigma3");
  EXPECT_EQ(j.at("inputs").at("rd_at"), "sigma3");
  EXPECT_EQ(j.at("rd_at_sigma3_percent").get<double>(), 100.0 * *o.rd_at_sigma3());
  EXPECT_EQ(j.at("rd").get<double>(), 100.0 * *o.rd_at_sigma3());
  EXPECT_EQ(j.at("rd_prepared_percent").get<double>(), 100.0 * *o.rd_prepared());
  EXPECT_EQ(j.at("preparation").at("rd_percent").get<double>(), 100.0 * *o.rd_prepared());
  ASSERT_EQ(j.at("rd_attempts").size(), o.rd_attempts.size());
  EXPECT_EQ(j["rd_attempts"][0].at("target_rd_percent").get<double>(), 50.0);
  EXPECT_EQ(j.at("units").at("rd_attempts[].rd_at_sigma3_percent"), "%");
  const auto jp = dem::job_result_json(rd_at_sample(0.5, dem::RdAt::Preparation), prepared, dem::RunRecord{});
  EXPECT_EQ(jp.at("rd_at"), "prepared");
  EXPECT_FALSE(jp.contains("rd_attempts"));
  EXPECT_EQ(jp.at("rd_at_sigma3_percent").get<double>(), jp.at("rd").get<double>());

  // Deterministic, whatever the thread count.
  JobSpec two = spec;
  two.sample.threads = 2;
  const JobOutcome o2 = dem::run_job(two);
  EXPECT_EQ(o2.isotropic->porosity, o.isotropic->porosity);
  ASSERT_EQ(o2.rd_attempts.size(), o.rd_attempts.size());
  for (std::size_t k = 0; k < o.rd_attempts.size(); ++k) {
    EXPECT_EQ(o2.rd_attempts[k].target_rd, o.rd_attempts[k].target_rd);
    EXPECT_EQ(o2.rd_attempts[k].rd_at_sigma3, o.rd_attempts[k].rd_at_sigma3);
    EXPECT_EQ(o2.rd_attempts[k].steps, o.rd_attempts[k].steps);
  }
  EXPECT_LT(seconds_since(t0), 120.0);
}

// RD 0 % at sigma3 when even the loosest sample (prepared at RD 0 %) compresses denser: the job
// finishes with that one and says what it reached and why.
TEST(RdAtSigma3, AnRdOutOfReachFinishesWithTheClosestAndAWarning) {
  JobSpec spec = rd_at_sample(0.0, dem::RdAt::Sigma3);
  const JobOutcome o = dem::run_job(spec);
  ASSERT_FALSE(o.rd_attempts.empty());
  const dem::RdAttempt& last = o.rd_attempts.back();
  EXPECT_EQ(last.target_rd, 0.0);
  ASSERT_GT(last.rd_at_sigma3, dem::kRdAtSigma3Tolerance) << "no case for the test";
  EXPECT_EQ(*o.rd_at_sigma3(), last.rd_at_sigma3);
  const std::vector<std::string> w = o.warnings();
  ASSERT_EQ(w.size(), 1u);
  std::printf("warning: %s (%zu attempts)\n", w[0].c_str(), o.rd_attempts.size());
  char text[200];
  std::snprintf(text, sizeof text,
                "RD 0.0 %% at sigma3 = 20 kPa is out of reach: the loosest sample (prepared at RD 0 %%) reaches %.1f %%",
                100.0 * last.rd_at_sigma3);
  EXPECT_EQ(w[0], text);
  EXPECT_EQ(dem::job_result_json(spec, o, dem::RunRecord{}).at("warnings").at(0), w[0]);
}

// rd_at Sigma3 needs a job that prepares its sample: refused, naming the field, for the other kinds,
// a packing and a shared prepared sample.
TEST(RdAtSigma3, BadInputsNameTheField) {
  const auto refusal = [](auto change) {
    JobSpec s = small_triaxial(100, 0.5);
    s.rd_at = dem::RdAt::Sigma3;
    change(s);
    try {
      s.validate();
    } catch (const dem::InputError& e) {
      return std::vector<std::string>{e.field(), e.value(), e.what()};
    }
    return std::vector<std::string>{"accepted"};
  };
  EXPECT_EQ(refusal([](JobSpec&) {}).at(0), "accepted");
  EXPECT_EQ(refusal([](JobSpec& s) { s.kind = JobKind::Sample; }).at(0), "accepted");
  EXPECT_EQ(refusal([](JobSpec& s) { s.kind = JobKind::PorosityBounds; }),
            (std::vector<std::string>{"rd_at", "sigma3",
                                      "rd_at = sigma3: allowed prepared for a porosity-bounds job (sigma3 only for "
                                      "sample and triaxial jobs)"}));
  EXPECT_EQ(refusal([](JobSpec& s) { s.kind = JobKind::Preparation; }).at(0), "rd_at");
  EXPECT_EQ(refusal([](JobSpec& s) { s.packing = "0.5 0.5 0.5 0.1 -1\n"; }),
            (std::vector<std::string>{"rd_at", "sigma3",
                                      "rd_at = sigma3: allowed prepared with a packing (compressed as it is) (sigma3 "
                                      "only for a job that prepares its sample)"}));
  EXPECT_EQ(refusal([](JobSpec& s) {
              s.prepared_sample = "x";
              s.bounds = bounds_300();
            }).at(0),
            "rd_at");
  EXPECT_EQ(refusal([](JobSpec& s) { s.rd_at = static_cast<dem::RdAt>(7); }),
            (std::vector<std::string>{"rd_at", "7", "rd_at = 7: allowed prepared (0), sigma3 (1)"}));
  // and run_job refuses before any work
  JobSpec bounds = small_triaxial(100, 0.5);
  bounds.kind = JobKind::PorosityBounds;
  bounds.rd_at = dem::RdAt::Sigma3;
  EXPECT_THROW(dem::run_job(bounds), dem::InputError);
}

}  // namespace
