// System-level tests of the DEM engine: conservation laws in a collision gas, bit-for-bit determinism
// across thread counts, the elastic stiffness of a simple-cubic lattice against the analytic series
// spring chain, and the observables (porosity, coordination, unbalanced force, rotation, energy).
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <stdexcept>
#include <string>
#include <numbers>
#include <unordered_set>
#include <vector>

#include "dem/checkpoint.hpp"
#include "dem/contact_law.hpp"
#include "dem/element_template.hpp"
#include "dem/random.hpp"
#include "dem/sample_preparation.hpp"
#include "dem/simd_target.hpp"
#include "dem/simulation.hpp"
#include "dem/walls.hpp"
#include "test_support.hpp"

namespace dem {
namespace {

constexpr double kPi = std::numbers::pi;

// Spin angular momentum R I R^T omega of element e, from the public state.
Vec3 spin_momentum(const Simulation& sim, int e) {
  const Mat3 rot = sim.orientations()[e].toRotationMatrix();
  return rot * sim.element_principal_inertia(e).cwiseProduct(rot.transpose() * sim.angular_velocities()[e]);
}

template <class T>
bool bit_identical(const std::vector<T>& a, const std::vector<T>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(T)) == 0;
}

// ------------------------------------------------------------------------------------------------
// (6) Conservation in a frictional collision gas.
//
// 1,000 mixed 1R/2R/3R elements, random contact-free positions in a cube centred on the origin,
// random velocities (|v_k| <= 3 m/s) and spins (|w_k| <= 3000 rad/s), no walls, no gravity, local
// damping 0, friction 30 deg, 6,000 steps at the stable time step.
//
// Linear momentum: every pair force is applied as +F on i and exactly -F on j, so the total force is
// zero; the only error is the rounding of m * (v + dt F / m) per element per step.
// Tolerance: |P - P0| <= 1e-12 * sum m|v| (initial), at every step.
//
// Angular momentum about the origin: the tangential force acts at the middle of the overlap, the
// SAME point for both spheres (x_i + a_i n = x_j - a_j n since a_i + a_j = |x_j - x_i|), and the
// normal force acts along the line of centres. So the pair torques about the origin cancel exactly:
// x_i x F + a_i n x F_s - x_j x F + a_j n x F_s = (a_i + a_j - |d|) n x F_s = 0. The leapfrog keeps
// this: L(n+1) - L(n) = dt * sum (x_n x F_n + T_n) because x(n+1) - x(n) is parallel to v(n+1/2), and
// the free rotation of each body keeps its world-frame spin momentum. So L is conserved to round-off
// too, where the rounding scale is sum (m |x||v| + |L_spin|).
// Tolerance: |L - L0| <= 1e-11 * sum (m|x||v| + |L_spin|) (initial), at every step: ~1e-13 per step of
// rounding accumulated like a random walk over 6,000 steps, with a factor ~10 margin.
// The test asserts that many distinct collisions happened (> 1,000 contact onsets, > 90% of the
// elements touched) and that some contacts slid (|F_s| reached tan(phi) F_n), so friction was active.
TEST(Conservation, MomentumInFrictionalCollisionGas) {
  Material m;
  m.local_damping = 0.0;
  m.friction_deg = 30.0;
  Simulation sim(m);
  test::fill_moving_gas(sim, 1000, 2024);

  const Vec3 p0 = sim.linear_momentum();
  const Vec3 l0 = sim.angular_momentum();
  double p_scale = 0.0, l_scale = 0.0;
  for (int e = 0; e < sim.element_count(); ++e) {
    const double mv = sim.element_mass(e) * sim.velocities()[e].norm();
    p_scale += mv;
    l_scale += sim.positions()[e].norm() * mv + spin_momentum(sim, e).norm();
  }
  ASSERT_GT(p0.norm(), 0.0);

  const double mu = std::tan(m.friction_deg * kPi / 180.0);
  std::unordered_set<std::uint64_t> in_contact, now;
  std::vector<unsigned char> touched(sim.element_count(), 0);
  long onsets = 0, contact_steps = 0;
  double max_slip_ratio = 0.0, max_dp = 0.0, max_dl = 0.0;
  const int steps = 6000;
  for (int s = 0; s < steps; ++s) {
    sim.step();
    const NeighborList& nl = sim.neighbor_list();
    const auto& pf = sim.pair_forces();
    now.clear();
    for (int q = 0; q < nl.pair_count(); ++q) {
      if (pf[q].normal_force <= 0.0) continue;
      const int i = nl.pair_i()[q], j = nl.partner()[q];
      const std::uint64_t key = (static_cast<std::uint64_t>(i) << 32) | static_cast<std::uint32_t>(j);
      now.insert(key);
      if (!in_contact.count(key)) ++onsets;
      touched[sim.sphere_elements()[i]] = touched[sim.sphere_elements()[j]] = 1;
      const double fn = pf[q].normal_force;
      const double ft = std::sqrt(std::max(0.0, pf[q].force.squaredNorm() - fn * fn));
      max_slip_ratio = std::max(max_slip_ratio, ft / (mu * fn));
    }
    contact_steps += static_cast<long>(now.size());
    std::swap(in_contact, now);
    max_dp = std::max(max_dp, (sim.linear_momentum() - p0).norm() / p_scale);
    max_dl = std::max(max_dl, (sim.angular_momentum() - l0).norm() / l_scale);
  }
  long n_touched = 0;
  for (unsigned char c : touched) n_touched += c;
  std::printf("gas: %ld contact onsets, %ld contact-steps, %ld/%d elements touched, max |Fs|/(mu Fn) %.6f\n",
              onsets, contact_steps, n_touched, sim.element_count(), max_slip_ratio);
  std::printf("gas: max |P-P0|/sum m|v| = %.3g, max |L-L0|/sum(m|x||v|+|Ls|) = %.3g\n", max_dp, max_dl);
  EXPECT_GT(onsets, 1000);
  EXPECT_GT(n_touched, 0.9 * sim.element_count());
  EXPECT_GT(max_slip_ratio, 0.999);       // friction was mobilised (Coulomb sliding happened)
  EXPECT_LT(max_slip_ratio, 1.0 + 1e-9);  // and never exceeded
  EXPECT_LE(max_dp, 1e-12);
  EXPECT_LE(max_dl, 1e-11);
}

// ------------------------------------------------------------------------------------------------
// (7) Determinism (DESIGN.md 6). A dense packing of 600 mixed elements (servo walls at 100 kPa,
// prepared at phi_mu = 5 deg for a high coordination, z > 4) is then run for 1,000 steps at
// phi_mu = 19 deg, damping 0.2, with the axial walls compressing at constant speed, the lateral walls
// servo-controlled, and a small Verlet skin so that the list is rebuilt (history carried over) many
// times. From the same initial state: 1 thread vs 2 threads, and the same run twice, must agree bit for
// bit (memcmp) in positions, orientations, velocities, angular velocities, wall state and contact
// history. Tolerance: 0 (exact).
struct RunState {
  std::vector<Vec3> x, v, w, f;
  std::vector<Quat> q;
  std::vector<double> walls;
  std::vector<ContactHistory> history;
  long builds = 0;
  int contacts = 0;  // overlapping sphere pairs at the end
};

RunState run_for(Simulation sim, int threads, int steps) {
  const long b0 = sim.neighbor_list().build_count();
  sim.set_threads(threads);
  sim.step(steps);
  RunState r{sim.positions(), sim.velocities(), sim.angular_velocities(), sim.forces(), sim.orientations(), {}, {}, 0, 0};
  for (const Wall& wall : sim.walls().walls()) {
    r.walls.push_back(wall.position);
    r.walls.push_back(wall.velocity);
    r.walls.push_back(wall.force);
  }
  r.history = sim.neighbor_list().history();
  r.builds = sim.neighbor_list().build_count() - b0;
  r.contacts = sim.sphere_contact_count();
  return r;
}

void expect_identical(const RunState& a, const RunState& b, const char* what) {
  EXPECT_TRUE(bit_identical(a.x, b.x)) << what << ": positions differ";
  EXPECT_TRUE(bit_identical(a.q, b.q)) << what << ": orientations differ";
  EXPECT_TRUE(bit_identical(a.v, b.v)) << what << ": velocities differ";
  EXPECT_TRUE(bit_identical(a.w, b.w)) << what << ": angular velocities differ";
  EXPECT_TRUE(bit_identical(a.f, b.f)) << what << ": forces differ";
  EXPECT_TRUE(bit_identical(a.walls, b.walls)) << what << ": wall state differs";
  ASSERT_EQ(a.history.size(), b.history.size()) << what;
  bool same_history = true;
  for (std::size_t k = 0; k < a.history.size(); ++k)
    same_history = same_history && a.history[k].shear_force == b.history[k].shear_force;
  EXPECT_TRUE(same_history) << what << ": contact history differs";
  EXPECT_EQ(a.builds, b.builds) << what;
}

/// The packing of the determinism runs (above), ready to shear: phi_mu 19 deg, a small skin, the
/// axial walls moving. `rmin` receives the smallest element radius [m].
Simulation determinism_packing(double& rmin) {
  test::PackingOptions o;
  o.friction_deg = 5.0;
  test::PackingResult pr;
  Simulation base = test::make_packing(o, &pr);
  EXPECT_TRUE(pr.converged);
  const double z = base.coordination_number();
  std::printf("determinism: packing of %d elements in %d steps, z = %.3f, porosity %.4f\n", base.element_count(),
              pr.steps, z, base.porosity());
  EXPECT_GT(z, 4.0);
  base.set_friction_deg(19.0);
  base.set_skin(0.02 * o.rmin);
  base.walls().set_velocity(2, 1e-3 * o.rmin / base.time_step());
  rmin = o.rmin;
  return base;
}

TEST(Determinism, BitIdenticalAcrossThreadCountsAndRepeats) {
  double rmin = 0.0;
  const Simulation base = determinism_packing(rmin);
  ASSERT_FALSE(::testing::Test::HasFailure());

  const RunState a = run_for(base, 1, 1000);
  const RunState b = run_for(base, 2, 1000);
  const RunState c = run_for(base, 1, 1000);
  const RunState d = run_for(base, 2, 1000);
  std::printf("determinism: %ld list builds in 1000 steps\n", a.builds);
  EXPECT_GE(a.builds, 5);  // history was carried over several rebuilds
  // The run actually changed the state (not a trivially frozen system).
  double moved = 0.0;
  for (int e = 0; e < base.element_count(); ++e) moved = std::max(moved, (a.x[e] - base.positions()[e]).norm());
  EXPECT_GT(moved, 0.01 * rmin);
  expect_identical(a, b, "1 vs 2 threads");
  expect_identical(a, c, "1 thread, repeated");
  expect_identical(b, d, "2 threads, repeated");
}

// The same run on every instruction-set target this CPU has (dem/simd_target.hpp), from scalar to
// the widest, at 2 and 3 threads (3 splits the blocks unevenly): bit for bit the same as scalar on one
// thread, so a checkpoint taken on one CPU resumes identically on another. Tolerance: 0 (exact).
TEST(Determinism, BitIdenticalAcrossSimdTargets) {
  double rmin = 0.0;
  const Simulation base = determinism_packing(rmin);
  ASSERT_FALSE(::testing::Test::HasFailure());

  const dem::simd::Target before = dem::simd::active();
  const std::vector<dem::simd::Target> targets = dem::simd::supported();
  ASSERT_EQ(targets.front(), dem::simd::Target::scalar);
  dem::simd::set_active(dem::simd::Target::scalar);
  const RunState reference = run_for(base, 1, 1000);
  for (dem::simd::Target t : targets) {
    dem::simd::set_active(t);
    for (int threads : {2, 3}) {
      const std::string what = std::string(dem::simd::name(t)) + " at " + std::to_string(threads) + " threads";
      std::printf("determinism: %s\n", what.c_str());
      expect_identical(reference, run_for(base, threads, 1000), what.c_str());
    }
  }
  dem::simd::set_active(before);
}

/// A cloud of `elements` 3R elements in a 1 cm cube (generate_sample, seed `seed`), at its stable
/// time step, ready to be set moving.
Simulation clump_cloud(int elements, std::uint64_t seed) {
  SampleSpec spec;
  spec.elements = elements;
  spec.box_volume = 1e-6;
  spec.seed = seed;
  Simulation sim = generate_sample(spec, Material{});
  sim.set_time_step(sim.stable_time_step());
  return sim;
}

// The same for clumps, whose free rotation (five dependent sub-rotations of an asymmetric top) runs
// in its own dispatched kernel, tile by tile (src/rotation_kernel.hpp): a cloud of 3R elements thrown
// together with random velocities and spins, a tenth fast enough (|w| dt = 0.1 rad) that the
// kernel takes libm's cos and sin instead of the series. Tolerance: 0 (exact).
TEST(Determinism, ClumpsBitIdenticalAcrossSimdTargetsAndThreads) {
  Simulation base = clump_cloud(300, 7);
  PortableRng rng(3);
  const double speed = 0.2 * 0.01 / (300 * base.time_step());  // 20 % of the 1 cm box in 300 steps
  int fast = 0;
  for (int e = 0; e < base.element_count(); ++e) {
    const double spin = (e % 10 == 0 ? 0.1 : 1e-3) / base.time_step();  // |w| dt: 0.1 or 0.001 rad
    fast += e % 10 == 0;
    const Vec3 v(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1));
    const Vec3 w(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1));
    base.set_motion(e, speed * v, spin * w.normalized());
  }
  ASSERT_GT(fast, 0);

  const dem::simd::Target before = dem::simd::active();
  dem::simd::set_active(dem::simd::Target::scalar);
  const RunState reference = run_for(base, 1, 300);
  // The run turned the elements and brought them into contact (not a trivially frozen system).
  double turned = 0.0;
  for (int e = 0; e < base.element_count(); ++e)
    turned = std::max(turned, reference.q[e].angularDistance(base.orientations()[e]));
  EXPECT_GT(turned, 1.0);
  std::printf("determinism: clumps turned up to %.2f rad, %d sphere contacts at the end\n", turned,
              reference.contacts);
  EXPECT_GT(reference.contacts, 10);
  for (dem::simd::Target t : dem::simd::supported()) {
    dem::simd::set_active(t);
    for (int threads : {1, 2, 3}) {
      const std::string what = std::string("clumps, ") + dem::simd::name(t) + " at " + std::to_string(threads) + " threads";
      expect_identical(reference, run_for(base, threads, 300), what.c_str());
    }
  }
  dem::simd::set_active(before);
}

// The element pass's lane kernels (src/sphere_kernel.hpp for free spheres, src/clump_kernel.hpp for
// free 2R and 3R clumps) against the per-element code that every other chunk takes
// (Simulation::set_element_kernels(false)): 1R, 2R and 3R clouds thrown together and against the
// walls with random velocities and spins, and the mixed packing with one wall moving (its chunks mix
// element models, so most take the per-element code), all under gravity (the kernels take m g).
// (4R elements, with equal principal moments, and chunks with a prescribed element always take the
// per-element code.) Tolerance: 0 (exact), at 1 and 2 threads.
TEST(Determinism, ElementKernelsGiveThePerElementCodesBits) {
  const auto compare = [](Simulation base, int steps, const char* what) {
    base.set_gravity(Vec3(0.0, 0.0, -9.81));
    Simulation reference_code = base;
    reference_code.set_element_kernels(false);
    for (int threads : {1, 2}) {
      const std::string label = std::string(what) + " at " + std::to_string(threads) + " threads";
      const RunState kernels = run_for(base, threads, steps);
      expect_identical(kernels, run_for(reference_code, threads, steps), label.c_str());
      // The run moved everything (not a trivially frozen system).
      double moved = 0.0;
      for (int e = 0; e < base.element_count(); ++e)
        moved = std::max(moved, (kernels.x[e] - base.positions()[e]).norm());
      EXPECT_GT(moved, 0.0) << label;
      EXPECT_GT(kernels.contacts, 0) << label;
    }
  };
  double rmin = 0.0;
  compare(determinism_packing(rmin), 500, "mixed packing, one wall moving");
  for (int spheres : {1, 2, 3}) {
    SampleSpec spec;
    spec.spheres_per_element = spheres;
    spec.angularity = 1.0;
    spec.elements = 300;
    spec.box_volume = 1e-6;
    spec.seed = 5;
    Simulation cloud = generate_sample(spec, Material{});
    cloud.set_time_step(cloud.stable_time_step());
    PortableRng rng(9);
    const double speed = 0.2 * 0.01 / (300 * cloud.time_step());
    for (int e = 0; e < cloud.element_count(); ++e) {
      const Vec3 v(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1));
      const Vec3 w(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1));
      cloud.set_motion(e, speed * v, (1e-3 / cloud.time_step()) * w.normalized());
    }
    const std::string what = std::to_string(spheres) + "R cloud";
    compare(cloud, 300, what.c_str());
  }
}

// Thin segments: at 8 threads a cloud of 512 elements is split into 8 segments of one chunk (64
// elements, simulation.cpp's kChunk) each, thinner than the reach of a contact, so that pairs join
// segments that are not neighbours (a row in segment 0, its partner in segment 2 or later). Each
// such cross pair is computed by the row's segment and awaited by the partner's, across the
// segments between. Tolerance: 0 (exact), against one thread.
TEST(Determinism, ThinSegmentsWhosePairsSkipASegmentAreBitIdentical) {
  Simulation base = clump_cloud(512, 11);
  PortableRng rng(5);
  const double speed = 0.2 * 0.01 / (300 * base.time_step());
  for (int e = 0; e < base.element_count(); ++e) {
    const Vec3 v(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1));
    base.set_motion(e, speed * v, (1e-3 / base.time_step()) * v.normalized());
  }
  Simulation probe = base;
  probe.step(1);
  constexpr int kChunk = 64;
  const std::vector<int>& elem = probe.sphere_elements();
  const std::vector<int>& pi = probe.neighbor_list().pair_i();
  const std::vector<int>& pj = probe.neighbor_list().partner();
  int skipping = 0;
  for (std::size_t p = 0; p < pi.size(); ++p) skipping += elem[pj[p]] / kChunk - elem[pi[p]] / kChunk >= 2;
  std::printf("determinism: %d of %zu listed pairs join chunks two or more apart\n", skipping, pi.size());
  ASSERT_GT(skipping, 0);
  const RunState reference = run_for(base, 1, 300);
  EXPECT_GT(reference.contacts, 10);
  EXPECT_GE(reference.builds, 2);
  for (int threads : {4, 8}) {
    const std::string what = "thin segments at " + std::to_string(threads) + " threads";
    expect_identical(reference, run_for(base, threads, 300), what.c_str());
  }
}

// The whole-sample setters of the REFD radius control and FIRE run on the threads from 2,048
// elements (scale_element_radii, for_element_ranges): on 3,000 3R elements at 2 threads they must
// leave exactly the state the one-element setters leave, and the runs after must agree bit for bit.
TEST(Determinism, WholeSampleSettersMatchTheOneElementOnesOnTheThreads) {
  Simulation base = clump_cloud(3000, 5);
  base.set_threads(2);
  std::vector<double> radii(base.element_count());
  for (int e = 0; e < base.element_count(); ++e) radii[e] = base.element_radius(e);
  const double speed = 0.01 * 0.01 / base.time_step();  // 1 % of the 1 cm box per step
  PortableRng rng(11);
  std::vector<Vec3> v(base.element_count()), w(base.element_count());
  for (int e = 0; e < base.element_count(); ++e) {
    v[e] = speed * Vec3(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1));
    w[e] = (1e-3 / base.time_step()) * Vec3(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1));
  }

  Simulation one = base, whole = base;
  for (int e = 0; e < one.element_count(); ++e) {
    one.set_element_radius(e, radii[e] * 1.5);
    one.set_motion(e, v[e], w[e]);
  }
  whole.scale_element_radii(radii, 1.5);
  whole.for_element_ranges([&](int begin, int end) {
    for (int e = begin; e < end; ++e) whole.set_motion(e, v[e], w[e]);
  });
  // The one pass of REFD's FIRE stages: the motion written inside scale_element_radii.
  Simulation fused = base;
  fused.scale_element_radii(radii, 1.5, [&](int e, Vec3& ve, Vec3& we) {
    ve = v[e];
    we = w[e];
  });
  EXPECT_TRUE(bit_identical(one.sphere_positions(), whole.sphere_positions()));
  EXPECT_TRUE(bit_identical(one.sphere_radii(), whole.sphere_radii()));
  EXPECT_TRUE(bit_identical(one.sphere_positions(), fused.sphere_positions()));
  const RunState a = run_for(one, 2, 200);
  const RunState b = run_for(whole, 2, 200);
  const RunState c = run_for(fused, 2, 200);
  EXPECT_GT(a.contacts, 0);  // the grown elements touch
  expect_identical(a, b, "whole-sample setters vs one-element setters");
  expect_identical(a, c, "radii and motion in one pass vs one-element setters");
}

TEST(Determinism, UnsupportedSimdTargetIsRefusedNamingTheSupportedOnes) {
  const std::vector<dem::simd::Target> targets = dem::simd::supported();
  for (dem::simd::Target t : {dem::simd::Target::sse2, dem::simd::Target::sse4, dem::simd::Target::avx2,
                              dem::simd::Target::avx512}) {
    if (std::find(targets.begin(), targets.end(), t) != targets.end()) continue;
    try {
      dem::simd::set_active(t);
      ADD_FAILURE() << dem::simd::name(t) << " accepted although not supported";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(dem::simd::name(t)), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("scalar"), std::string::npos) << e.what();
    }
  }
  EXPECT_EQ(dem::simd::parse("avx2"), dem::simd::Target::avx2);
  EXPECT_FALSE(dem::simd::parse("neon").has_value());
}

// ------------------------------------------------------------------------------------------------
// (8) Simple-cubic lattice of 5 x 5 x 5 equal spheres (R = 2^-10 m, dyadic so that the lattice and the
// walls are exact), in a box whose six walls just touch it. The x and y walls stay fixed; the z walls
// compress the lattice. Each of the n^2 columns is a chain of n - 1 sphere-sphere springs
// (K_n = E_c R R / (R + R) = E_c R / 2, eq. 3) and 2 sphere-wall springs (E_c R / 2, eq. 6) in series:
// K_col = (E_c R / 2) / (n + 1), so sigma_zz = n^2 K_col Delta / A with Delta the total wall
// displacement and A = (2 R n)^2. Lateral contacts stay at exactly zero overlap (the lattice stays
// cubic, no tangential motion, friction irrelevant).
struct Lattice {
  static constexpr int n = 5;
  static constexpr double R = 1.0 / 1024.0;
  static constexpr double L = 2.0 * R * n;
  Simulation sim;
  explicit Lattice(const Material& m) : sim(m) {
    const int t = sim.add_template(ElementTemplate::standard(1, 0.0));
    for (int k = 0; k < n; ++k)
      for (int j = 0; j < n; ++j)
        for (int i = 0; i < n; ++i) sim.add_element(t, R, Vec3(R * (1 + 2 * i), R * (1 + 2 * j), R * (1 + 2 * k)));
    sim.set_walls(WallBox(Vec3::Zero(), Vec3::Constant(L)));
    sim.set_time_step(sim.stable_time_step());
  }
  double column_stiffness() const { return 0.5 * sim.material().contact_modulus * R / (n + 1); }
  double stress_for(double delta) const { return n * n * column_stiffness() * delta / (L * L); }
  double delta() const { return L - sim.walls().length(2); }
  // The lattice is still cubic: x, y of every sphere unchanged, lateral walls unloaded.
  void expect_cubic() const {
    for (int e = 0; e < sim.element_count(); ++e) {
      const int i = e % n, j = (e / n) % n;
      EXPECT_NEAR(sim.positions()[e][0], R * (1 + 2 * i), 1e-12 * R);
      EXPECT_NEAR(sim.positions()[e][1], R * (1 + 2 * j), 1e-12 * R);
    }
    for (int a = 0; a < 2; ++a)
      for (int s = 0; s < 2; ++s) EXPECT_EQ(sim.walls().wall(a, s).force, 0.0);
  }
};

// Displacement control: the z walls move inward slowly (500 steps per increment), stop, and the
// lattice settles with damping 0.2 for 20,000 steps; then both z wall stresses are compared with
// n^2 K_col Delta / A. Tolerance 1% (the brief's; a wrong stiffness factor is a >= 15% error).
TEST(Lattice, SimpleCubicStiffnessUnderDisplacementControl) {
  Material m;
  m.friction_deg = 19.0;
  m.local_damping = 0.2;
  Lattice lat(m);
  Simulation& sim = lat.sim;
  const double increment = 2e-4 * Lattice::L;  // total wall displacement per stage: strain 2e-4
  double worst = 0.0;
  for (int stage = 1; stage <= 3; ++stage) {
    const int move_steps = 500;
    sim.walls().set_velocity(2, 0.5 * increment / (move_steps * sim.time_step()));
    sim.step(move_steps);
    sim.walls().set_fixed(2);
    sim.step(20000);
    const double delta = lat.delta();
    EXPECT_NEAR(delta, stage * increment, 1e-9 * increment);
    const double expected = lat.stress_for(delta);
    for (int s = 0; s < 2; ++s) {
      const double got = sim.walls().wall(2, s).stress;
      worst = std::max(worst, std::abs(got / expected - 1.0));
      EXPECT_NEAR(got, expected, 0.01 * expected) << "stage " << stage << " side " << s;
      EXPECT_EQ(sim.walls().wall(2, s).contacts, Lattice::n * Lattice::n);
    }
    lat.expect_cubic();
  }
  EXPECT_LT(sim.unbalanced_force_ratio(), 1e-3);
  std::printf("lattice (displacement): worst relative stress error %.3g\n", worst);
}

// Stress control: the z walls are servo-controlled to 10, 20, 40 kPa in turn; once settled, the
// total wall displacement is compared with sigma A / (n^2 K_col). Tolerance 1%.
TEST(Lattice, SimpleCubicStiffnessUnderServoControl) {
  Material m;
  m.local_damping = 0.2;
  Lattice lat(m);
  Simulation& sim = lat.sim;
  double worst = 0.0;
  for (double target : {10e3, 20e3, 40e3}) {
    const double expected_delta = target * Lattice::L * Lattice::L / (Lattice::n * Lattice::n * lat.column_stiffness());
    // Cap: the whole stage's travel in no fewer than ~2,000 steps.
    sim.walls().set_stress(2, target, expected_delta / (2000 * sim.time_step()), 0.3);
    sim.step(30000);
    const double delta = lat.delta();
    worst = std::max(worst, std::abs(delta / expected_delta - 1.0));
    EXPECT_NEAR(delta, expected_delta, 0.01 * expected_delta) << "target " << target;
    for (int s = 0; s < 2; ++s) EXPECT_NEAR(sim.walls().wall(2, s).stress, target, 0.01 * target);
    lat.expect_cubic();
  }
  std::printf("lattice (servo): worst relative displacement error %.3g\n", worst);
}

// ------------------------------------------------------------------------------------------------
// Observables.

// Porosity = 1 - sum of union volumes / box volume. Analytic volumes: a 1R sphere 4/3 pi R^3; a 2R
// element with ang = 1.4 (disjoint spheres) 8/3 pi R^3; a 2R element with ang = 0.5 (centres R apart)
// 2 * 4/3 pi R^3 - lens, lens = pi (4R + d)(2R - d)^2 / 12 = 5/12 pi R^3, i.e. 9/4 pi R^3.
// Tolerance 1e-10 absolute on porosity (union volumes are exact to ~1e-10 relative).
TEST(Observables, PorosityOfKnownConfiguration) {
  Material m;
  Simulation sim(m);
  const int s1 = sim.add_template(ElementTemplate::standard(1, 0.0));
  const int s2far = sim.add_template(ElementTemplate::standard(2, 1.4));
  const int s2lens = sim.add_template(ElementTemplate::standard(2, 0.5));
  const double L = 0.1;
  sim.set_walls(WallBox(Vec3::Zero(), Vec3(L, 2 * L, 0.5 * L)));
  double solid = 0.0;
  const double radii[] = {0.004, 0.005, 0.006};
  for (int k = 0; k < 3; ++k) {
    const double R = radii[k];
    const double R3 = R * R * R;
    sim.add_element(s1, R, Vec3(0.02, 0.02 + 0.06 * k, 0.025));
    sim.add_element(s2far, R, Vec3(0.05, 0.02 + 0.06 * k, 0.025));
    sim.add_element(s2lens, R, Vec3(0.08, 0.02 + 0.06 * k, 0.025));
    solid += (4.0 / 3.0 + 8.0 / 3.0 + 9.0 / 4.0) * kPi * R3;
  }
  const double box = L * 2 * L * 0.5 * L;
  EXPECT_NEAR(sim.solid_volume(), solid, 1e-10 * solid);
  EXPECT_NEAR(sim.porosity(), 1.0 - solid / box, 1e-10);
  // The porosity follows the walls.
  sim.walls().wall(2, 1).position = 0.25 * L;
  EXPECT_NEAR(sim.porosity(), 1.0 - solid / (0.5 * box), 1e-10);
}

// Hand-made contacts: a triangle of three 1R spheres (3 contacts), a pair (1), an isolated sphere (0),
// and a 2R element (ang = 1) with a 1R sphere overlapping both of its spheres (2 sphere contacts):
// 6 contacts among 8 elements, z = 2 * 6 / 8 = 1.5 exactly.
TEST(Observables, CoordinationNumberOfHandMadeConfiguration) {
  Material m;
  Simulation sim(m);
  const int s1 = sim.add_template(ElementTemplate::standard(1, 0.0));
  const int s2 = sim.add_template(ElementTemplate::standard(2, 1.0));
  const double R = 1e-3, d = 1.9e-3;
  sim.add_element(s1, R, Vec3(0, 0, 0));
  sim.add_element(s1, R, Vec3(d, 0, 0));
  sim.add_element(s1, R, Vec3(0.5 * d, d * std::sqrt(3.0) / 2.0, 0));
  sim.add_element(s1, R, Vec3(0.02, 0, 0));
  sim.add_element(s1, R, Vec3(0.02 + 1.8e-3, 0, 0));
  sim.add_element(s1, R, Vec3(0.04, 0, 0));
  const int g = sim.add_element(s2, R, Vec3(0.06, 0, 0), Quat(Eigen::AngleAxisd(0.3, Vec3(1, 2, 3).normalized())));
  const Vec3 c0 = sim.sphere_positions()[sim.sphere_begin(g)];
  const Vec3 c1 = sim.sphere_positions()[sim.sphere_begin(g) + 1];
  ASSERT_NEAR((c1 - c0).norm(), 2.0 * R, 1e-12);
  const Vec3 axis = (c1 - c0).normalized();
  const Vec3 perp = axis.cross(Vec3(0, 0, 1)).normalized();
  sim.add_element(s1, R, 0.5 * (c0 + c1) + 1.5 * R * perp);  // 1.80 R from both sphere centres
  for (int e = 0; e < sim.element_count(); ++e) sim.set_prescribed(e, true);
  sim.step();
  EXPECT_EQ(sim.sphere_contact_count(), 6);
  EXPECT_EQ(sim.coordination_number(), 1.5);
}

// A single contact pair: each element's resultant is the contact force, so mean |resultant| / mean
// contact force = 1 (tolerance 1e-12). A packing settled with damping 0.2 (walls held fixed after
// the servo) has a ratio < 0.01.
TEST(Observables, UnbalancedForceRatio) {
  {
    Material m;
    Simulation sim(m);
    const int s1 = sim.add_template(ElementTemplate::standard(1, 0.0));
    sim.add_element(s1, 1e-3, Vec3(0, 0, 0));
    sim.add_element(s1, 0.7e-3, Vec3(1.65e-3, 0.1e-3, 0));
    EXPECT_EQ(sim.unbalanced_force_ratio(), 0.0);  // no contacts evaluated yet
    sim.step();
    ASSERT_EQ(sim.sphere_contact_count(), 1);
    EXPECT_NEAR(sim.unbalanced_force_ratio(), 1.0, 1e-12);
  }
  {
    // Stop the servo compression as soon as every wall stress is within 1% of the target, whatever
    // the dynamics (the ratio is then still ~0.02); then let it settle under the servo for 6,000 steps.
    // (Fixing the walls instead would let this barely-jammed packing creep and unload: its volumetric
    // strain at 100 kPa is only ~1e-4.)
    test::PackingOptions o;
    o.ufr_stop = 1e9;
    o.stress_stop = 0.01;
    test::PackingResult pr;
    Simulation sim = test::make_packing(o, &pr);
    ASSERT_TRUE(pr.converged);
    const double before = sim.unbalanced_force_ratio();
    sim.step(6000);
    const double after = sim.unbalanced_force_ratio();
    std::printf("unbalanced force ratio: %.4g when the stresses first reach target, %.4g after settling\n", before,
                after);
    EXPECT_LT(after, 0.01);
    EXPECT_GT(sim.sphere_contact_count(), sim.element_count());
    EXPECT_NEAR(sim.walls().mean_stress(), o.stress, 0.01 * o.stress);
  }
}

// Prescribed rotations of known angles: element_rotation = |w| n dt (folded into [0, pi] as the net
// rotation angle), mean_rotation their mean. Also a free isotropic sphere (exact free rotation).
// Tolerance 1e-9 rad (the composed quaternions accumulate ~1e-14 rad of rounding).
TEST(Observables, ElementAndMeanRotation) {
  Material m;
  Simulation sim(m);
  const int s1 = sim.add_template(ElementTemplate::standard(1, 0.0));
  const int s2 = sim.add_template(ElementTemplate::standard(2, 0.7));
  const int s3 = sim.add_template(ElementTemplate::standard(3, 0.7));
  const double dt = 1e-5;
  const int n = 1000;
  const double T = n * dt;
  const Vec3 axis_a = Vec3(1, -2, 0.5).normalized(), axis_b = Vec3(0, 0, 1), axis_c = Vec3(-3, 1, 2).normalized();
  const Quat q0(Eigen::AngleAxisd(0.7, Vec3(0.2, 0.3, 0.9).normalized()));
  const int a = sim.add_element(s2, 1e-3, Vec3(0, 0, 0), q0, Vec3::Zero(), (1.0 / T) * axis_a);  // 1 rad
  const int b = sim.add_element(s3, 1e-3, Vec3(0.01, 0, 0), Quat::Identity(), Vec3::Zero(), (2.5 / T) * axis_b);
  const int c = sim.add_element(s2, 1e-3, Vec3(0.02, 0, 0), q0, Vec3::Zero(), (4.0 / T) * axis_c);  // 4 rad
  sim.add_element(s1, 1e-3, Vec3(0.03, 0, 0), q0, Vec3(0.1, 0, 0), 3.0 / T * axis_c);  // free, isotropic
  sim.set_prescribed(a, true);
  sim.set_prescribed(b, true);
  sim.set_prescribed(c, true);
  sim.set_time_step(dt);
  for (int e = 0; e < 4; ++e) EXPECT_NEAR(sim.element_rotation(e), 0.0, 1e-12);
  sim.step(n);
  const double expect[4] = {1.0, 2.5, 2.0 * kPi - 4.0, 3.0};
  for (int e = 0; e < 4; ++e) EXPECT_NEAR(sim.element_rotation(e), expect[e], 1e-9) << "element " << e;
  EXPECT_NEAR(sim.mean_rotation(), (expect[0] + expect[1] + expect[2] + expect[3]) / 4.0, 1e-9);
  // The rotation is about the prescribed axis: orientation = R(angle, axis) q0.
  const Quat qa = Quat(Eigen::AngleAxisd(1.0, axis_a)) * q0;
  EXPECT_NEAR(qa.angularDistance(sim.orientations()[a]), 0.0, 1e-9);
  // A new reference zeroes the measure.
  sim.set_rotation_reference();
  EXPECT_NEAR(sim.mean_rotation(), 0.0, 1e-12);
  sim.step(n / 10);
  EXPECT_NEAR(sim.element_rotation(a), 0.1, 1e-9);
}

// The rotation path against prescribed rotations of known angles: turned by 4 rad in 40 pieces of
// 0.1 rad, the net angle is 2 pi - 4 but the path 4 rad; turned by 1 rad and back, the net angle is 0
// and the path 2 rad. Accumulated more rarely than the turns reverse, the path is only the net part
// (it resolves rotation at its interval, no finer). A checkpoint taken in the middle resumes the
// same path bit for bit. Tolerance 1e-9 rad, as above.
TEST(Observables, RotationPathCountsRotationBackAndForth) {
  Material m;
  Simulation sim(m);
  const int s2 = sim.add_template(ElementTemplate::standard(2, 0.7));
  const double dt = 1e-5;
  const int n = 1000;  // steps per turn of 1 rad for element a
  const double T = n * dt;
  const Vec3 axis_a = Vec3(1, -2, 0.5).normalized(), axis_b = Vec3(-3, 1, 2).normalized();
  const int a = sim.add_element(s2, 1e-3, Vec3(0, 0, 0), Quat::Identity(), Vec3::Zero(), (1.0 / T) * axis_a);
  const int b = sim.add_element(s2, 1e-3, Vec3(0.01, 0, 0), Quat::Identity(), Vec3::Zero(), (2.0 / T) * axis_b);
  sim.set_prescribed(a, true);
  sim.set_prescribed(b, true);
  sim.set_time_step(dt);
  sim.set_rotation_reference();
  EXPECT_EQ(sim.mean_rotation_path(), 0.0);
  // a: 1 rad forward then 1 rad back; b: 4 rad forward (2 rad per n steps). Every 50 steps.
  std::string checkpoint;
  for (int k = 1; k <= 2 * n; ++k) {
    if (k == n + 1) sim.set_angular_velocity(a, (-1.0 / T) * axis_a);
    sim.step();
    if (k % 50 == 0) sim.accumulate_rotation_path();
    if (k == n + 500) {
      dem::BinaryWriter w;
      sim.save_state(w);
      checkpoint = w.bytes();
    }
  }
  EXPECT_NEAR(sim.element_rotation(a), 0.0, 1e-9);
  EXPECT_NEAR(sim.element_rotation(b), 2.0 * kPi - 4.0, 1e-9);
  EXPECT_NEAR(sim.mean_rotation(), (2.0 * kPi - 4.0) / 2.0, 1e-9);
  EXPECT_NEAR(sim.mean_rotation_path(), (2.0 + 4.0) / 2.0, 1e-9);
  const double path = sim.mean_rotation_path();

  // Resumed from the checkpoint at step n + 500: the same path, bit for bit.
  Simulation resumed(m);
  dem::BinaryReader r(checkpoint);
  resumed.load_state(r);
  for (int k = n + 501; k <= 2 * n; ++k) {
    resumed.step();
    if (k % 50 == 0) resumed.accumulate_rotation_path();
  }
  EXPECT_EQ(resumed.mean_rotation_path(), path);

  // Between accumulations the path adds each element's net rotation since the last one; a new
  // reference restarts it from zero.
  sim.set_rotation_reference();
  sim.step(n / 10);
  EXPECT_NEAR(sim.mean_rotation_path(), (0.1 + 0.2) / 2.0, 1e-9);
  sim.set_rotation_reference();
  EXPECT_EQ(sim.mean_rotation_path(), 0.0);
  // Accumulated only once over a turn and back, the path is the net angle: it resolves no finer.
  sim.set_angular_velocity(a, (1.0 / T) * axis_a);
  sim.step(n);
  sim.set_angular_velocity(a, (-1.0 / T) * axis_a);
  sim.step(n);
  sim.accumulate_rotation_path();
  EXPECT_NEAR(sim.element_rotation(a), 0.0, 1e-9);
  EXPECT_NEAR(sim.mean_rotation_path(), sim.mean_rotation(), 1e-9);
}

// KE = 1/2 M v^2 + 1/2 w . I w with analytic inertia: a 1R sphere (I = 2/5 m R^2) and a 2R element
// with ang = 1.4 (two disjoint spheres at +-1.4 R: I_axis = 2 * 2/5 m_s R^2, I_perp = 2 (2/5 m_s R^2 +
// m_s (1.4 R)^2)), at a random orientation, spinning about an oblique axis. Tolerance 1e-9 relative
// (union mass properties are exact to ~1e-10).
TEST(Observables, KineticEnergyAnalytic) {
  Material m;
  Simulation sim(m);
  const int s1 = sim.add_template(ElementTemplate::standard(1, 0.0));
  const int s2 = sim.add_template(ElementTemplate::standard(2, 1.4));
  const double R = 2e-3, rho = m.density;
  const double ms = rho * 4.0 / 3.0 * kPi * R * R * R;
  const Vec3 v1(0.3, -0.4, 1.2), w1(100, 200, -50);
  sim.add_element(s1, R, Vec3(0, 0, 0), Quat::Identity(), v1, w1);
  const double ke1 = 0.5 * ms * v1.squaredNorm() + 0.5 * 0.4 * ms * R * R * w1.squaredNorm();
  EXPECT_NEAR(sim.kinetic_energy(), ke1, 1e-9 * ke1);

  const Quat q(Eigen::AngleAxisd(1.1, Vec3(0.3, -0.5, 0.8).normalized()));
  const Vec3 v2(-0.2, 0.1, 0.05);
  const int e2 = sim.add_element(s2, R, Vec3(0.05, 0, 0), q, v2, Vec3::Zero());
  const Vec3 c0 = sim.sphere_positions()[sim.sphere_begin(e2)];
  const Vec3 c1 = sim.sphere_positions()[sim.sphere_begin(e2) + 1];
  ASSERT_NEAR((c1 - c0).norm(), 2.8 * R, 1e-12);
  const Vec3 axis = (c1 - c0).normalized();
  const Vec3 perp = axis.cross(Vec3(1, 2, 3)).normalized();
  const double wa = 300.0, wp = 700.0;
  sim.set_angular_velocity(e2, wa * axis + wp * perp);
  const double i_axis = 2.0 * 0.4 * ms * R * R;
  const double i_perp = 2.0 * (0.4 * ms * R * R + ms * 1.96 * R * R);
  const double ke2 = 0.5 * 2.0 * ms * v2.squaredNorm() + 0.5 * i_axis * wa * wa + 0.5 * i_perp * wp * wp;
  EXPECT_NEAR(sim.kinetic_energy(), ke1 + ke2, 1e-9 * (ke1 + ke2));
  EXPECT_NEAR(sim.element_mass(e2), 2.0 * ms, 1e-10 * ms);
}

}  // namespace
}  // namespace dem
