// Hostile inputs (issue 6): a table of bad job specs, each a mutation of one valid spec, through the
// server's request validation (validate_submission): every case must be refused with InvalidArgument
// and a message naming the field, and must leave its input as it was. The same for a few flags of
// demctl (validate_job_flags), and for a real dem-server: hostile SubmitJob calls answer
// INVALID_ARGUMENT and no job is stored (ListJobs is empty). Every wait is bounded; the server process
// is killed and reaped whatever happens (process_support.hpp).
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <iostream>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include <google/protobuf/util/message_differencer.h>

#include "calibrate_command.hpp"
#include "convert.hpp"
#include "dem/v1/dem.grpc.pb.h"
#include "grpc_status.hpp"
#include "job_flags.hpp"
#include "job_views.hpp"
#include "process_support.hpp"
#include "submission.hpp"

namespace fs = std::filesystem;
using dem::server::RequestError;
using dem::server::SubmissionLimits;
using dem::server::validate_submission;
using namespace std::chrono_literals;

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kHuge = 1e308;
constexpr std::int32_t kI32Max = std::numeric_limits<std::int32_t>::max();
constexpr std::int32_t kI32Min = std::numeric_limits<std::int32_t>::min();
constexpr std::int64_t kI64Max = std::numeric_limits<std::int64_t>::max();
constexpr std::int64_t kI64Min = std::numeric_limits<std::int64_t>::min();

/// A valid triaxial spec with given bounds (and a REFD path), one load cycle, 3R ang 1.3 (the paper's).
dem::v1::JobSpec valid_spec() {
  dem::JobSpec s;
  s.kind = dem::JobKind::Triaxial;
  s.sample.elements = 500;
  s.rd = 0.5;
  s.sigma3 = 100e3;
  dem::PorosityBounds b;
  b.n_min = 0.40;
  b.n_max = 0.47;
  b.steps = 1000;
  b.path.push_back({19.0, 0.47, 4.5, 1e3, 500});
  b.path.push_back({0.0, 0.40, 5.5, 1e3, 1000});
  s.bounds = b;
  s.triaxial.cycles.push_back({0.01, 0.5});
  return dem::wire::to_proto(s);
}

struct Case {
  std::string name;
  std::function<void(dem::v1::JobSpec&, std::string& sweep)> mutate;
  std::string field;  ///< must appear in the message
  SubmissionLimits limits{};
};

std::string num(double v) {
  if (std::isnan(v)) return "NaN";
  if (std::isinf(v)) return v > 0 ? "Inf" : "MinusInf";
  if (v == kHuge) return "Huge";
  std::string s = std::to_string(v);
  for (char& c : s)
    if (c == '-') c = 'M';
    else if (c == '.') c = 'p';
  return s;
}

void add_doubles(std::vector<Case>& cases, const std::string& name, const std::string& field,
                 std::function<void(dem::v1::JobSpec&, double)> set, const std::vector<double>& extra) {
  std::vector<double> values = {kNaN, kInf, -kInf};
  values.insert(values.end(), extra.begin(), extra.end());
  for (double v : values)
    cases.push_back({name + "_" + num(v), [set, v](dem::v1::JobSpec& s, std::string&) { set(s, v); }, field});
}

template <class T>
void add_integers(std::vector<Case>& cases, const std::string& name, const std::string& field,
                  std::function<void(dem::v1::JobSpec&, T)> set, const std::vector<T>& values) {
  for (T v : values) {
    std::string label = std::to_string(v);
    for (char& c : label)
      if (c == '-') c = 'M';
    cases.push_back({name + "_" + label, [set, v](dem::v1::JobSpec& s, std::string&) { set(s, v); }, field});
  }
}

// `spheres` free spheres of radius 0.01 on a lattice of spacing 0.05 in the unit box (no contact).
std::string packing_lines(int spheres) {
  std::string p = "# box 0 0 0 1 1 1\n";
  char line[96];
  for (int i = 0; i < spheres; ++i) {
    std::snprintf(line, sizeof line, "%.2f %.2f 0.5 0.01 -1\n", 0.05 + 0.05 * (i % 18), 0.05 + 0.05 * (i / 18 % 18));
    p += line;
  }
  return p;
}

std::vector<Case> hostile_cases() {
  using S = dem::v1::JobSpec;
  std::vector<Case> c;
  // Material.
  add_doubles(c, "EcPa", "material.contact_modulus", [](S& s, double v) { s.mutable_material()->set_contact_modulus_pa(v); },
              {-1.0, 0.0, kHuge});
  add_doubles(c, "Alpha", "material.stiffness_ratio", [](S& s, double v) { s.mutable_material()->set_stiffness_ratio(v); },
              {-1.0, 0.0, kHuge});
  add_doubles(c, "FrictionDeg", "material.friction_deg", [](S& s, double v) { s.mutable_material()->set_friction_deg(v); },
              {-1.0, 90.0, kHuge});
  add_doubles(c, "Density", "material.density", [](S& s, double v) { s.mutable_material()->set_density_kg_per_m3(v); },
              {-1.0, 0.0, kHuge});
  add_doubles(c, "Damping", "material.local_damping", [](S& s, double v) { s.mutable_material()->set_local_damping(v); },
              {-1.0, 1.0, kHuge});
  // SampleSpec.
  add_integers<std::int32_t>(c, "SpheresPerElement", "sample.spheres_per_element",
                             [](S& s, std::int32_t v) { s.mutable_sample()->set_spheres_per_element(v); },
                             {0, -1, 5, kI32Max, kI32Min});
  add_doubles(c, "Angularity", "sample.angularity", [](S& s, double v) { s.mutable_sample()->set_angularity(v); },
              {-1.0, 1.31, kHuge});
  add_integers<std::int32_t>(c, "Elements", "sample.elements",
                             [](S& s, std::int32_t v) { s.mutable_sample()->set_elements(v); },
                             {0, -1, kI32Min, kI32Max, 200'001});
  add_doubles(c, "RmaxRmin", "sample.rmax_over_rmin", [](S& s, double v) { s.mutable_sample()->set_rmax_over_rmin(v); },
              {-1.0, 0.0, 0.5, kHuge});
  add_doubles(c, "BoxVolume", "sample.box_volume", [](S& s, double v) { s.mutable_sample()->set_box_volume_m3(v); },
              {-1.0, 0.0, kHuge});
  // RefdParams.
  add_doubles(c, "Sigma0", "refd.sigma0", [](S& s, double v) { s.mutable_refd()->set_sigma0_pa(v); }, {-1.0, 0.0, kHuge});
  add_doubles(c, "GrowthRate", "refd.growth_rate", [](S& s, double v) { s.mutable_refd()->set_growth_rate(v); },
              {-1.0, 0.0, 0.5, kHuge});
  add_doubles(c, "RefdDamping", "refd.damping", [](S& s, double v) { s.mutable_refd()->set_damping(v); },
              {-0.5, 1.0, kHuge});
  add_doubles(c, "FrictionlessDamping", "refd.frictionless_damping",
              [](S& s, double v) { s.mutable_refd()->set_frictionless_damping(v); }, {-0.5, 1.0, kHuge});
  add_doubles(c, "FireTimeStepFactor", "refd.fire_time_step_factor",
              [](S& s, double v) { s.mutable_refd()->set_fire_time_step_factor(v); }, {-1.0, 0.5, 11.0, kHuge});
  add_doubles(c, "MaxStiffnessRatio", "refd.max_stiffness_ratio",
              [](S& s, double v) { s.mutable_refd()->set_max_stiffness_ratio(v); }, {-1.0, 50.0, kHuge});
  add_doubles(c, "RefdUnbalanced", "refd.unbalanced_max", [](S& s, double v) { s.mutable_refd()->set_unbalanced_max(v); },
              {-1.0, 0.0, 1.0, kHuge});
  add_doubles(c, "StressTolerance", "refd.stress_tolerance",
              [](S& s, double v) { s.mutable_refd()->set_stress_tolerance(v); }, {-1.0, 0.0, 1.0, kHuge});
  add_integers<std::int32_t>(c, "FrictionSteps", "refd.friction_steps",
                             [](S& s, std::int32_t v) { s.mutable_refd()->set_friction_steps(v); },
                             {0, -1, kI32Min, kI32Max});
  add_integers<std::int64_t>(c, "RefdMaxSteps", "refd.max_steps",
                             [](S& s, std::int64_t v) { s.mutable_refd()->set_max_steps(v); }, {0, -1, kI64Min, kI64Max});
  // rd, sigma3, bounds.
  add_doubles(c, "Rd", "rd", [](S& s, double v) { s.set_rd(v); }, {-1.0, 1.5, kHuge});
  add_doubles(c, "Sigma3", "sigma3", [](S& s, double v) { s.set_sigma3_pa(v); }, {-1.0, 0.0, 500.0, kHuge});
  add_doubles(c, "NMin", "bounds.n_min", [](S& s, double v) { s.mutable_bounds()->set_n_min(v); }, {-1.0, 1.0, kHuge});
  add_doubles(c, "NMax", "bounds.n_max", [](S& s, double v) { s.mutable_bounds()->set_n_max(v); },
              {-1.0, 0.0, 0.3, 1.0, kHuge});
  add_doubles(c, "PathFriction", "bounds.path[1].friction_deg",
              [](S& s, double v) { s.mutable_bounds()->mutable_path(1)->set_friction_deg(v); }, {-1.0, 90.0, kHuge});
  add_doubles(c, "PathPorosity", "bounds.path[0].porosity",
              [](S& s, double v) { s.mutable_bounds()->mutable_path(0)->set_porosity(v); }, {-1.0, 1.0, kHuge});
  add_doubles(c, "PathCoordination", "bounds.path[0].coordination",
              [](S& s, double v) { s.mutable_bounds()->mutable_path(0)->set_coordination(v); }, {-1.0});
  add_doubles(c, "PathMeanStress", "bounds.path[0].mean_stress_pa",
              [](S& s, double v) { s.mutable_bounds()->mutable_path(0)->set_mean_stress_pa(v); }, {-1.0});
  add_integers<std::int64_t>(c, "PathStep", "bounds.path[0].step",
                             [](S& s, std::int64_t v) { s.mutable_bounds()->mutable_path(0)->set_step(v); }, {-1, kI64Min});
  add_integers<std::int64_t>(c, "BoundsSteps", "bounds.steps",
                             [](S& s, std::int64_t v) { s.mutable_bounds()->set_steps(v); }, {-1, kI64Min});
  // IsotropicParams.
  add_doubles(c, "IsoTolerance", "isotropic.tolerance", [](S& s, double v) { s.mutable_isotropic()->set_tolerance(v); },
              {-1.0, 0.0, 1.0, kHuge});
  add_doubles(c, "IsoUnbalanced", "isotropic.unbalanced_max",
              [](S& s, double v) { s.mutable_isotropic()->set_unbalanced_max(v); }, {-1.0, 0.0, 1.0, kHuge});
  add_integers<std::int64_t>(c, "IsoMaxSteps", "isotropic.max_steps",
                             [](S& s, std::int64_t v) { s.mutable_isotropic()->set_max_steps(v); },
                             {0, -1, kI64Min, kI64Max});
  // TriaxialParams and LoadCycle.
  add_doubles(c, "StrainRate", "triaxial.strain_rate", [](S& s, double v) { s.mutable_triaxial()->set_strain_rate_per_s(v); },
              {-1.0, kHuge});
  add_doubles(c, "InertialNumber", "triaxial.inertial_number",
              [](S& s, double v) { s.mutable_triaxial()->set_inertial_number(v); }, {-1.0, 0.0, 0.5, kHuge});
  add_doubles(c, "FinalStrain", "triaxial.final_strain", [](S& s, double v) { s.mutable_triaxial()->set_final_strain(v); },
              {-1.0, 0.0, 0.95, kHuge});
  add_doubles(c, "SampleInterval", "triaxial.sample_interval",
              [](S& s, double v) { s.mutable_triaxial()->set_sample_interval(v); }, {-1.0, 0.0, kHuge});
  add_doubles(c, "InitialSampleInterval", "triaxial.initial_sample_interval",
              [](S& s, double v) { s.mutable_triaxial()->set_initial_sample_interval(v); }, {-1.0, 0.0, kHuge});
  add_doubles(c, "CycleAtStrain", "triaxial.cycles[0].at_strain",
              [](S& s, double v) { s.mutable_triaxial()->mutable_cycles(0)->set_at_strain(v); }, {-1.0, 0.0, kHuge});
  add_doubles(c, "CycleUnload", "triaxial.cycles[0].unload_to_fraction",
              [](S& s, double v) { s.mutable_triaxial()->mutable_cycles(0)->set_unload_to_fraction(v); },
              {-1.0, 1.0, kHuge});
  add_doubles(c, "SnapshotStrain", "triaxial.snapshot_strains[1]",
              [](S& s, double v) {
                s.mutable_triaxial()->add_snapshot_strains(0.0);
                s.mutable_triaxial()->add_snapshot_strains(v);
              },
              {-1.0, 0.0, 0.5, kHuge});  // negative, a repeat, above final_strain (0.2)
  add_doubles(c, "ServoGain", "triaxial.servo_gain", [](S& s, double v) { s.mutable_triaxial()->set_servo_gain(v); },
              {-1.0, 0.0, kHuge});
  add_doubles(c, "ServoIntegralGain", "triaxial.servo_integral_gain",
              [](S& s, double v) { s.mutable_triaxial()->set_servo_integral_gain(v); }, {-1.0, kHuge});
  // Enums.
  for (int k : {0, 99, -1, kI32Max})
    c.push_back({"Kind_" + std::string(k < 0 ? "M1" : std::to_string(k)),
                 [k](S& s, std::string&) { s.set_kind(static_cast<dem::v1::JobKind>(k)); }, "kind"});
  for (int k : {2, 99, -1})
    c.push_back({"RdAt_" + std::string(k < 0 ? "M1" : std::to_string(k)),
                 [k](S& s, std::string&) { s.set_rd_at(static_cast<dem::v1::RdAt>(k)); }, "rd_at"});
  c.push_back({"RdAtSigma3OnPorosityBoundsJob",
               [](S& s, std::string&) {
                 s.set_kind(dem::v1::JOB_KIND_POROSITY_BOUNDS);
                 s.clear_bounds();
                 s.set_bounds_given(false);
                 s.set_rd_at(dem::v1::RD_AT_SIGMA3);
               },
               "rd_at"});
  c.push_back({"BoundsOnPorosityBoundsJob",
               [](S& s, std::string&) {
                 s.set_kind(dem::v1::JOB_KIND_POROSITY_BOUNDS);
                 s.mutable_bounds()->set_n_min(kNaN);
               },
               "bounds"});
  c.push_back({"PackingLongExtraField",
               [](S& s, std::string&) { s.set_packing("0.5 0.5 0.5 0.1 -1 " + std::string(1 << 20, 'x') + "\n"); },
               "extra field"});
  // Counts.
  c.push_back({"TooManyCycles",
               [](S& s, std::string&) {
                 s.mutable_triaxial()->clear_cycles();
                 for (int i = 0; i < 101; ++i) {
                   dem::v1::LoadCycle* lc = s.mutable_triaxial()->add_cycles();
                   lc->set_at_strain(0.001 * (i + 1));
                   lc->set_unload_to_fraction(0.5);
                 }
               },
               "triaxial.cycles"});
  c.push_back({"TooManySnapshots",
               [](S& s, std::string&) {
                 for (int i = 0; i < 1001; ++i) s.mutable_triaxial()->add_snapshot_strains(1e-4 * i);
               },
               "triaxial.snapshot_strains"});
  c.push_back({"SnapshotsOnASampleJob",
               [](S& s, std::string&) {
                 s.set_kind(dem::v1::JOB_KIND_SAMPLE);
                 s.mutable_triaxial()->add_snapshot_strains(0.0);
               },
               "snapshot_strains"});
  c.push_back({"TooLongPath",
               [](S& s, std::string&) {
                 for (int i = 0; i < 10'001; ++i) *s.mutable_bounds()->add_path() = s.bounds().path(0);
               },
               "bounds.path"});
  // Strings.
  const auto sweep = [&c](const std::string& name, std::string value) {
    c.push_back({name, [value](S&, std::string& sw) { sw = value; }, "sweep"});
  };
  sweep("SweepBadCharacters", "my sweep!");
  sweep("SweepSlash", "../etc");
  sweep("SweepNewline", "a\nb");
  sweep("SweepNul", std::string("a\0b", 3));
  sweep("SweepTooLong", std::string(65, 'a'));
  sweep("SweepOneMegabyte", std::string(1 << 20, 'x'));
  c.push_back({"PackingNameOneMegabyte", [](S& s, std::string&) { s.set_packing_name(std::string(1 << 20, 'p')); },
               "packing_name"});
  c.push_back({"PackingNameControl", [](S& s, std::string&) { s.set_packing_name("a\x01\x1b[2J"); }, "packing_name"});
  c.push_back({"PackingNameWithoutPacking", [](S& s, std::string&) { s.clear_packing(); s.set_packing_name("p.txt"); },
               "packing_name"});
  c.push_back({"PackingGarbageFewMegabytes",
               [](S& s, std::string&) {
                 std::string g;
                 for (std::uint32_t x = 12345; g.size() < (3u << 20);) {
                   x = x * 1664525u + 1013904223u;
                   g += static_cast<char>('!' + (x >> 24) % 90);
                   if ((x & 0xff) == 0) g += '\n';
                 }
                 s.set_packing(g);
               },
               "packing"});
  c.push_back({"PackingAboveServerLimit", [](S& s, std::string&) { s.set_packing(std::string((64 << 20) + 1, '#')); },
               "packing"});
  c.push_back({"PackingOnlyComments", [](S& s, std::string&) { s.set_packing("# nothing\n# box 0 0 0 1 1 1\n"); },
               "packing"});
  c.push_back({"PackingNaNRadius", [](S& s, std::string&) { s.set_packing("0.5 0.5 0.5 nan -1\n"); }, "packing"});
  c.push_back({"PackingHugeExponent", [](S& s, std::string&) { s.set_packing("0.5 0.5 1e400 0.1 -1\n"); }, "packing"});
  c.push_back({"PackingInfiniteBox",
               [](S& s, std::string&) { s.set_packing("# box -1e308 -1e308 -1e308 1e308 1e308 1e308\n0 0 0 1 -1\n"); },
               "box"});
  c.push_back({"PackingClumpBelowMinusOne", [](S& s, std::string&) { s.set_packing("0.5 0.5 0.5 0.1 -2\n"); },
               "clumpId"});
  // Physically placed (issue 23): 27 spheres at one centre ran 5 million steps; a sphere at 1e308
  // failed on the worker; one of radius 3 in a unit box succeeded.
  c.push_back({"PackingSpheresAtOneCentre",
               [](S& s, std::string&) {
                 std::string p;
                 for (int i = 0; i < 27; ++i) p += "0.5 0.5 0.5 0.01 -1\n";
                 s.set_packing(p);
               },
               "lines 1 and 2: spheres of two elements overlap by 0.02 m, 200 % of the smaller radius: allowed 10 %"});
  c.push_back({"PackingSphereFarOutsideTheBox",
               [](S& s, std::string&) { s.set_packing("0.5 0.5 0.5 0.01 -1\n1e308 0.5 0.5 0.01 -1\n"); },
               "line 2: sphere at (1e+308, 0.5, 0.5) of radius 0.01 reaches 1e+308 m outside the box [0, 1] in x"});
  c.push_back({"PackingSphereLargerThanTheBox", [](S& s, std::string&) { s.set_packing("0.5 0.5 0.5 3 -1\n"); },
               "line 1: sphere at (0.5, 0.5, 0.5) of radius 3 reaches 2.5 m outside the box [0, 1] in x"});
  c.push_back({"PackingClumpApart",
               [](S& s, std::string&) { s.set_packing("# box 0 0 0 1 1 1\n0.2 0.5 0.5 0.05 7\n0.8 0.5 0.5 0.05 7\n"); },
               "line 3: sphere of clump 7 is apart from the clump's sphere on line 2"});
  c.push_back({"PackingForSampleJob",
               [](S& s, std::string&) {
                 s.set_kind(dem::v1::JOB_KIND_SAMPLE);
                 s.set_packing(packing_lines(2));
               },
               "packing"});
  Case over{"PackingElementsAboveServerLimit",
            [](S& s, std::string&) { s.set_packing(packing_lines(11)); }, "packing elements"};
  over.limits.max_elements = 10;
  c.push_back(over);
  Case elements{"ElementsAboveOperatorLimit", [](S& s, std::string&) { s.mutable_sample()->set_elements(1001); },
                "--max-elements"};
  elements.limits.max_elements = 1000;
  c.push_back(elements);
  return c;
}

// ---------------------------------------------------------------------------------------------------
// validate_submission, in-process.

TEST(HostileInputs, ValidSpecIsAccepted) {
  EXPECT_NO_THROW(validate_submission(valid_spec(), "", SubmissionLimits{}));
  EXPECT_NO_THROW(validate_submission(valid_spec(), "sweep-1.a_b", SubmissionLimits{}));
  dem::v1::JobSpec p = valid_spec();
  p.set_packing(packing_lines(3));
  p.set_packing_name("p.txt");
  EXPECT_NO_THROW(validate_submission(p, "", SubmissionLimits{}));
}

TEST(HostileInputs, EveryCaseIsRefusedNamingTheField) {
  const std::vector<Case> cases = hostile_cases();
  ASSERT_GE(cases.size(), 200u);
  std::printf("%zu hostile cases\n", cases.size());
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    dem::v1::JobSpec spec = valid_spec();
    std::string sweep;
    c.mutate(spec, sweep);
    const std::string before = spec.SerializeAsString() + '\0' + sweep;
    try {
      validate_submission(spec, sweep, c.limits);
      ADD_FAILURE() << c.name << ": accepted";
    } catch (const RequestError& e) {
      EXPECT_EQ(e.code(), RequestError::Code::InvalidArgument) << c.name << ": " << e.what();
      const std::string msg = e.what();
      EXPECT_NE(msg.find(c.field), std::string::npos) << c.name << ": \"" << c.field << "\" not in: " << msg;
      EXPECT_NE(msg.find("allowed"), std::string::npos) << c.name << ": no allowed range in: " << msg;
      EXPECT_LT(msg.size(), 1000u) << c.name << ": message of " << msg.size() << " bytes";
    } catch (const std::exception& e) {
      ADD_FAILURE() << c.name << ": not a RequestError: " << e.what();
    }
    EXPECT_EQ(spec.SerializeAsString() + '\0' + sweep, before) << c.name << ": input changed";
  }
}

TEST(HostileInputs, RefusedMessageNamesTheValue) {
  dem::v1::JobSpec spec = valid_spec();
  spec.set_rd(kNaN);
  try {
    validate_submission(spec, "", SubmissionLimits{});
    FAIL() << "accepted";
  } catch (const RequestError& e) {
    EXPECT_EQ(std::string(e.what()), "rd = nan: allowed [0, 1] (fraction)");
  }
  spec = valid_spec();
  spec.mutable_material()->set_contact_modulus_pa(-kInf);
  try {
    validate_submission(spec, "", SubmissionLimits{});
    FAIL() << "accepted";
  } catch (const RequestError& e) {
    EXPECT_EQ(std::string(e.what()).rfind("material.contact_modulus_pa = -inf: allowed ", 0), 0u) << e.what();
  }
}

// ---------------------------------------------------------------------------------------------------
// demctl's flags (client/job_flags).

/// "0.1:0.5,0.2:0.5,...": n increasing load cycles below the default final strain (20 %).
std::string many_cycles(int n) {
  std::string s;
  for (int i = 1; i <= n; ++i) s += (i > 1 ? "," : "") + std::to_string(0.1 * i) + ":0.5";
  return s;
}

// A refusal of one field carries it as data (RequestError::violation, sent in the status details):
// the message is "FIELD = VALUE: allowed ALLOWED" or core's own words naming the same field.
TEST(HostileInputs, RefusalsOfOneFieldCarryItAsData) {
  int with_violation = 0;
  for (const Case& c : hostile_cases()) {
    SCOPED_TRACE(c.name);
    dem::v1::JobSpec spec = valid_spec();
    std::string sweep;
    c.mutate(spec, sweep);
    try {
      validate_submission(spec, sweep, c.limits);
    } catch (const RequestError& e) {
      if (!e.violation()) continue;
      ++with_violation;
      const dem::server::FieldViolation& v = *e.violation();
      const std::string msg = e.what();
      EXPECT_NE(msg.find(v.field), std::string::npos) << msg;
      EXPECT_FALSE(v.allowed.empty()) << msg;
      // The crossing rule has core's own words (InputError's message form); the rest say the range as it is.
      if (v.field != dem::JobSpec::kCrossingField) EXPECT_NE(msg.find(v.allowed), std::string::npos) << msg;
      // The status the client gets: the same message, and the field in its details.
      const grpc::Status st = dem::server::refusal_status(grpc::StatusCode::INVALID_ARGUMENT, e);
      EXPECT_EQ(st.error_message(), msg);
      dem::v1::ErrorStatus details;
      ASSERT_TRUE(details.ParseFromString(st.error_details()));
      EXPECT_EQ(details.code(), grpc::StatusCode::INVALID_ARGUMENT);
      EXPECT_EQ(details.message(), msg);
      ASSERT_EQ(details.details_size(), 1);
      dem::v1::FieldViolation wire;
      ASSERT_TRUE(details.details(0).UnpackTo(&wire));
      EXPECT_EQ(details.details(0).type_url(), "type.googleapis.com/dem.v1.FieldViolation");
      EXPECT_EQ(wire.field(), v.field);
      EXPECT_EQ(wire.value(), v.value);
      EXPECT_EQ(wire.allowed(), v.allowed);
    }
  }
  // Core's checks (JobSpec::validate) and the sweep name: nearly every case.
  EXPECT_GE(with_violation, 150);
}

// The defaults in one place: GetDefaults sends what demctl's flags default to, for every kind a user
// submits, and for a campaign (`demctl calibrate --experiment NAME`).
TEST(HostileInputs, GetDefaultsAreDemctlsDefaults) {
  using google::protobuf::util::MessageDifferencer;
  for (dem::JobKind kind : {dem::JobKind::PorosityBounds, dem::JobKind::Sample, dem::JobKind::Triaxial}) {
    SCOPED_TRACE(dem::job_kind_name(kind));
    CLI::App app;
    demctl::JobFlagSet flags(&app, kind, false);
    std::vector<std::string> argv;
    if (kind != dem::JobKind::PorosityBounds) argv = {"200", "--sigma3", "73", "--rd"};  // reversed
    ASSERT_NO_THROW(app.parse(argv));
    const demctl::JobOptions o = demctl::validate_job_flags(kind, flags.texts(), "submit");
    dem::v1::JobSpec demctl_spec = dem::wire::to_proto(o.spec);
    dem::v1::JobSpec defaults = dem::server::defaults_view(dem::wire::to_proto(kind)).job();
    EXPECT_EQ(defaults.rd(), 0.0);
    EXPECT_EQ(defaults.sigma3_pa(), 0.0);
    if (kind != dem::JobKind::PorosityBounds) {
      defaults.set_rd(0.73);
      defaults.set_sigma3_pa(200e3);
    }
    EXPECT_TRUE(MessageDifferencer::Equals(demctl_spec, defaults))
        << "demctl: " << demctl_spec.DebugString() << "GetDefaults: " << defaults.DebugString();
  }
  CLI::App app{"t", "demctl"};
  CLI::App* sub = app.add_subcommand("calibrate");
  demctl::CalibrateFlags flags(sub);
  std::vector<std::string> argv = {"x", "--experiment", "calibrate"};  // reversed
  ASSERT_NO_THROW(app.parse(argv));
  dem::v1::CampaignSpec demctl_campaign = flags.options("calibrate").spec;
  dem::v1::CampaignSpec defaults = dem::server::defaults_view(dem::v1::JOB_KIND_TRIAXIAL).campaign();
  EXPECT_EQ(defaults.experiment(), "");
  defaults.set_experiment("x");
  EXPECT_TRUE(MessageDifferencer::Equals(demctl_campaign, defaults))
      << "demctl: " << demctl_campaign.DebugString() << "GetDefaults: " << defaults.DebugString();
  for (dem::v1::JobKind bad : {dem::v1::JOB_KIND_UNSPECIFIED, dem::v1::JOB_KIND_PREPARATION, static_cast<dem::v1::JobKind>(9)}) {
    try {
      dem::server::defaults_view(bad);
      ADD_FAILURE() << bad << " accepted";
    } catch (const RequestError& e) {
      ASSERT_TRUE(e.violation());
      EXPECT_EQ(e.violation()->field, "kind");
    }
  }
}

struct FlagCase {
  std::vector<std::string> args;
  std::string flag;
};

TEST(HostileInputs, DemctlFlagsAreRefusedNamingTheFlag) {
  const std::vector<FlagCase> cases = {
      {{"--rd", "nan"}, "--rd"},
      {{"--rd", "inf"}, "--rd"},
      {{"--rd", "-inf"}, "--rd"},
      {{"--rd", "1e308"}, "--rd"},
      {{"--rd", "1e400"}, "--rd"},
      {{"--sigma3", "inf"}, "--sigma3"},
      {{"--sigma3", "nan"}, "--sigma3"},
      {{"--sigma3", "1e308"}, "--sigma3"},
      {{"--sigma0", "1e308"}, "--sigma0"},
      {{"--elements", "99999999999"}, "--elements"},
      {{"--elements", "-1"}, "--elements"},
      {{"--elements", "1e3"}, "--elements"},
      {{"--ec", "1e308"}, "--ec"},
      {{"--ec", "nan"}, "--ec"},
      {{"--alpha", "1e308"}, "--alpha"},
      {{"--density", "1e308"}, "--density"},
      {{"--phi", "inf"}, "--phi"},
      {{"--damping", "nan"}, "--damping"},
      {{"--ang", "1e308"}, "--ang"},
      {{"--ang", "nan"}, "--ang"},
      {{"--rmax-rmin", "1e308"}, "--rmax-rmin"},
      {{"--growth-rate", "1e308"}, "--growth-rate"},
      {{"--seed", "-1"}, "--seed"},
      {{"--seed", "18446744073709551616"}, "--seed"},
      {{"--n-min", "nan", "--n-max", "0.5"}, "--n-min"},
      {{"--n-min", "0.4", "--n-max", "inf"}, "--n-max"},
      {{"--final-strain", "nan"}, "--final-strain"},
      {{"--strain-rate", "1e308"}, "--strain-rate"},
      {{"--strain-rate", "nan"}, "--strain-rate"},
      {{"--cycles", "1:nan"}, "--cycles"},
      {{"--cycles", std::string(2000, ',')}, "--cycles"},
      {{"--cycles", many_cycles(101)}, "--cycles"},
  };
  for (const FlagCase& c : cases) {
    std::string label;
    for (const std::string& a : c.args) label += a.substr(0, 30) + " ";
    SCOPED_TRACE(label);
    CLI::App app;
    demctl::JobFlagSet flags(&app, dem::JobKind::Triaxial, false);
    std::vector<std::string> argv = {"--rd", "50", "--sigma3", "100"};
    for (std::size_t i = 0; i + 1 < c.args.size(); i += 2) {
      auto at = std::find(argv.begin(), argv.end(), c.args[i]);
      if (at != argv.end()) {
        *(at + 1) = c.args[i + 1];
      } else {
        argv.push_back(c.args[i]);
        argv.push_back(c.args[i + 1]);
      }
    }
    std::vector<std::string> reversed(argv.rbegin(), argv.rend());  // CLI11 parses a reversed vector
    ASSERT_NO_THROW(app.parse(reversed));
    try {
      demctl::validate_job_flags(dem::JobKind::Triaxial, flags.texts(), "submit triaxial");
      ADD_FAILURE() << label << ": accepted";
    } catch (const demctl::UsageError& e) {
      EXPECT_EQ(std::string(e.what()).rfind(c.flag, 0), 0u) << label << ": " << e.what();
    }
  }
}

// ---------------------------------------------------------------------------------------------------
// A real dem-server: a refused SubmitJob changes nothing.

class HostileServer : public ::testing::Test {
 protected:
  void SetUp() override {
    char tmpl[] = "/tmp/dem-hostile-XXXXXX";
    ASSERT_NE(::mkdtemp(tmpl), nullptr);
    root_ = tmpl;
    const fs::path out = root_ / "server.out";
    server_ = test_support::Process(
        {DEM_SERVER_PATH, "--listen", "127.0.0.1:0", "--db", (root_ / "dem.db").string()}, out, root_ / "server.err");
    const std::string prefix = "dem-server listening on ";
    const bool up = test_support::poll_until(
        [&] { return test_support::read_text(out).find('\n') != std::string::npos || server_.exited(); }, 30s);
    const std::string line = test_support::read_text(out);
    ASSERT_TRUE(up && line.rfind(prefix, 0) == 0) << "dem-server did not start: " << line << server_.err();
    address_ = line.substr(prefix.size(), line.find('\n') - prefix.size());
    stub_ = dem::v1::JobService::NewStub(grpc::CreateChannel(address_, grpc::InsecureChannelCredentials()));
  }
  void TearDown() override {
    if (HasFailure()) std::cerr << "logs of the test's processes:\n" << test_support::logs_of(root_);
    stub_.reset();
    server_.signal(SIGTERM);
    server_.wait_or_kill(20s);
    std::error_code ec;
    fs::remove_all(root_, ec);
  }
  static void deadline(grpc::ClientContext& ctx, std::chrono::seconds s = 20s) {
    ctx.set_deadline(std::chrono::system_clock::now() + s);
  }
  int job_count() {
    grpc::ClientContext ctx;
    deadline(ctx);
    dem::v1::ListJobsRequest req;
    dem::v1::ListJobsResponse resp;
    const grpc::Status st = stub_->ListJobs(&ctx, req, &resp);
    EXPECT_TRUE(st.ok()) << st.error_message();
    return resp.jobs_size();
  }
  dem::v1::Job get_job(std::int64_t id) {
    grpc::ClientContext ctx;
    deadline(ctx);
    dem::v1::GetJobRequest req;
    req.set_id(id);
    dem::v1::Job job;
    const grpc::Status st = stub_->GetJob(&ctx, req, &job);
    EXPECT_TRUE(st.ok()) << st.error_message();
    return job;
  }
  /// A fake worker's stub and the job it leased (waits up to 5 s for one).
  std::unique_ptr<dem::v1::WorkerService::Stub> fake_worker(dem::v1::LeaseResponse& lease) {
    auto worker = dem::v1::WorkerService::NewStub(grpc::CreateChannel(address_, grpc::InsecureChannelCredentials()));
    grpc::ClientContext ctx;
    deadline(ctx);
    dem::v1::LeaseRequest req;
    req.set_worker("fake-worker");
    req.set_threads(1);
    req.set_wait_ms(5000);
    const grpc::Status st = worker->Lease(&ctx, req, &lease);
    EXPECT_TRUE(st.ok()) << st.error_message();
    return worker;
  }

  fs::path root_;
  std::string address_;
  test_support::Process server_;
  std::unique_ptr<dem::v1::JobService::Stub> stub_;
};

TEST_F(HostileServer, RefusedSubmitJobStoresNothing) {
  ASSERT_EQ(job_count(), 0);
  int sent = 0;
  for (const Case& c : hostile_cases()) {
    // The server runs with its default limits; the cases of other limits are for the table above.
    if (c.limits.max_elements != SubmissionLimits{}.max_elements) continue;
    dem::v1::SubmitJobRequest req;
    *req.mutable_spec() = valid_spec();
    std::string sweep;
    c.mutate(*req.mutable_spec(), sweep);
    if (req.spec().ByteSizeLong() > (8u << 20)) continue;  // the 64 MiB packing: in-process only
    // proto3 strings must be UTF-8 on the wire; the NUL and control-character cases still are.
    req.set_sweep(sweep);
    grpc::ClientContext ctx;
    deadline(ctx);
    dem::v1::SubmitJobResponse resp;
    const grpc::Status st = stub_->SubmitJob(&ctx, req, &resp);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << c.name << ": " << st.error_message();
    EXPECT_NE(st.error_message().find(c.field), std::string::npos) << c.name << ": " << st.error_message();
    ++sent;
  }
  EXPECT_GE(sent, 200);
  EXPECT_EQ(job_count(), 0);
  // The server is still up and accepts a valid job afterwards (so the zero above is not a dead server).
  dem::v1::SubmitJobRequest ok;
  *ok.mutable_spec() = valid_spec();
  grpc::ClientContext ctx;
  deadline(ctx);
  dem::v1::SubmitJobResponse resp;
  const grpc::Status st = stub_->SubmitJob(&ctx, ok, &resp);
  EXPECT_TRUE(st.ok()) << st.error_message();
  EXPECT_EQ(job_count(), 1);
}

// Over the wire: the refusal's field, value and allowed range in the status details (what the Python
// client reads), the message unchanged; GetDefaults answers.
TEST_F(HostileServer, RefusalDetailsAndDefaultsOverTheWire) {
  dem::v1::SubmitJobRequest req;
  *req.mutable_spec() = valid_spec();
  req.mutable_spec()->set_rd(1.2);
  grpc::ClientContext ctx;
  deadline(ctx);
  dem::v1::SubmitJobResponse resp;
  const grpc::Status st = stub_->SubmitJob(&ctx, req, &resp);
  ASSERT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << st.error_message();
  dem::v1::ErrorStatus details;
  ASSERT_TRUE(details.ParseFromString(st.error_details())) << "no status details";
  ASSERT_EQ(details.details_size(), 1);
  dem::v1::FieldViolation v;
  ASSERT_TRUE(details.details(0).UnpackTo(&v));
  EXPECT_EQ(v.field(), "rd");
  EXPECT_EQ(v.value(), "1.2");
  EXPECT_EQ(st.error_message(), "rd = 1.2: allowed " + v.allowed());
  EXPECT_EQ(details.message(), st.error_message());

  grpc::ClientContext dctx;
  deadline(dctx);
  dem::v1::GetDefaultsRequest dreq;
  dreq.set_kind(dem::v1::JOB_KIND_TRIAXIAL);
  dem::v1::Defaults d;
  const grpc::Status ds = stub_->GetDefaults(&dctx, dreq, &d);
  ASSERT_TRUE(ds.ok()) << ds.error_message();
  EXPECT_EQ(d.job().kind(), dem::v1::JOB_KIND_TRIAXIAL);
  EXPECT_EQ(d.job().sample().elements(), dem::SampleSpec{}.elements);
  EXPECT_DOUBLE_EQ(d.job().triaxial().final_strain(), dem::TriaxialParams{}.final_strain);
  EXPECT_EQ(d.campaign().base().sample().spheres_per_element(), 2);
  EXPECT_EQ(d.campaign().settings().budget(), 24);

  // validate_only: checked as a submission, nothing stored.
  dem::v1::SubmitJobRequest check;
  *check.mutable_spec() = valid_spec();
  check.set_validate_only(true);
  grpc::ClientContext vctx;
  deadline(vctx);
  dem::v1::SubmitJobResponse vresp;
  const grpc::Status vs = stub_->SubmitJob(&vctx, check, &vresp);
  EXPECT_TRUE(vs.ok()) << vs.error_message();
  EXPECT_FALSE(vresp.has_job());
  check.mutable_spec()->set_sigma3_pa(-1.0);
  grpc::ClientContext bctx;
  deadline(bctx);
  EXPECT_EQ(stub_->SubmitJob(&bctx, check, &vresp).error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(job_count(), 0);
}

// A fake worker over real gRPC: a porosity-bounds result with n_min = NaN is refused naming the
// field, the bounds job and the jobs waiting for it fail with the reason, and the next job of the
// same material waits for a new bounds job instead of taking the refused result from the cache.
TEST_F(HostileServer, AWorkersBadResultIsRefusedAndNotCached) {
  dem::JobSpec t;
  t.kind = dem::JobKind::Triaxial;
  t.sample.elements = 500;
  t.rd = 0.5;
  t.sigma3 = 100e3;
  dem::v1::SubmitJobRequest sub;
  *sub.mutable_spec() = dem::wire::to_proto(t);
  const auto submit = [&] {
    grpc::ClientContext ctx;
    deadline(ctx);
    dem::v1::SubmitJobResponse resp;
    const grpc::Status st = stub_->SubmitJob(&ctx, sub, &resp);
    EXPECT_TRUE(st.ok()) << st.error_message();
    return resp.job();
  };
  const dem::v1::Job first = submit();  // waits for its sample, which waits for the bounds
  const std::int64_t bounds_id = get_job(first.depends_on()).depends_on();
  ASSERT_GT(bounds_id, 0);

  dem::v1::LeaseResponse lease;
  const auto worker = fake_worker(lease);
  ASSERT_EQ(lease.job().id(), bounds_id);
  {
    grpc::ClientContext ctx;
    deadline(ctx);
    dem::v1::CompleteRequest req;
    req.set_lease_id(lease.lease_id());
    req.set_job_id(bounds_id);
    req.set_result_json("{}");
    req.mutable_bounds()->set_n_min(std::nan(""));
    req.mutable_bounds()->set_n_max(-5.0);
    dem::v1::CompleteResponse resp;
    const grpc::Status st = worker->Complete(&ctx, req, &resp);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << st.error_message();
    EXPECT_NE(st.error_message().find("bounds.n_min = nan"), std::string::npos) << st.error_message();
  }
  const dem::v1::Job refused = get_job(bounds_id);
  EXPECT_EQ(refused.state(), dem::v1::JOB_STATE_FAILED);
  EXPECT_NE(refused.error().find("the worker's result was refused: bounds.n_min = nan"), std::string::npos)
      << refused.error();
  EXPECT_EQ(get_job(first.id()).state(), dem::v1::JOB_STATE_FAILED);

  const dem::v1::Job second = submit();
  const dem::v1::Job sample = get_job(second.depends_on());
  EXPECT_EQ(sample.state(), dem::v1::JOB_STATE_WAITING);  // for bounds: none cached
  ASSERT_GT(sample.depends_on(), 0);
  EXPECT_NE(sample.depends_on(), bounds_id);
  EXPECT_EQ(get_job(sample.depends_on()).state(), dem::v1::JOB_STATE_QUEUED);
}

// A worker's Report is checked like user input (issue 23): a progress stage with terminal escapes
// (it would reach `demctl jobs`, the log and the dashboard) is refused over gRPC, the attempt and the
// job waiting for it fail with the reason, and the refusal does not echo the text.
TEST_F(HostileServer, AWorkersBadReportIsRefusedAndFailsTheJob) {
  dem::JobSpec t;
  t.kind = dem::JobKind::Triaxial;
  t.sample.elements = 500;
  t.rd = 0.5;
  t.sigma3 = 100e3;
  t.bounds = dem::PorosityBounds{};
  t.bounds->n_min = 0.45;
  t.bounds->n_max = 0.55;
  t.bounds_given = true;
  dem::v1::SubmitJobRequest sub;
  *sub.mutable_spec() = dem::wire::to_proto(t);
  dem::v1::SubmitJobResponse submitted;
  {
    grpc::ClientContext ctx;
    deadline(ctx);
    const grpc::Status st = stub_->SubmitJob(&ctx, sub, &submitted);
    ASSERT_TRUE(st.ok()) << st.error_message();
  }
  dem::v1::LeaseResponse lease;
  const auto worker = fake_worker(lease);
  ASSERT_GT(lease.job().id(), 0);
  const std::string escape = "sample\x1b]0;pwned\x07\nfake log line";
  {
    grpc::ClientContext ctx;
    deadline(ctx);
    auto stream = worker->Report(&ctx);
    dem::v1::ReportRequest req;
    req.set_lease_id(lease.lease_id());
    req.set_job_id(lease.job().id());
    req.mutable_progress()->set_stage(escape);
    stream->Write(req);
    stream->WritesDone();
    dem::v1::ReportResponse resp;
    while (stream->Read(&resp)) {
    }
    const grpc::Status st = stream->Finish();
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << st.error_message();
    EXPECT_NE(st.error_message().find("progress.stage = 30 bytes with control characters"), std::string::npos)
        << st.error_message();
    EXPECT_EQ(st.error_message().find("pwned"), std::string::npos) << "the text is not echoed";
  }
  const dem::v1::Job refused = get_job(lease.job().id());
  EXPECT_EQ(refused.state(), dem::v1::JOB_STATE_FAILED);
  EXPECT_NE(refused.error().find("the worker's report was refused: progress.stage"), std::string::npos)
      << refused.error();
  EXPECT_EQ(refused.progress().stage().find("pwned"), std::string::npos);
  EXPECT_EQ(get_job(submitted.job().id()).state(), dem::v1::JOB_STATE_FAILED);
}

// A worker name of 10 kB with an ESC and a newline (it used to reach the server log raw, splitting
// the line, and `demctl jobs`): Lease refuses it naming the field and its size, without echoing it,
// and nothing of it reaches the server's log; an empty name is refused too; the job stays queued.
TEST_F(HostileServer, AWorkerNameWithControlCharactersIsRefusedAndNotLogged) {
  dem::v1::SubmitJobRequest sub;
  *sub.mutable_spec() = valid_spec();
  {
    grpc::ClientContext ctx;
    deadline(ctx);
    dem::v1::SubmitJobResponse resp;
    ASSERT_TRUE(stub_->SubmitJob(&ctx, sub, &resp).ok());
  }
  auto worker = dem::v1::WorkerService::NewStub(grpc::CreateChannel(address_, grpc::InsecureChannelCredentials()));
  const auto lease_as = [&](const std::string& name) {
    grpc::ClientContext ctx;
    deadline(ctx);
    dem::v1::LeaseRequest req;
    req.set_worker(name);
    req.set_threads(1);
    req.set_wait_ms(0);
    dem::v1::LeaseResponse resp;
    const grpc::Status st = worker->Lease(&ctx, req, &resp);
    EXPECT_EQ(resp.job().id(), 0) << "leased to a refused name";
    return st;
  };
  const std::string hostile = "w\x1b[31m\nFAKE LOG LINE " + std::string(10'000, 'n');
  grpc::Status st = lease_as(hostile);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << st.error_message();
  EXPECT_NE(st.error_message().find("worker = 10021 bytes with control characters: allowed at most 200 bytes"), std::string::npos) << st.error_message();
  EXPECT_LT(st.error_message().size(), 200u);
  EXPECT_EQ(st.error_message().find("FAKE"), std::string::npos) << "the name is not echoed";
  st = lease_as("");
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(st.error_message().find("worker: empty"), std::string::npos) << st.error_message();
  EXPECT_EQ(job_count(), 1);
  server_.signal(SIGTERM);
  server_.wait_or_kill(20s);
  const std::string log = test_support::read_text(root_ / "server.err") + test_support::read_text(root_ / "server.out");
  EXPECT_EQ(log.find("FAKE LOG LINE"), std::string::npos) << log;
  EXPECT_EQ(log.find('\x1b'), std::string::npos);
}

// ListJobs with an unknown state or kind is refused (it used to return no jobs), and a 10 kB page
// token with an ESC comes back bounded and escaped: INVALID_ARGUMENT that fits the client's metadata
// limit (it used to arrive as RESOURCE_EXHAUSTED), without the ESC.
TEST_F(HostileServer, ListJobsRefusesUnknownEnumsAndBoundsItsEcho) {
  const auto list = [&](const dem::v1::ListJobsRequest& req) {
    grpc::ClientContext ctx;
    deadline(ctx);
    dem::v1::ListJobsResponse resp;
    return stub_->ListJobs(&ctx, req, &resp);
  };
  dem::v1::ListJobsRequest req;
  req.set_state(static_cast<dem::v1::JobState>(99));
  grpc::Status st = list(req);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(st.error_message(), "state = 99: allowed 0 (every state) or a JobState");
  req = {};
  req.set_kind(static_cast<dem::v1::JobKind>(99));
  st = list(req);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(st.error_message(), "kind = 99: allowed 0 (every kind) or a JobKind");
  req = {};
  req.set_page_token("\x1b]0;x\x07" + std::string(10'000, '7'));
  st = list(req);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << st.error_message().size() << " bytes";
  EXPECT_LT(st.error_message().size(), 160u);
  EXPECT_NE(st.error_message().find("(10006 bytes): not a token from ListJobs"), std::string::npos)
      << st.error_message();
  EXPECT_EQ(st.error_message().find('\x1b'), std::string::npos);
}

}  // namespace
