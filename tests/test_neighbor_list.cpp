// Tests of the Verlet neighbor list: exactness against brute force, CSR layout and transpose, thread
// independence, bounded candidates per sphere, same-element exclusion, history carry-over across
// rebuilds, the rebuild criterion (no contact is ever missed, also while radii grow), and the near
// list's skipped pairs changing no bit.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <set>
#include <utility>
#include <vector>

#include "dem/contact_law.hpp"
#include "dem/element_template.hpp"
#include "dem/neighbor_list.hpp"
#include "dem/simulation.hpp"
#include "test_support.hpp"

namespace dem {
namespace {

struct Cloud {
  std::vector<Vec3> pos;
  std::vector<double> radius;
  std::vector<int> element;
};

using PairSet = std::set<std::pair<int, int>>;

// Same predicate as the list (strict <, same arithmetic), so borderline pairs cannot differ.
PairSet brute_force(const Cloud& c, double skin) {
  PairSet out;
  const int n = static_cast<int>(c.pos.size());
  for (int i = 0; i < n; ++i)
    for (int j = i + 1; j < n; ++j) {
      if (c.element[i] == c.element[j]) continue;
      const double reach = c.radius[i] + c.radius[j] + skin;
      if ((c.pos[j] - c.pos[i]).squaredNorm() < reach * reach) out.insert({i, j});
    }
  return out;
}

// Spheres uniform in a cube, radii uniform in [rmin, rmax]; element ids either consecutive groups of
// 1..4 spheres (as in a Simulation) or drawn at random among n/3 ids (non-contiguous sharing).
Cloud random_cloud(int n, double side, double rmin, double rmax, bool random_ids, std::uint64_t seed) {
  test::Rng rng(seed);
  Cloud c;
  int id = 0, left = 0;
  for (int i = 0; i < n; ++i) {
    c.pos.push_back(rng.in_box(Vec3::Zero(), Vec3::Constant(side)));
    c.radius.push_back(rng.uniform(rmin, rmax));
    if (random_ids) {
      c.element.push_back(rng.index(std::max(1, n / 3)));
    } else {
      if (left == 0) {
        ++id;
        left = 1 + rng.index(4);
      }
      c.element.push_back(id);
      --left;
    }
  }
  return c;
}

// Full structural check of a built list against the brute-force set.
void expect_matches(const NeighborList& nl, const Cloud& c, double skin, const char* what) {
  const int n = static_cast<int>(c.pos.size());
  const PairSet expected = brute_force(c, skin);
  const auto& rs = nl.row_start();
  ASSERT_EQ(static_cast<int>(rs.size()), n + 1) << what;
  ASSERT_EQ(rs[0], 0) << what;
  ASSERT_EQ(rs[n], nl.pair_count()) << what;
  ASSERT_EQ(static_cast<int>(nl.pair_i().size()), nl.pair_count()) << what;
  ASSERT_EQ(static_cast<int>(nl.history().size()), nl.pair_count()) << what;
  PairSet got;
  bool rows_ok = true;
  for (int i = 0; i < n; ++i) {
    rows_ok = rows_ok && rs[i] <= rs[i + 1];
    for (int p = rs[i]; p < rs[i + 1]; ++p) {
      const int j = nl.partner()[p];
      rows_ok = rows_ok && j > i && nl.pair_i()[p] == i && c.element[j] != c.element[i];
      if (p > rs[i]) rows_ok = rows_ok && nl.partner()[p - 1] < j;  // strictly ascending
      got.insert({i, j});
    }
  }
  EXPECT_TRUE(rows_ok) << what << ": row layout (sorted, j > i, pair_i, different elements)";
  EXPECT_EQ(static_cast<int>(got.size()), nl.pair_count()) << what << ": duplicate pairs";
  EXPECT_EQ(got, expected) << what << ": " << got.size() << " listed vs " << expected.size() << " brute force";
  // Transpose: column s lists exactly the slots p with partner[p] == s, ascending.
  const auto& cs = nl.col_start();
  ASSERT_EQ(static_cast<int>(cs.size()), n + 1) << what;
  ASSERT_EQ(cs[n], nl.pair_count()) << what;
  bool cols_ok = true;
  std::vector<int> seen(nl.pair_count(), 0);
  for (int s = 0; s < n; ++s)
    for (int k = cs[s]; k < cs[s + 1]; ++k) {
      const int p = nl.col_pair()[k];
      cols_ok = cols_ok && p >= 0 && p < nl.pair_count() && nl.partner()[p] == s;
      if (k > cs[s]) cols_ok = cols_ok && nl.col_pair()[k - 1] < p;
      if (p >= 0 && p < nl.pair_count()) ++seen[p];
    }
  EXPECT_TRUE(cols_ok) << what << ": transpose";
  EXPECT_TRUE(std::all_of(seen.begin(), seen.end(), [](int v) { return v == 1; })) << what << ": transpose cover";
  EXPECT_TRUE(nl.reference_positions() == c.pos) << what;
}

// Exact set equality with the O(N^2) list on three clouds (dense with clumps, dense with random
// shared ids, and a dilute cloud spread over 1 m with a dense cluster, which forces the grid to
// coarsen its cells), with 1 and 2 threads. Tolerance: exact.
TEST(NeighborList, BuildEqualsBruteForce) {
  struct Case {
    const char* name;
    Cloud cloud;
    double skin;
  };
  std::vector<Case> cases;
  cases.push_back({"dense clumps", random_cloud(3000, 0.03, 0.5e-3, 1.0e-3, false, 1), 0.15e-3});
  cases.push_back({"random shared ids", random_cloud(2000, 0.025, 0.3e-3, 1.2e-3, true, 2), 0.2e-3});
  Cloud dilute = random_cloud(400, 1.0, 0.5e-3, 1.0e-3, false, 3);
  const Cloud cluster = random_cloud(600, 0.01, 0.5e-3, 1.0e-3, false, 4);
  for (std::size_t k = 0; k < cluster.pos.size(); ++k) {
    dilute.pos.push_back(cluster.pos[k] + Vec3::Constant(0.5));
    dilute.radius.push_back(cluster.radius[k]);
    dilute.element.push_back(10000 + cluster.element[k]);
  }
  cases.push_back({"dilute + cluster", dilute, 0.15e-3});
  cases.push_back({"one sphere", random_cloud(1, 0.01, 1e-3, 1e-3, false, 5), 1e-4});
  Cloud same = random_cloud(50, 0.002, 1e-3, 1e-3, false, 6);
  std::fill(same.element.begin(), same.element.end(), 7);  // all one element: nothing listed
  cases.push_back({"all one element", same, 1e-4});

  for (const Case& c : cases)
    for (int threads : {1, 2}) {
      NeighborList nl;
      nl.set_skin(c.skin);
      nl.build(c.cloud.pos, c.cloud.radius, c.cloud.element, threads);
      const std::string what = std::string(c.name) + ", threads " + std::to_string(threads);
      expect_matches(nl, c.cloud, c.skin, what.c_str());
      if (std::string(c.name) == "all one element") {
        EXPECT_EQ(nl.pair_count(), 0);
      }
      if (std::string(c.name) == "dense clumps") {
        EXPECT_GT(nl.pair_count(), 3000);  // not vacuous
      }
    }
}

// A rebuild after the spheres moved still equals brute force, and the list is rebuilt only when some
// sphere moved more than skin / 2.
TEST(NeighborList, RebuildAfterMotionAndCriterion) {
  Cloud c = random_cloud(2000, 0.025, 0.5e-3, 1.0e-3, false, 11);
  const double skin = 0.2e-3;
  NeighborList nl;
  nl.set_skin(skin);
  EXPECT_TRUE(nl.needs_rebuild(0.0));  // never built
  nl.build(c.pos, c.radius, c.element, 2);
  EXPECT_FALSE(nl.needs_rebuild(0.0));
  EXPECT_FALSE(nl.needs_rebuild(0.5 * skin));
  EXPECT_TRUE(nl.needs_rebuild(0.5 * skin * (1 + 1e-12)));
  test::Rng rng(12);
  for (Vec3& x : c.pos) x += rng.in_cube(1e-3);
  nl.build(c.pos, c.radius, c.element, 2);
  expect_matches(nl, c, skin, "after motion");
  EXPECT_EQ(nl.build_count(), 2);
}

// Same positions, 1..4 threads: every vector of the list is identical (exact ==).
TEST(NeighborList, ThreadCountIndependent) {
  const Cloud c = random_cloud(5000, 0.035, 0.5e-3, 1.0e-3, false, 21);
  NeighborList ref;
  ref.set_skin(0.15e-3);
  ref.build(c.pos, c.radius, c.element, 1);
  for (int threads : {2, 3, 4}) {
    NeighborList nl;
    nl.set_skin(0.15e-3);
    nl.build(c.pos, c.radius, c.element, threads);
    EXPECT_EQ(nl.row_start(), ref.row_start()) << threads;
    EXPECT_EQ(nl.partner(), ref.partner()) << threads;
    EXPECT_EQ(nl.pair_i(), ref.pair_i()) << threads;
    EXPECT_EQ(nl.col_start(), ref.col_start()) << threads;
    EXPECT_EQ(nl.col_pair(), ref.col_pair()) << threads;
  }
}

// O(N) memory/work proxy (no timing): at fixed number density the number of listed candidate pairs
// per sphere does not grow with N. N = 1,000 vs 8,000 in cubes of the same density: pairs/N within
// 20% (boundary spheres have fewer neighbours, so the small system is a few % lower), and both
// within 25% of the bulk Poisson expectation (rho / 2) E[4/3 pi (r_i + r_j + skin)^3].
TEST(NeighborList, CandidatesPerSphereBoundedAtFixedDensity) {
  const double rmin = 0.5e-3, rmax = 1.0e-3, skin = 0.15e-3;
  const double rho = 6.0e8;  // spheres per m^3
  // E[(r_i + r_j + s)^3] for independent uniform radii, by quadrature.
  double m3 = 0.0;
  const int q = 400;
  for (int a = 0; a < q; ++a)
    for (int b = 0; b < q; ++b) {
      const double ri = rmin + (rmax - rmin) * (a + 0.5) / q, rj = rmin + (rmax - rmin) * (b + 0.5) / q;
      m3 += std::pow(ri + rj + skin, 3);
    }
  m3 /= q * q;
  const double bulk = 0.5 * rho * 4.0 / 3.0 * std::numbers::pi * m3;
  double per[2];
  int k = 0;
  for (int n : {1000, 8000}) {
    const Cloud c = random_cloud(n, std::cbrt(n / rho), rmin, rmax, false, 31 + n);
    NeighborList nl;
    nl.set_skin(skin);
    nl.build(c.pos, c.radius, c.element, 2);
    per[k++] = static_cast<double>(nl.pair_count()) / n;
  }
  std::printf("candidates per sphere: N=1000 %.3f, N=8000 %.3f, bulk %.3f\n", per[0], per[1], bulk);
  EXPECT_NEAR(per[1] / per[0], 1.0, 0.2);
  EXPECT_NEAR(per[0] / bulk, 1.0, 0.25);
  EXPECT_NEAR(per[1] / bulk, 1.0, 0.25);
}

// Spheres of one element never form a pair; in a Simulation an element whose spheres overlap feels no
// force from itself (exactly zero force and torque), and two such elements touching by one sphere pair
// make exactly one contact.
TEST(NeighborList, SameElementPairsNeverInteract) {
  Material m;
  m.local_damping = 0.0;
  Simulation sim(m);
  const int t3 = sim.add_template(ElementTemplate::standard(3, 0.5));  // spheres overlap deeply
  const int t4 = sim.add_template(ElementTemplate::standard(4, 0.5));
  const double R = 1e-3;
  const Vec3 v(0.3, -0.1, 0.2), w(400.0, -300.0, 250.0);
  const int a = sim.add_element(t3, R, Vec3(0, 0, 0), Quat::Identity(), v, w);
  const int b = sim.add_element(t4, R, Vec3(0.02, 0, 0), Quat::Identity(), -v, w);
  ASSERT_LT((sim.sphere_positions()[0] - sim.sphere_positions()[1]).norm(), 2 * R);  // overlapping
  const Vec3 p0 = sim.linear_momentum();
  for (int s = 0; s < 200; ++s) {
    sim.step();
    ASSERT_EQ(sim.neighbor_list().pair_count(), 0) << "step " << s;
    ASSERT_EQ(sim.sphere_contact_count(), 0);
    ASSERT_EQ(sim.forces()[a], Vec3::Zero());
    ASSERT_EQ(sim.torques()[a], Vec3::Zero());
    ASSERT_EQ(sim.forces()[b], Vec3::Zero());
    ASSERT_EQ(sim.torques()[b], Vec3::Zero());
  }
  EXPECT_EQ(sim.velocities()[a], v);
  EXPECT_EQ(sim.linear_momentum(), p0);

  // Two 2R elements (ang 0.5: each pair of own spheres overlaps), end to end with one overlapping
  // sphere pair: one contact, one listed pair's force, equal and opposite element forces.
  Simulation two(m);
  const int t2 = two.add_template(ElementTemplate::standard(2, 0.5));
  const int e0 = two.add_element(t2, R, Vec3(0, 0, 0));
  const Vec3 c0 = two.sphere_positions()[0], c1 = two.sphere_positions()[1];
  const Vec3 axis = (c1 - c0).normalized();  // c1 = centre + 0.5 R axis
  // The second element on the same axis, same orientation: its near sphere at c1 + 1.9 R axis.
  const int e1 = two.add_element(t2, R, c1 + 2.4 * R * axis);
  two.set_prescribed(e0, true);
  two.set_prescribed(e1, true);
  two.step();
  EXPECT_EQ(two.sphere_contact_count(), 1);
  EXPECT_EQ(two.forces()[e0], -two.forces()[e1]);
  EXPECT_NEAR(two.forces()[e0].norm(), pair_normal_stiffness(m.contact_modulus, R, R) * 0.1 * R, 1e-9);
}

// History carry-over. Sphere B slides on sphere A (both prescribed: A fixed, B moving tangentially at
// constant speed, 0.02 R in total, beyond the elastic limit mu delta / alpha = 0.0034 R, so the
// contact goes from sticking to Coulomb sliding). A third sphere C, prescribed, approaches A from far
// and touches it, so that in A's row a new partner appears before B: the pair (A, B) changes slot.
// Run 1: skin 20 R, one build, no rebuild. Run 2: skin 1e-9 R, rebuilt every step. The (A, B) force and
// history must be identical at every step (exact ==), since the pair's own computation is the same.
// Also: in the sticking phase |F_s| = alpha K_n |v_t| dt k (1e-3: the normal tilts by <= 0.01 rad),
// and at the end |F_s| = tan(phi) F_n (1e-12).
TEST(NeighborList, HistoryCarriedOverAcrossRebuilds) {
  Material m;
  m.friction_deg = 19.0;
  const double R = 1e-3, delta = 1e-3 * R;
  const int steps = 2000;
  auto make = [&](double skin) {
    Simulation sim(m);
    const int t = sim.add_template(ElementTemplate::standard(1, 0.0));
    sim.add_element(t, R, Vec3(0, 0, 0));          // A: element 0, sphere 0
    sim.add_element(t, R, Vec3(0, 6 * R, 0));      // C: element 1, sphere 1
    sim.add_element(t, R, Vec3(2 * R - delta, 0, 0));  // B: element 2, sphere 2
    for (int e = 0; e < 3; ++e) sim.set_prescribed(e, true);
    sim.set_time_step(0.3 * std::sqrt(sim.element_mass(0) / (m.contact_modulus * R)));
    sim.set_skin(skin);
    return sim;
  };
  Simulation ref = make(20 * R), reb = make(1e-9 * R);
  const double dt = ref.time_step();
  const double vt = 0.02 * R / (steps * dt);
  const double vc = (4.0 * R + 0.5 * delta) / (0.5 * steps * dt);  // C reaches contact at mid-run
  for (Simulation* s : {&ref, &reb}) {
    s->set_velocity(2, Vec3(0, 0, vt));
    s->set_velocity(1, Vec3(0, -vc, 0));
  }
  const double kn = pair_normal_stiffness(m.contact_modulus, R, R);
  const double mu = std::tan(m.friction_deg * std::numbers::pi / 180.0);
  int first_slot = -1, last_slot = -1;
  bool identical = true;
  double sticking_error = 0.0;
  for (int k = 1; k <= steps; ++k) {
    if (k == steps / 2 + 100) {
      ref.set_velocity(1, Vec3::Zero());  // C stops, slightly overlapping A
      reb.set_velocity(1, Vec3::Zero());
    }
    ref.step();
    reb.step();
    const int pr = test::find_pair(ref.neighbor_list(), 0, 2), pb = test::find_pair(reb.neighbor_list(), 0, 2);
    ASSERT_GE(pr, 0);
    ASSERT_GE(pb, 0);
    if (first_slot < 0) first_slot = pb;
    last_slot = pb;
    const auto& fr = ref.pair_forces()[pr];
    const auto& fb = reb.pair_forces()[pb];
    const ContactHistory& hr = ref.neighbor_list().history()[pr];
    const ContactHistory& hb = reb.neighbor_list().history()[pb];
    identical = identical && fr.force == fb.force && fr.torque_j == fb.torque_j &&
                fr.normal_force == fb.normal_force && hr.shear_force == hb.shear_force &&
                ref.forces()[2] == reb.forces()[2] && ref.torques()[2] == reb.torques()[2];
    if (k == 100) {  // sticking: 0.001 R of slide, well below the elastic limit
      const double expected = m.stiffness_ratio * kn * vt * dt * k;
      sticking_error = std::abs(hb.shear_force.norm() / expected - 1.0);
    }
  }
  EXPECT_TRUE(identical) << "(A, B) contact differs between the rebuilt and the never-rebuilt run";
  EXPECT_EQ(ref.neighbor_list().build_count(), 1);
  EXPECT_GE(reb.neighbor_list().build_count(), steps);
  EXPECT_EQ(first_slot, 0);
  EXPECT_EQ(last_slot, 1) << "C did not enter A's row before B";
  EXPECT_GT(reb.sphere_contact_count(), 1);  // C touches A at the end
  EXPECT_LT(sticking_error, 1e-3);
  const int pb = test::find_pair(reb.neighbor_list(), 0, 2);
  const auto& f = reb.pair_forces()[pb];
  const double fs = reb.neighbor_list().history()[pb].shear_force.norm();
  EXPECT_NEAR(fs, mu * f.normal_force, 1e-12 * mu * f.normal_force);
  EXPECT_GT(f.normal_force, 0.5 * kn * delta);
  std::printf("history: %ld vs %ld builds, sticking-phase |Fs| error %.3g\n", reb.neighbor_list().build_count(),
              ref.neighbor_list().build_count(), sticking_error);
}

// Number of overlapping sphere pairs of different elements, by brute force.
int brute_force_contacts(const Simulation& sim) {
  const auto& x = sim.sphere_positions();
  const auto& r = sim.sphere_radii();
  const auto& el = sim.sphere_elements();
  int n = 0;
  for (int i = 0; i < sim.sphere_count(); ++i)
    for (int j = i + 1; j < sim.sphere_count(); ++j) {
      const double rr = r[i] + r[j];
      if (el[i] != el[j] && (x[j] - x[i]).squaredNorm() < rr * rr) ++n;
    }
  return n;
}

// Rebuild criterion: in a collision gas (skin left at its default), the contacts the engine evaluates
// at a step equal the brute-force overlapping pairs at the positions that step started from, checked
// every 10 steps over 3,000 steps. Tolerance: exact count.
TEST(NeighborList, NoContactMissedInMovingGas) {
  Material m;
  m.local_damping = 0.0;
  Simulation sim(m);
  test::fill_moving_gas(sim, 400, 41);
  long checked = 0, mismatches = 0, contacts = 0;
  for (int s = 0; s < 3000; ++s) {
    const int expected = s % 10 == 0 ? brute_force_contacts(sim) : -1;
    sim.step();
    if (expected >= 0) {
      ++checked;
      contacts += expected;
      if (sim.sphere_contact_count() != expected) ++mismatches;
    }
  }
  std::printf("moving gas: %ld checks, %ld contacts seen, %ld list builds, %ld mismatches\n", checked, contacts,
              sim.neighbor_list().build_count(), mismatches);
  EXPECT_GT(contacts, 1000);
  EXPECT_GT(sim.neighbor_list().build_count(), 3);
  EXPECT_EQ(mismatches, 0);
}

// Rebuild criterion under radius growth (REFD grows radii step by step). Two spheres 2.5 R apart, gap
// 0.5 R > default skin 0.3 R, so the pair is not listed at the first build; both radii then grow by
// 0.0026 R per step for 100 steps (0.26 R in total, each increment far below skin / 2). Once they
// overlap (from step ~97) the contact must be seen, with F = K_n overlap. The cumulative growth since
// the last build has to be compared with the skin, not the largest single increment.
TEST(NeighborList, NoContactMissedWhileRadiiGrow) {
  Material m;
  Simulation sim(m);
  const int t = sim.add_template(ElementTemplate::standard(1, 0.0));
  const double R = 1e-3;
  sim.add_element(t, R, Vec3(0, 0, 0));
  sim.add_element(t, R, Vec3(2.5 * R, 0, 0));
  sim.set_prescribed(0, true);
  sim.set_prescribed(1, true);
  sim.step();
  EXPECT_EQ(sim.neighbor_list().pair_count(), 0);
  int missed = 0, overlapping_steps = 0;
  for (int k = 1; k <= 100; ++k) {
    const double r = R * (1.0 + 0.0026 * k);
    sim.set_element_radius(0, r);
    sim.set_element_radius(1, r);
    const double overlap = 2 * r - (sim.positions()[1] - sim.positions()[0]).norm();
    sim.step();
    if (overlap > 0.0) {
      ++overlapping_steps;
      if (sim.sphere_contact_count() != 1) {
        ++missed;
      } else {
        EXPECT_NEAR(sim.forces()[1][0], pair_normal_stiffness(m.contact_modulus, r, r) * overlap,
                    1e-9 * m.contact_modulus * r * overlap);
      }
    }
  }
  EXPECT_GE(overlapping_steps, 3);
  EXPECT_EQ(missed, 0) << "the list was not rebuilt although the spheres grew by 0.26 R > skin / 2";
}

// The same in a growing gas (REFD-like): 400 1R spheres, initially slow (|v_k| <= 0.01 m/s), radii
// growing by 1.3x over 1,000 steps; contacts evaluated == brute force at every step (exact). Here the
// motion the growth itself causes triggers rebuilds often enough (every ~50 steps, while the growth per
// 50 steps is only ~0.01 R), so this end-to-end check passes even with the growth accounting bug that
// the two-sphere test above exposes; it guards the combination of growth and motion.
TEST(NeighborList, NoContactMissedInGrowingGas) {
  Material m;
  Simulation sim(m);
  const std::vector<int> mix{sim.add_template(ElementTemplate::standard(1, 0.0))};
  test::PlacementOptions p;
  p.count = 400;
  const double side = std::cbrt(p.count * test::mean_element_volume(sim, mix, p.rmin, p.rmax) / 0.15);
  p.hi = Vec3::Constant(side);
  test::Rng rng(51);
  test::place_random(sim, mix, p, rng);
  for (int e = 0; e < sim.element_count(); ++e) sim.set_velocity(e, rng.in_cube(0.01));
  sim.set_time_step(sim.stable_time_step(0.2));
  std::vector<double> r0(sim.element_count());
  for (int e = 0; e < sim.element_count(); ++e) r0[e] = sim.element_radius(e);
  long checked = 0, mismatches = 0, contacts = 0;
  for (int s = 1; s <= 1000; ++s) {
    const double f = std::pow(1.3, s / 1000.0);
    for (int e = 0; e < sim.element_count(); ++e) sim.set_element_radius(e, f * r0[e]);
    const int expected = brute_force_contacts(sim);
    sim.step();
    if (expected >= 0) {
      ++checked;
      contacts += expected;
      if (sim.sphere_contact_count() != expected) ++mismatches;
    }
  }
  std::printf("growing gas: %ld checks, %ld contacts seen, %ld list builds, %ld mismatches\n", checked, contacts,
              sim.neighbor_list().build_count(), mismatches);
  EXPECT_GT(contacts, 100);
  EXPECT_EQ(mismatches, 0);
}


// The near list (dem/near_list.hpp) skips listed pairs farther apart than its margin, and rebuilds
// once some sphere may have closed it. In a collision gas of mixed 1R-4R elements (2 threads), where
// pairs keep coming into contact from beyond the margin, the run with it must be the run without it
// bit for bit: positions, velocities, angular velocities and orientations every 100 steps over 3,000
// steps. And it must really have skipped pairs and been rebuilt for motion, or this proves nothing.
TEST(NearList, SkippingFarPairsChangesNoBitInAMovingGas) {
  Material m;
  m.local_damping = 0.0;
  Simulation with(m), without(m);
  test::fill_moving_gas(with, 400, 43);
  test::fill_moving_gas(without, 400, 43);
  without.set_near_list(false);
  long differing = 0, skipped_steps = 0, contacts = 0;
  for (int s = 1; s <= 3000; ++s) {
    with.step();
    without.step();
    contacts += with.sphere_contact_count();
    if (with.near_list().pair_count() < with.neighbor_list().pair_count()) ++skipped_steps;
    if (s % 100 != 0) continue;
    for (int e = 0; e < with.element_count(); ++e) {
      const bool same = with.positions()[e] == without.positions()[e] &&
                        with.velocities()[e] == without.velocities()[e] &&
                        with.angular_velocities()[e] == without.angular_velocities()[e] &&
                        with.orientations()[e].coeffs() == without.orientations()[e].coeffs();
      if (!same) ++differing;
    }
  }
  std::printf("near list: %ld margin builds, %ld Verlet builds, pairs skipped in %ld of 3000 steps, %ld contacts "
              "seen, %ld differing\n",
              with.near_list().margin_build_count(), with.neighbor_list().build_count(), skipped_steps, contacts,
              differing);
  EXPECT_EQ(without.near_list().margin_build_count(), 0);
  EXPECT_GT(with.near_list().margin_build_count(), 10) << "the gas should make the near list rebuild for motion";
  EXPECT_GT(skipped_steps, 2000);
  EXPECT_GT(contacts, 1000);
  EXPECT_EQ(differing, 0);
}

}  // namespace
}  // namespace dem
