// Sample preparation (paper 2.3, 2.4): eq. 8 and its inverse, input checks, random generation, REFD
// porosity bounds, a sample at a target relative density and isotropic compression.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <cstdlib>
#include <stdexcept>
#include <random>
#include <string>
#include <utility>

#include "dem/placement.hpp"
#include "dem/sample_preparation.hpp"
#include "test_support.hpp"

namespace dem {
namespace {

template <class F>
std::string error_of(F&& f) {
  return test::message_of<std::invalid_argument>(std::forward<F>(f));
}

// ---- eq. 8 ----

TEST(RelativeDensity, PaperTable2) {
  // Table 2: 2R n_max 0.504, n_min 0.427, n_0 0.472 at RD 47%; 3R 0.550 / 0.479, n_0 0.519. The
  // paper gives three digits, so the inverse must agree within 0.002.
  const double n2 = porosity_at_relative_density(0.47, 0.427, 0.504);
  const double n3 = porosity_at_relative_density(0.47, 0.479, 0.550);
  std::printf("2R: n(RD 47%%) = %.5f (paper 0.472); 3R: %.5f (paper 0.519)\n", n2, n3);
  EXPECT_NEAR(n2, 0.472, 0.002);
  EXPECT_NEAR(n3, 0.519, 0.002);
  EXPECT_NEAR(relative_density(0.472, 0.427, 0.504), 0.47, 0.03);  // 0.001 in n is ~1.3% RD here
  EXPECT_NEAR(relative_density(0.519, 0.479, 0.550), 0.47, 0.03);
}

TEST(RelativeDensity, EndpointsAndInverse) {
  for (auto [lo, hi] : {std::pair{0.427, 0.504}, std::pair{0.479, 0.550}, std::pair{0.0, 0.9}, std::pair{0.35, 0.36}}) {
    EXPECT_NEAR(relative_density(hi, lo, hi), 0.0, 1e-15);
    EXPECT_NEAR(relative_density(lo, lo, hi), 1.0, 1e-14);
    EXPECT_NEAR(porosity_at_relative_density(0.0, lo, hi), hi, 1e-15);
    EXPECT_NEAR(porosity_at_relative_density(1.0, lo, hi), lo, 1e-14);
    for (double rd = 0.0; rd <= 1.0; rd += 0.05) {
      EXPECT_NEAR(relative_density(porosity_at_relative_density(rd, lo, hi), lo, hi), rd, 1e-12);
    }
    for (double n = lo; n <= hi; n += (hi - lo) / 17) {
      EXPECT_NEAR(porosity_at_relative_density(relative_density(n, lo, hi), lo, hi), n, 1e-12);
    }
  }
}

TEST(RelativeDensity, Validation) {
  EXPECT_NE(error_of([] { relative_density(0.4, 0.5, 0.45); }).find("n_max"), std::string::npos);
  EXPECT_NE(error_of([] { relative_density(0.4, -0.1, 0.45); }).find("n_min = -0.1"), std::string::npos);
  EXPECT_NE(error_of([] { relative_density(1.0, 0.3, 0.45); }).find("porosity n = 1"), std::string::npos);
  EXPECT_NE(error_of([] { relative_density(0.4, 0.3, 1.0); }).find("n_max = 1"), std::string::npos);
  const std::string m = error_of([] { porosity_at_relative_density(1.5, 0.3, 0.45); });
  EXPECT_NE(m.find("rd = 1.5"), std::string::npos) << m;
  EXPECT_NE(m.find("[0, 1]"), std::string::npos) << m;
  EXPECT_THROW(porosity_at_relative_density(NAN, 0.3, 0.45), std::invalid_argument);
}

// ---- validation ----

TEST(SamplePreparationValidation, SampleSpec) {
  SampleSpec ok;
  EXPECT_NO_THROW(ok.validate());
  const auto msg = [](auto mutate) {
    SampleSpec s;
    mutate(s);
    return error_of([&] { s.validate(); });
  };
  EXPECT_NE(msg([](SampleSpec& s) { s.spheres_per_element = 5; }).find("spheres_per_element = 5: allowed 1..4"),
            std::string::npos);
  EXPECT_NE(msg([](SampleSpec& s) { s.angularity = -1; }).find("ang"), std::string::npos);
  EXPECT_NE(msg([](SampleSpec& s) { s.angularity = INFINITY; }).find("ang"), std::string::npos);
  EXPECT_NE(msg([](SampleSpec& s) { s.elements = 0; }).find("elements = 0"), std::string::npos);
  EXPECT_NE(msg([](SampleSpec& s) { s.elements = 10'000'001; }).find("elements"), std::string::npos);
  EXPECT_NE(msg([](SampleSpec& s) { s.rmax_over_rmin = 0.5; }).find("rmax_over_rmin = 0.5"), std::string::npos);
  EXPECT_NE(msg([](SampleSpec& s) { s.box_volume = 0; }).find("box_volume"), std::string::npos);
  EXPECT_NE(msg([](SampleSpec& s) { s.threads = 0; }).find("threads = 0: allowed 1..1024"), std::string::npos);
}

TEST(SamplePreparationValidation, RefdParams) {
  RefdParams ok;
  EXPECT_NO_THROW(ok.validate());
  const auto msg = [](auto mutate) {
    RefdParams p;
    mutate(p);
    return error_of([&] { p.validate(); });
  };
  EXPECT_NE(msg([](RefdParams& p) { p.sigma0 = 0; }).find("sigma0"), std::string::npos);
  EXPECT_NE(msg([](RefdParams& p) { p.growth_rate = 0.02; }).find("growth_rate = 0.02: allowed (0, 0.01]"),
            std::string::npos);
  EXPECT_NE(msg([](RefdParams& p) { p.growth_rate = 0; }).find("growth_rate"), std::string::npos);
  EXPECT_NE(msg([](RefdParams& p) { p.unbalanced_max = 1; }).find("unbalanced_max = 1"), std::string::npos);
  EXPECT_NE(msg([](RefdParams& p) { p.stress_tolerance = 0; }).find("stress_tolerance"), std::string::npos);
  EXPECT_NE(msg([](RefdParams& p) { p.friction_steps = 0; }).find("friction_steps = 0"), std::string::npos);
  EXPECT_NE(msg([](RefdParams& p) { p.max_steps = 0; }).find("max_steps = 0"), std::string::npos);
  EXPECT_NE(msg([](RefdParams& p) { p.damping = 1.0; }).find("damping = 1: allowed [0, 1), or -1 for the material's"),
            std::string::npos);
  EXPECT_NE(msg([](RefdParams& p) { p.damping = -0.5; }).find("damping = -0.5"), std::string::npos);
  EXPECT_NE(msg([](RefdParams& p) { p.frictionless_damping = 1.5; }).find("frictionless_damping = 1.5: allowed [0, 1), or -1"),
            std::string::npos);
  EXPECT_NE(msg([](RefdParams& p) { p.max_stiffness_ratio = 50; }).find("max_stiffness_ratio = 50: allowed 0 (off) or [100, 1e12]"),
            std::string::npos);
  EXPECT_NE(msg([](RefdParams& p) { p.max_stiffness_ratio = -1; }).find("max_stiffness_ratio = -1"), std::string::npos);
  EXPECT_NE(msg([](RefdParams& p) { p.fire_time_step_factor = 0.5; }).find("fire_time_step_factor = 0.5: allowed 0 (FIRE off) or [1, 10]"),
            std::string::npos);
  EXPECT_NE(msg([](RefdParams& p) { p.fire_time_step_factor = 11; }).find("fire_time_step_factor = 11"), std::string::npos);
  EXPECT_NE(msg([](RefdParams& p) { p.fire_time_step_factor = std::nan(""); }).find("fire_time_step_factor"), std::string::npos);
}

// ---- generation ----

SampleSpec small_spec(int n_spheres, double ang, int elements, std::uint64_t seed) {
  SampleSpec s;
  s.spheres_per_element = n_spheres;
  s.angularity = ang;
  s.elements = elements;
  s.seed = seed;
  s.threads = 2;
  return s;
}

TEST(GenerateSample, NoOverlapInsideBoxRadiiInRange) {
  for (auto [ns, ang] : {std::pair{1, 0.0}, std::pair{2, 1.4}, std::pair{3, 1.3}, std::pair{4, 0.8}}) {
    const SampleSpec spec = small_spec(ns, ang, 500, 7);
    Simulation sim = generate_sample(spec, Material{});
    ASSERT_EQ(sim.element_count(), 500);
    ASSERT_TRUE(sim.has_walls());
    const double side = std::cbrt(spec.box_volume);
    EXPECT_NEAR(sim.walls().volume(), spec.box_volume, 1e-12);
    double rmin = 1e300, rmax = 0;
    for (int e = 0; e < sim.element_count(); ++e) {
      rmin = std::min(rmin, sim.element_radius(e));
      rmax = std::max(rmax, sim.element_radius(e));
    }
    EXPECT_LE(rmax / rmin, spec.rmax_over_rmin);
    EXPECT_GT(rmax / rmin, 1.8);  // 500 uniform draws span nearly all of [R_min, 2 R_min]
    const double phi0 = sim.solid_volume() / spec.box_volume;
    EXPECT_GT(phi0, 0.04);
    EXPECT_LT(phi0, 0.10);
    const auto& p = sim.sphere_positions();
    const auto& r = sim.sphere_radii();
    for (int s = 0; s < sim.sphere_count(); ++s)
      for (int a = 0; a < 3; ++a) {
        EXPECT_GE(p[s][a] - r[s], 0.0);
        EXPECT_LE(p[s][a] + r[s], side);
      }
    sim.step();
    EXPECT_EQ(sim.sphere_contact_count(), 0) << ns << "R";
    EXPECT_EQ(sim.wall_contact_count(), 0) << ns << "R";
    std::printf("%dR: solid fraction %.4f, R %.4g..%.4g m, dt %.3g s\n", ns, phi0, rmin, rmax, sim.time_step());
  }
}

TEST(GenerateSample, SeedDeterminesSample) {
  const Simulation a = generate_sample(small_spec(2, 1.4, 300, 11), Material{});
  const Simulation b = generate_sample(small_spec(2, 1.4, 300, 11), Material{});
  const Simulation c = generate_sample(small_spec(2, 1.4, 300, 12), Material{});
  ASSERT_EQ(a.sphere_count(), b.sphere_count());
  EXPECT_EQ(std::memcmp(a.sphere_positions().data(), b.sphere_positions().data(), a.sphere_count() * sizeof(Vec3)), 0);
  EXPECT_EQ(std::memcmp(a.sphere_radii().data(), b.sphere_radii().data(), a.sphere_count() * sizeof(double)), 0);
  EXPECT_NE(std::memcmp(a.sphere_positions().data(), c.sphere_positions().data(), a.sphere_count() * sizeof(Vec3)), 0);
}

TEST(GenerateSample, RejectsCrossableTemplate) {
  SampleSpec s = small_spec(2, 2.0, 100, 1);  // 2R allows ang <= 1.5025 at R_max/R_min = 2
  const std::string m = error_of([&] { generate_sample(s, Material{}); });
  EXPECT_NE(m.find("ang"), std::string::npos) << m;
  s.spheres_per_element = 9;
  EXPECT_NE(error_of([&] { generate_sample(s, Material{}); }).find("spheres_per_element"), std::string::npos);
}

// ---- REFD ----

using test::seconds_since;

// Test settings, stated once: E_c = 10 MPa instead of the default 800 MPa, so that sigma0 / E_c = 1e-4
// stays small (overlaps ~1e-4 R: the paper's Table 1 has E_c without influence on the porosity
// bounds) while the rearrangement time, ~ sqrt(E_c / sigma0) time steps, is ~9 times shorter; a growth
// rate of 2e-4 per step (10 x the default); 300 elements; 5 friction decrements; 1 thread (the
// determinism test compares with 2).
Material test_material(double phi_mu_deg) {
  Material m;
  m.contact_modulus = 10e6;
  m.friction_deg = phi_mu_deg;
  return m;
}

/// Prints a progress line every 20,000 steps (CI logs show where a slow run spends its time).
void print_progress(const Progress& pr) {
  if (pr.step % 20000 == 0)
    std::printf("    [%s] step %ld  n %.4f  sigma %.1f Pa  done %.2f\n", pr.phase.c_str(), pr.step, pr.porosity,
                pr.mean_stress, pr.fraction);
}

RefdParams test_refd() {
  RefdParams p;
  p.growth_rate = 2e-4;
  p.friction_steps = 5;
  return p;
}

SampleSpec test_spec(int n_spheres, double ang, std::uint64_t seed, int threads = 1) {
  SampleSpec s = small_spec(n_spheres, ang, 300, seed);
  s.threads = threads;
  return s;
}

void print_bounds(const char* name, const PorosityBounds& b, double seconds) {
  std::printf("%s: n_max %.4f n_min %.4f, %ld steps, %.1f s\n", name, b.n_max, b.n_min, b.steps, seconds);
  for (const RefdPoint& q : b.path)
    std::printf("  phi %5.2f  n %.4f  z %.3f  sigma %.1f Pa  step %ld\n", q.friction_deg, q.porosity, q.coordination,
                q.mean_stress, q.step);
}

/// REFD bounds of the 1R sample at phi_mu = 30 deg, seed 3, computed once for the tests that use it.
const PorosityBounds& bounds_1r30() {
  static const PorosityBounds b = [] {
    const auto t0 = std::chrono::steady_clock::now();
    PorosityBounds r = find_porosity_bounds(test_spec(1, 0.0, 3), test_material(30.0), test_refd(), print_progress);
    print_bounds("1R phi 30 seed 3", r, seconds_since(t0));
    return r;
  }();
  return b;
}

void check_path(const PorosityBounds& b, double phi) {
  ASSERT_EQ(static_cast<int>(b.path.size()), test_refd().friction_steps + 1);
  EXPECT_DOUBLE_EQ(b.path.front().friction_deg, phi);
  EXPECT_EQ(b.path.back().friction_deg, 0.0);
  EXPECT_EQ(b.n_max, b.path.front().porosity);
  EXPECT_EQ(b.n_min, b.path.back().porosity);
  for (const RefdPoint& q : b.path) EXPECT_NEAR(q.mean_stress, test_refd().sigma0, 0.05 * test_refd().sigma0);
  for (std::size_t i = 1; i < b.path.size(); ++i) EXPECT_GT(b.path[i].step, b.path[i - 1].step);
}

TEST(Refd, Bounds1RFrictional) {
  const PorosityBounds& b = bounds_1r30();
  check_path(b, 30.0);
  EXPECT_LT(b.n_min, b.n_max - 0.01);  // friction loosens a sphere packing by several points of n
}

/// REFD bounds of the 2R ang 1.4 sample at phi_mu = 25 deg (the paper's Table 2 model), seed 3.
const PorosityBounds& bounds_2r25() {
  static const PorosityBounds b = [] {
    const auto t0 = std::chrono::steady_clock::now();
    PorosityBounds r = find_porosity_bounds(test_spec(2, 1.4, 3), test_material(25.0), test_refd(), print_progress);
    print_bounds("2R ang 1.4 phi 25 seed 3", r, seconds_since(t0));
    return r;
  }();
  return b;
}

// FIRE in the stages that lower phi_mu (the default) against local damping alone. The growth to
// n_max does not use it: the first state is the same to the bit. Then n_min within 0.01 (the
// tolerance on Table 2; two stable states of the same 300 elements differ by about the seed-to-seed
// spread, ~0.005) in fewer steps after n_max. Measured on this sample: printed (README section 6
// has the 1,000- and 8,000-element figures).
TEST(Refd, FireReachesTheDampedDenseStateInFewerSteps) {
  const PorosityBounds& fire = bounds_2r25();
  RefdParams off = test_refd();
  off.fire_time_step_factor = 0.0;
  const auto t0 = std::chrono::steady_clock::now();
  const PorosityBounds damped = find_porosity_bounds(test_spec(2, 1.4, 3), test_material(25.0), off, print_progress);
  print_bounds("2R ang 1.4 phi 25 seed 3, no FIRE", damped, seconds_since(t0));
  ASSERT_EQ(fire.path.size(), damped.path.size());
  EXPECT_EQ(fire.n_max, damped.n_max);
  EXPECT_EQ(fire.path.front().step, damped.path.front().step);
  const long fire_steps = fire.steps - fire.path.front().step;
  const long damped_steps = damped.steps - damped.path.front().step;
  std::printf("after n_max: FIRE %ld steps, n_min %.4f; damping alone %ld steps, n_min %.4f\n", fire_steps, fire.n_min,
              damped_steps, damped.n_min);
  EXPECT_LT(fire_steps, damped_steps);
  EXPECT_NEAR(fire.n_min, damped.n_min, 0.01);
}

TEST(Refd, Bounds2RFrictional) {
  const PorosityBounds& b = bounds_2r25();
  check_path(b, 25.0);
  EXPECT_LT(b.n_min, b.n_max - 0.01);
}

TEST(Refd, ProgressSaysWhatTheStabilisationWaitsOn) {
  // Every progress report carries the unbalanced-force ratio and the threshold of a stable state; the
  // ratio is above the threshold while the radii grow and in the run-up to each stable state.
  RefdParams p = test_refd();
  p.friction_steps = 1;
  std::vector<Progress> seen;
  const PorosityBounds b = find_porosity_bounds(small_spec(1, 0.0, 100, 5), test_material(20.0), p,
                                                [&](const Progress& pr) { seen.push_back(pr); });
  ASSERT_FALSE(seen.empty());
  int above = 0;
  for (const Progress& pr : seen) {
    EXPECT_EQ(pr.unbalanced_max, p.unbalanced_max) << "step " << pr.step;
    EXPECT_TRUE(std::isfinite(pr.unbalanced) && pr.unbalanced >= 0.0) << "step " << pr.step << ": " << pr.unbalanced;
    above += pr.unbalanced >= p.unbalanced_max ? 1 : 0;
  }
  EXPECT_GT(above, 0) << seen.size() << " reports, none above the threshold";
  EXPECT_EQ(b.path.size(), 2u);
}

TEST(Refd, NmaxGrowsWithFriction) {
  RefdParams p = test_refd();
  p.friction_steps = 1;  // only n_max matters here
  const auto t0 = std::chrono::steady_clock::now();
  const PorosityBounds b10 = find_porosity_bounds(test_spec(1, 0.0, 3), test_material(10.0), p);
  print_bounds("1R phi 10 seed 3", b10, seconds_since(t0));
  const PorosityBounds& b30 = bounds_1r30();
  EXPECT_GT(b30.n_max, b10.n_max + 0.005);
}

/// Porosity of the interior of the box, at least `margin` from every wall, by Monte Carlo over
/// `points` points (standard error sqrt(n (1 - n) / points)).
double interior_porosity(const Simulation& sim, double margin, int points) {
  const Vec3 lo = Vec3::Constant(sim.walls().wall(0, 0).position + margin);
  const Vec3 hi = Vec3::Constant(sim.walls().wall(0, 1).position - margin);
  std::mt19937_64 g(99);
  const auto u = [&] { return static_cast<double>(g() >> 11) * 0x1.0p-53; };
  int empty = 0;
  for (int k = 0; k < points; ++k) {
    const Vec3 x(lo[0] + (hi[0] - lo[0]) * u(), lo[1] + (hi[1] - lo[1]) * u(), lo[2] + (hi[2] - lo[2]) * u());
    bool in = false;
    for (int s = 0; s < sim.sphere_count() && !in; ++s)
      in = (sim.sphere_positions()[s] - x).squaredNorm() < sim.sphere_radii()[s] * sim.sphere_radii()[s];
    empty += in ? 0 : 1;
  }
  return static_cast<double>(empty) / points;
}

TEST(Refd, FrictionlessReachesRandomClosePacking) {
  // Frictionless 1R, R_max/R_min = 2: REFD at phi_mu = 0 is a single growth to sigma0, so n_max =
  // n_min. Bulk random close packing of spheres with radii uniform over a factor 2 has a solid
  // fraction ~0.64-0.66 (n 0.34-0.36). With 300 spheres the cube is only ~7 diameters wide and the
  // wall layers are loose, so the whole-box porosity is higher; it is printed, and bounded by 0.46.
  // The assertion is on the interior, more than one largest diameter from every wall (5e4 Monte
  // Carlo points, standard error 0.002), where the band is 0.33-0.39: RCP, plus 0.03 for the finite
  // sample, the residual wall influence and sigma0 holding it just at jamming.
  const auto t0 = std::chrono::steady_clock::now();
  PorosityBounds b = find_porosity_bounds(test_spec(1, 0.0, 3), test_material(0.0), test_refd(), print_progress);
  print_bounds("1R frictionless seed 3", b, seconds_since(t0));
  ASSERT_EQ(b.path.size(), 1u);
  EXPECT_EQ(b.n_max, b.n_min);
  // Look at that state: prepare_sample at RD 0 replays the same deterministic path and stops at its
  // first stable state (eq. 8 needs n_min < n_max, so the bounds are widened by 0.01 either side).
  Simulation sim(test_material(0.0));
  PorosityBounds wide = b;
  wide.n_max = b.n_max + 0.01;
  wide.n_min = b.n_max - 0.01;
  const SampleResult r = prepare_sample(test_spec(1, 0.0, 3), test_material(0.0), test_refd(), wide, 0.0, &sim);
  EXPECT_NEAR(r.porosity, b.n_max, 1e-3);  // the same path, plus one more stability check
  double rmax = 0.0;
  for (int e = 0; e < sim.element_count(); ++e) rmax = std::max(rmax, sim.element_radius(e));
  const double n_in = interior_porosity(sim, 2.0 * rmax, 50000);
  std::printf("frictionless 1R: whole box n = %.4f, interior n = %.4f (margin %.4g m)\n", b.n_max, n_in, 2.0 * rmax);
  EXPECT_GT(n_in, 0.33);
  EXPECT_LT(n_in, 0.39);
  EXPECT_LT(b.n_max, 0.46);
}

void check_prepared(const char* name, const PorosityBounds& b, int n_spheres, double ang, double phi, double rd,
                    Simulation& sim) {
  const auto t0 = std::chrono::steady_clock::now();
  const SampleResult r = prepare_sample(test_spec(n_spheres, ang, 3), test_material(phi), test_refd(), b, rd, &sim);
  std::printf("%s RD %.0f%%: target n %.4f, reached n %.4f, RD %.4f, stopped at phi %.3f, z %.3f, %ld steps, %.1f s\n",
              name, 100 * rd, r.target_porosity, r.porosity, r.rd, r.friction_at_stop_deg, r.coordination, r.steps,
              seconds_since(t0));
  EXPECT_EQ(r.target_rd, rd);
  EXPECT_NEAR(r.target_porosity, porosity_at_relative_density(rd, b.n_min, b.n_max), 1e-15);
  EXPECT_NEAR(r.rd, rd, 0.02);  // the brief's +-2% RD
  EXPECT_NEAR(r.rd, relative_density(r.porosity, b.n_min, b.n_max), 1e-15);
  EXPECT_EQ(sim.element_count(), 300);
  EXPECT_EQ(sim.material().friction_deg, phi);  // restored
  // r.porosity is the state eq. 8 was applied to; the sample handed on was stabilised once more
  // with the material's own damping (RefdParams::damping 0.05 while preparing): measured 3e-6 apart.
  EXPECT_NEAR(sim.porosity(), r.porosity, 1e-4);
  EXPECT_EQ(sim.material().local_damping, test_material(phi).local_damping);
  EXPECT_LT(sim.unbalanced_force_ratio(), test_refd().unbalanced_max);
  EXPECT_NEAR(sim.walls().mean_stress(), test_refd().sigma0, 0.05 * test_refd().sigma0);
}

TEST(PrepareSample, RelativeDensity50AndIsotropic1R) {
  Simulation sim(test_material(30.0));
  check_prepared("1R phi 30", bounds_1r30(), 1, 0.0, 30.0, 0.5, sim);
  const double n_prepared = sim.porosity();
  const double sigma3 = 20e3;  // sigma3 / E_c = 2e-3
  const auto t1 = std::chrono::steady_clock::now();
  const IsotropicResult iso = compress_isotropically(sim, sigma3);
  std::printf("isotropic 20 kPa: n %.4f, z %.3f, max wall error %.4f, %ld steps, %.1f s\n", iso.porosity,
              iso.coordination, iso.max_stress_error, iso.steps, seconds_since(t1));
  for (const Wall& w : sim.walls().walls()) EXPECT_NEAR(w.stress / sigma3, 1.0, 0.01);
  EXPECT_LE(iso.max_stress_error, 0.01);
  EXPECT_LT(sim.unbalanced_force_ratio(), 0.01);
  EXPECT_LT(iso.porosity, n_prepared);  // compressed (mostly elastically, E_c being 10 MPa here)
}

// RD 90 % on the 1R sample: the bracket is the last decrement (phi_mu 6 -> 0), where with FIRE the
// 8 finer decrements come to rest looser than the target, so the bracket is run again from its start
// as the bounds job ran it (phase "friction, bracket again"), which is certain to cross the target.
// Then within the brief's 2 points of RD (measured 90.13 %; the bounds of 300 1R elements are only
// 0.030 apart, so 1 point of RD is 0.0003 of porosity).
TEST(PrepareSample, AFineBracketThatEndsLooserIsRunAgainAsTheBoundsRanIt) {
  const PorosityBounds& b = bounds_1r30();
  std::vector<std::string> phases;
  const auto record = [&phases](const Progress& p) {
    if (phases.empty() || phases.back() != p.phase) phases.push_back(p.phase);
  };
  Simulation sim(test_material(30.0));
  const SampleResult r = prepare_sample(test_spec(1, 0.0, 3), test_material(30.0), test_refd(), b, 0.9, &sim, record);
  std::printf("1R phi 30 RD 90%%: target n %.5f, reached n %.5f, RD %.4f, stopped at phi %.3f, %ld steps\n",
              r.target_porosity, r.porosity, r.rd, r.friction_at_stop_deg, r.steps);
  EXPECT_NE(std::find(phases.begin(), phases.end(), "friction, bracket again"), phases.end());
  EXPECT_EQ(r.friction_at_stop_deg, 0.0);
  EXPECT_NEAR(r.rd, 0.9, 0.02);
  EXPECT_EQ(sim.material().friction_deg, 30.0);
  EXPECT_LT(sim.unbalanced_force_ratio(), test_refd().unbalanced_max);
  // Without FIRE the finer decrements alone are used (the protocol before FIRE).
  RefdParams off = test_refd();
  off.fire_time_step_factor = 0.0;
  const PorosityBounds b_off = find_porosity_bounds(test_spec(1, 0.0, 3), test_material(30.0), off);
  std::vector<std::string>().swap(phases);
  Simulation sim_off(test_material(30.0));
  prepare_sample(test_spec(1, 0.0, 3), test_material(30.0), off, b_off, 0.9, &sim_off, record);
  EXPECT_EQ(std::find(phases.begin(), phases.end(), "friction, bracket again"), phases.end());
}

TEST(PrepareSample, RelativeDensity50And75For2R) {
  Simulation sim(test_material(25.0));
  check_prepared("2R ang 1.4 phi 25", bounds_2r25(), 2, 1.4, 25.0, 0.5, sim);
  check_prepared("2R ang 1.4 phi 25", bounds_2r25(), 2, 1.4, 25.0, 0.75, sim);
}

TEST(Refd, PreparesWithItsOwnDampingAndStiffnessAndHandsOnTheMaterial) {
  // In reduced units a preparation depends on E_c and sigma0 only through E_c / sigma0. So a material
  // 100 times stiffer than test_material, prepared with max_stiffness_ratio = 1e4 (its E_c capped at
  // 1e4 sigma0 = test_material's 10 MPa) and a preparation damping of 0.05, runs exactly the REFD of
  // test_material with damping 0.05: the same bounds to the last bit, in the same steps.
  const SampleSpec spec = small_spec(1, 0.0, 100, 5);
  RefdParams plain = test_refd();
  plain.friction_steps = 1;
  plain.max_stiffness_ratio = 0.0;  // off: the material's own E_c
  plain.damping = -1.0;             // and its damping
  Material soft = test_material(20.0);
  soft.local_damping = 0.05;
  Material stiff = test_material(20.0);
  stiff.contact_modulus = 100.0 * soft.contact_modulus;
  RefdParams capped = plain;
  capped.max_stiffness_ratio = 1e4;
  capped.damping = 0.05;
  const Material prep = preparation_material(stiff, capped);
  EXPECT_EQ(prep.contact_modulus, soft.contact_modulus);
  EXPECT_EQ(prep.local_damping, 0.05);
  EXPECT_EQ(preparation_material(stiff, plain).contact_modulus, stiff.contact_modulus);  // both off
  EXPECT_EQ(preparation_material(stiff, plain).local_damping, stiff.local_damping);
  EXPECT_EQ(preparation_material(stiff, RefdParams{}).contact_modulus, 1e4 * RefdParams{}.sigma0);  // the defaults
  EXPECT_EQ(preparation_material(stiff, RefdParams{}).local_damping, 0.05);

  const PorosityBounds a = find_porosity_bounds(spec, soft, plain);
  const PorosityBounds b = find_porosity_bounds(spec, stiff, capped);
  print_bounds("1R phi 20, E_c 10 MPa, damping 0.05", a, 0.0);
  print_bounds("1R phi 20, E_c 1 GPa prepared at 1e4 sigma0, damping 0.05", b, 0.0);
  EXPECT_EQ(a.n_max, b.n_max);
  EXPECT_EQ(a.n_min, b.n_min);
  EXPECT_EQ(a.steps, b.steps);

  // The sample at RD 50 %: the same path, then one more stage gives it the material's E_c (in a ramp)
  // and damping back and stabilises it again. The 100 times stiffer contacts carry sigma0 with 1/100
  // of the overlap, so the radius control shrinks the radii a little: slightly looser, stable, at sigma0.
  Simulation sa(soft), sb(stiff);
  const SampleResult ra = prepare_sample(spec, soft, plain, a, 0.5, &sa);
  const SampleResult rb = prepare_sample(spec, stiff, capped, b, 0.5, &sb);
  std::printf("RD 50%%: soft n %.6f in %ld steps; stiff n %.6f, restored %.6f, in %ld steps\n", ra.porosity,
              ra.steps, rb.porosity, sb.porosity(), rb.steps);
  EXPECT_EQ(sb.material().contact_modulus, stiff.contact_modulus);
  EXPECT_EQ(sb.material().local_damping, stiff.local_damping);
  EXPECT_EQ(sb.material().friction_deg, 20.0);
  EXPECT_EQ(rb.friction_at_stop_deg, ra.friction_at_stop_deg);
  EXPECT_GT(rb.steps, ra.steps);  // the restored stage
  // Porosity and RD as eq. 8 sees them, at the preparation's stiffness like the bounds: the same path.
  EXPECT_EQ(rb.porosity, ra.porosity);
  EXPECT_EQ(rb.rd, ra.rd);
  EXPECT_NEAR(rb.rd, 0.5, 0.02);
  // The sample handed on is looser by the overlap the stiff contacts give back: ~20 / (E_c / sigma0)
  // at the preparation's 1e4 (measured 0.0021 on this 100-element sample, 0.0017-0.0019 for 1,000 3R
  // elements between E_c / sigma0 = 8,000 and 26,700).
  EXPECT_GT(sb.porosity() - rb.porosity, 0.0);
  EXPECT_LT(sb.porosity() - rb.porosity, 5e-3);
  EXPECT_NEAR(sb.walls().mean_stress(), plain.sigma0, plain.stress_tolerance * plain.sigma0);
  EXPECT_LT(sb.unbalanced_force_ratio(), plain.unbalanced_max);
  EXPECT_LE(sb.time_step(), sb.stable_time_step() * (1.0 + 1e-12));  // dt of the stiff contacts
}

TEST(Refd, DeterministicAcrossThreads) {
  // Same spec and seed, 1 and 2 threads: bitwise equal path. 100 elements, a growth rate of 1e-3
  // and one friction decrement keep this cheap: two OpenMP threads wait at every step's barriers,
  // which is slow when the 2-core CI machine runs another test at the same time (ctest -j2).
  RefdParams p = test_refd();
  p.friction_steps = 1;
  p.growth_rate = 1e-3;
  SampleSpec s1 = test_spec(1, 0.0, 5, 1), s2 = test_spec(1, 0.0, 5, 2);
  s1.elements = s2.elements = 100;
  const auto t0 = std::chrono::steady_clock::now();
  const PorosityBounds a = find_porosity_bounds(s1, test_material(30.0), p);
  const PorosityBounds b = find_porosity_bounds(s2, test_material(30.0), p);
  print_bounds("100 x 1R phi 30 seed 5, growth 1e-3, 1 and 2 threads", b, seconds_since(t0));
  ASSERT_EQ(a.path.size(), b.path.size());
  for (std::size_t i = 0; i < a.path.size(); ++i) {
    EXPECT_EQ(std::memcmp(&a.path[i].porosity, &b.path[i].porosity, sizeof(double)), 0) << i;
    EXPECT_EQ(std::memcmp(&a.path[i].mean_stress, &b.path[i].mean_stress, sizeof(double)), 0) << i;
    EXPECT_EQ(a.path[i].step, b.path[i].step);
  }
  EXPECT_EQ(a.steps, b.steps);
}

TEST(Refd, SameSeedSameBoundsOtherSeedsSmallSpread) {
  const PorosityBounds& a = bounds_1r30();
  const PorosityBounds again = find_porosity_bounds(test_spec(1, 0.0, 3), test_material(30.0), test_refd());
  EXPECT_EQ(std::memcmp(&a.n_max, &again.n_max, sizeof(double)), 0);
  EXPECT_EQ(std::memcmp(&a.n_min, &again.n_min, sizeof(double)), 0);
  double lo_max = a.n_max, hi_max = a.n_max, lo_min = a.n_min, hi_min = a.n_min;
  for (std::uint64_t seed : {4, 5}) {
    const PorosityBounds c = find_porosity_bounds(test_spec(1, 0.0, seed), test_material(30.0), test_refd());
    std::printf("seed %d: n_max %.4f n_min %.4f\n", static_cast<int>(seed), c.n_max, c.n_min);
    EXPECT_NE(c.n_max, a.n_max);
    lo_max = std::min(lo_max, c.n_max), hi_max = std::max(hi_max, c.n_max);
    lo_min = std::min(lo_min, c.n_min), hi_min = std::max(hi_min, c.n_min);
  }
  std::printf("seeds 3-5: n_max spread %.4f, n_min spread %.4f\n", hi_max - lo_max, hi_min - lo_min);
  // 300 elements: the sample-to-sample spread of a porosity is of order 0.01 or less.
  EXPECT_LT(hi_max - lo_max, 0.02);
  EXPECT_LT(hi_min - lo_min, 0.02);
}

TEST(IsotropicCompression, Validation) {
  Simulation sim = generate_sample(small_spec(1, 0.0, 50, 1), Material{});
  EXPECT_NE(error_of([&] { compress_isotropically(sim, -1.0); }).find("sigma3"), std::string::npos);
  EXPECT_NE(error_of([&] { compress_isotropically(sim, 1e5, 0.0); }).find("tolerance = 0"), std::string::npos);
  EXPECT_NE(error_of([&] { compress_isotropically(sim, 1e5, 0.01, 2.0); }).find("unbalanced_max = 2"),
            std::string::npos);
  EXPECT_THROW(prepare_sample(small_spec(1, 0.0, 50, 1), Material{}, RefdParams{}, PorosityBounds{}, 0.5, &sim),
               std::invalid_argument);
}

}  // namespace
}  // namespace dem

// ----- random placement (dem/placement.hpp) -----------------------------------------------------

TEST(Placement, MixedElementsWithoutOverlapInsideTheBoxAndErrorsNamed) {
  dem::Simulation sim{dem::Material{}};
  const std::vector<int> mix = {sim.add_template(dem::ElementTemplate::standard(1, 0.0)),
                                sim.add_template(dem::ElementTemplate::standard(3, 0.8))};
  dem::PlacementSpec spec;
  spec.templates = mix;
  spec.count = 600;
  spec.rmin = 1e-3;
  spec.rmax = 2e-3;
  spec.lo = dem::Vec3(-0.02, 0.0, 0.01);
  spec.hi = dem::Vec3(0.03, 0.05, 0.06);
  spec.clearance = 1e-5;
  dem::PortableRng rng(7);
  dem::place_random_elements(sim, spec, rng);
  ASSERT_EQ(sim.element_count(), 600);
  // Brute force over all sphere pairs of different elements: every gap at least the clearance
  // (exact comparison, as in the placement), every sphere inside the box.
  const auto& x = sim.sphere_positions();
  const auto& r = sim.sphere_radii();
  const auto& el = sim.sphere_elements();
  for (int i = 0; i < sim.sphere_count(); ++i) {
    for (int a = 0; a < 3; ++a) {
      EXPECT_GE(x[i][a] - r[i], spec.lo[a] - 1e-15);
      EXPECT_LE(x[i][a] + r[i], spec.hi[a] + 1e-15);
    }
    for (int j = i + 1; j < sim.sphere_count(); ++j) {
      if (el[i] != el[j]) {
        EXPECT_GE((x[i] - x[j]).norm(), r[i] + r[j] + spec.clearance - 1e-12) << i << " " << j;
      }
    }
  }
  // Too many elements for the box: a runtime_error saying so, not a hang.
  dem::Simulation full{dem::Material{}};
  const int t = full.add_template(dem::ElementTemplate::standard(1, 0.0));
  dem::PlacementSpec crowded;
  crowded.templates = {t};
  crowded.count = 5000;
  crowded.rmin = crowded.rmax = 1e-3;
  crowded.hi = dem::Vec3::Constant(0.02);
  crowded.max_attempts = 200000;
  EXPECT_THROW(dem::place_random_elements(full, crowded, rng), std::runtime_error);
  dem::PlacementSpec bad = crowded;
  bad.templates = {5};
  try {
    dem::place_random_elements(full, bad, rng);
    ADD_FAILURE() << "bad template id accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("placement template id = 5"), std::string::npos) << e.what();
  }
}
