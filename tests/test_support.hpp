#pragma once
// Shared helpers for the system-level tests: a portable random generator, random contact-free
// placement of mixed 1R/2R/3R elements, and a dense packing compressed by six servo walls.
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <functional>
#include <numbers>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "dem/element_template.hpp"
#include "dem/placement.hpp"
#include "dem/random.hpp"
#include "dem/simulation.hpp"
#include "dem/walls.hpp"

namespace dem::test {

/// The message of the E that f() throws; "" when it throws none.
template <class E, class F>
std::string message_of(F&& f) {
  try {
    f();
  } catch (const E& e) {
    return e.what();
  }
  return "";
}

/// Wall-clock seconds since t0, for the timings the tests print.
inline double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

/// The engine's portable generator plus the placements the tests need.
class Rng : public PortableRng {
 public:
  using PortableRng::PortableRng;
  Vec3 in_box(const Vec3& lo, const Vec3& hi) {
    return Vec3(uniform(lo[0], hi[0]), uniform(lo[1], hi[1]), uniform(lo[2], hi[2]));
  }
  Vec3 in_cube(double half) { return in_box(Vec3::Constant(-half), Vec3::Constant(half)); }
};

/// Registers the standard 1R, 2R and 3R templates (paper 2.2) and returns their ids.
inline std::array<int, 3> add_mixed_templates(Simulation& sim, double ang2 = 0.7, double ang3 = 0.7) {
  return {sim.add_template(ElementTemplate::standard(1, 0.0)), sim.add_template(ElementTemplate::standard(2, ang2)),
          sim.add_template(ElementTemplate::standard(3, ang3))};
}

struct PlacementOptions {
  int count = 500;
  double rmin = 0.5e-3;   ///< element radius range [m], uniform
  double rmax = 1.0e-3;
  Vec3 lo = Vec3::Zero();  ///< every sphere lies inside [lo, hi] (no wall contact)
  Vec3 hi = Vec3::Constant(0.02);
  double clearance = 0.0;  ///< extra gap [m] required between spheres of different elements
  int max_attempts = 2000000;
};

/// Adds `count` elements, template drawn uniformly from `templates`, at random positions and
/// orientations such that no two spheres of different elements overlap and every sphere lies inside
/// the box (the engine's placement).
inline void place_random(Simulation& sim, const std::vector<int>& templates, const PlacementOptions& o, Rng& rng) {
  PlacementSpec spec;
  spec.templates = templates;
  spec.count = o.count;
  spec.rmin = o.rmin;
  spec.rmax = o.rmax;
  spec.lo = o.lo;
  spec.hi = o.hi;
  spec.clearance = o.clearance;
  spec.max_attempts = o.max_attempts;
  place_random_elements(sim, spec, rng);
}

/// Mean solid volume of an element of the mix (templates drawn uniformly, R uniform in [rmin, rmax]).
inline double mean_element_volume(const Simulation& sim, const std::vector<int>& templates, double rmin,
                                  double rmax) {
  const double mean_r3 = (std::pow(rmax, 4) - std::pow(rmin, 4)) / (4.0 * (rmax - rmin));
  double v = 0.0;
  for (int t : templates) v += sim.element_template(t).volume();
  return v / templates.size() * mean_r3;
}

/// A collision gas of `count` mixed 1R/2R/3R elements at solid fraction 0.3 in a cube centred on the
/// origin, random velocities in [-3, 3] m/s and angular velocities in [-3000, 3000] rad/s, no walls,
/// the stable time step and 2 threads.
inline void fill_moving_gas(Simulation& sim, int count, std::uint64_t seed) {
  const auto t = add_mixed_templates(sim);
  const std::vector<int> mix(t.begin(), t.end());
  PlacementOptions p;
  p.count = count;
  const double side = std::cbrt(p.count * mean_element_volume(sim, mix, p.rmin, p.rmax) / 0.3);
  p.lo = Vec3::Constant(-0.5 * side);
  p.hi = Vec3::Constant(0.5 * side);
  Rng rng(seed);
  place_random(sim, mix, p, rng);
  for (int e = 0; e < sim.element_count(); ++e) {
    sim.set_velocity(e, rng.in_cube(3.0));
    sim.set_angular_velocity(e, rng.in_cube(3000.0));
  }
  sim.set_time_step(sim.stable_time_step());
  sim.set_threads(2);
}

struct PackingOptions {
  int count = 600;
  std::uint64_t seed = 12345;
  double rmin = 0.5e-3, rmax = 1.0e-3;  ///< [m]
  double initial_solid_fraction = 0.25; ///< of the random contact-free cloud
  double stress = 100e3;                ///< servo target on all six walls [Pa]
  double speed_per_step = 2e-3;         ///< wall speed cap, in rmin per time step
  double gain = 0.3;
  double friction_deg = 19.0;
  double damping = 0.2;
  int threads = 2;
  int max_steps = 60000;
  /// Stop once every wall stress is within this relative error of the target and the unbalanced force
  /// ratio is below ufr_stop, checked every 100 steps.
  double stress_stop = 0.005;
  double ufr_stop = 0.01;
};

struct PackingResult {
  int steps = 0;
  bool converged = false;
  double max_wall_speed_over_cap = 0.0;  ///< max over steps and walls of |v| / max_speed
};

/// A dense mixed packing: a random contact-free cloud in a cube, then all six walls servo-controlled
/// to `stress` until static. `on_step` (optional) is called after every step.
inline Simulation make_packing(const PackingOptions& o, PackingResult* result = nullptr,
                               const std::function<void(const Simulation&)>& on_step = {}) {
  Material m;
  m.friction_deg = o.friction_deg;
  m.local_damping = o.damping;
  Simulation sim(m);
  const std::array<int, 3> t = add_mixed_templates(sim);
  const std::vector<int> mix(t.begin(), t.end());
  const double side =
      std::cbrt(o.count * mean_element_volume(sim, mix, o.rmin, o.rmax) / o.initial_solid_fraction);
  PlacementOptions p;
  p.count = o.count;
  p.rmin = o.rmin;
  p.rmax = o.rmax;
  p.lo = Vec3::Zero();
  p.hi = Vec3::Constant(side);
  Rng rng(o.seed);
  place_random(sim, mix, p, rng);
  sim.set_walls(WallBox(p.lo, p.hi));
  sim.set_time_step(sim.stable_time_step());
  sim.set_threads(o.threads);
  const double cap = o.speed_per_step * o.rmin / sim.time_step();
  for (int a = 0; a < 3; ++a) sim.walls().set_stress(a, o.stress, cap, o.gain);

  PackingResult r;
  for (int s = 1; s <= o.max_steps; ++s) {
    sim.step();
    for (const Wall& w : sim.walls().walls())
      r.max_wall_speed_over_cap = std::max(r.max_wall_speed_over_cap, std::abs(w.velocity) / w.max_speed);
    if (on_step) on_step(sim);
    r.steps = s;
    if (s % 100 == 0) {
      bool ok = sim.unbalanced_force_ratio() < o.ufr_stop;
      for (const Wall& w : sim.walls().walls()) ok = ok && std::abs(w.stress / o.stress - 1.0) < o.stress_stop;
      if (ok) {
        r.converged = true;
        break;
      }
    }
  }
  if (result) *result = r;
  return sim;
}

/// Slot of the listed pair (i, j), i < j, in the neighbor list, or -1.
inline int find_pair(const NeighborList& nl, int i, int j) {
  if (i > j) std::swap(i, j);
  for (int p = nl.row_start()[i]; p < nl.row_start()[i + 1]; ++p)
    if (nl.partner()[p] == j) return p;
  return -1;
}

}  // namespace dem::test
