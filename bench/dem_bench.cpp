// dem-bench: times the DEM core on a dense, stressed packing and prints one JSON line.
//
//   dem-bench --case dense-3r --elements 8000 --threads 2 --steps 1000
//   dem-bench --packing ../shared/bench/clu24k.txt --threads 2 --steps 1000
//
// wall_s is the median of --repeat timed blocks of --steps steps; phase_s is the mean time per block
// in each phase of a step (so it sums to about wall_s, not exactly); simd is the instruction set the
// contact-law loop ran with (DEM_SIMD=NAME chooses it, dem/simd_target.hpp).
//
// Generated cases are compacted by servo walls to ~100 kPa at low friction (as the reference packings
// were), then timed with walls still, friction 30 deg, damping 0.2, E_c 600 MPa, alpha 0.1, rho 2650.
#include <sys/resource.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <iostream>
#include <string>
#include <cstdint>
#include <stdexcept>
#include <vector>

#include "dem/packing_io.hpp"
#include "dem/random.hpp"
#include "dem/simd_target.hpp"
#include "dem/simulation.hpp"

namespace {

dem::Material bench_material(double friction_deg) {
  dem::Material m;
  m.contact_modulus = 600e6;
  m.stiffness_ratio = 0.1;
  m.friction_deg = friction_deg;
  m.density = 2650.0;
  m.local_damping = 0.2;
  return m;
}

double peak_rss_mb() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return ru.ru_maxrss / 1024.0;  // Linux reports KiB
}

// Elements on a loose cubic lattice with random radii in [rmin, 2 rmin] and random orientations,
// then compacted by six servo walls to `stress` [Pa] at 5 deg friction.
void prepare_dense(dem::Simulation& sim, int n_spheres_per_element, int elements, double stress, unsigned seed) {
  const double rmin = 0.01, rmax = 0.02;
  const int tmpl = sim.add_template(dem::ElementTemplate::standard(n_spheres_per_element, 1.0));
  const double reach = sim.element_template(tmpl).bounding_radius() * rmax;
  const int side = static_cast<int>(std::ceil(std::cbrt(static_cast<double>(elements))));
  const double spacing = 2.0 * reach * 1.02;
  dem::PortableRng rng(seed);
  int placed = 0;
  for (int k = 0; k < side && placed < elements; ++k)
    for (int j = 0; j < side && placed < elements; ++j)
      for (int i = 0; i < side && placed < elements; ++i, ++placed) {
        const dem::Vec3 x = spacing * dem::Vec3(i + 0.5, j + 0.5, k + 0.5);
        const dem::Quat q = rng.rotation();
        sim.add_element(tmpl, rng.uniform(rmin, rmax), x, q);
      }
  sim.sort_elements_spatially();
  const double box = spacing * side;
  sim.set_walls(dem::WallBox(dem::Vec3::Zero(), dem::Vec3::Constant(box)));
  sim.set_time_step(sim.stable_time_step());
  const double vmax = 0.02 * rmin / sim.time_step();
  for (int a = 0; a < 3; ++a) sim.walls().set_stress(a, stress, vmax);
  for (int block = 0; block < 400; ++block) {
    sim.step(250);
    bool ok = sim.coordination_number() > 4.0 && sim.unbalanced_force_ratio() < 0.05;
    for (const dem::Wall& w : sim.walls().walls()) ok = ok && std::abs(w.stress - stress) < 0.05 * stress;
    if (ok) break;
  }
  for (int a = 0; a < 3; ++a) sim.walls().set_fixed(a);
}

// FNV-1a over the bytes of every element's position, velocity, orientation and angular velocity:
// equal hashes from two builds (or thread counts, or SIMD targets) mean bit-identical trajectories.
std::uint64_t state_hash(const dem::Simulation& sim) {
  std::uint64_t h = 1469598103934665603ull;
  const auto mix = [&h](const double* v, int n) {
    const auto* b = reinterpret_cast<const unsigned char*>(v);
    for (std::size_t k = 0; k < n * sizeof(double); ++k) h = (h ^ b[k]) * 1099511628211ull;
  };
  for (int e = 0; e < sim.element_count(); ++e) {
    mix(sim.positions()[e].data(), 3);
    mix(sim.velocities()[e].data(), 3);
    mix(sim.orientations()[e].coeffs().data(), 4);
    mix(sim.angular_velocities()[e].data(), 3);
  }
  return h;
}

// The prepared system as a packing file (x y z r clumpId, ../shared/bench/README.md), so that a
// generated case can be timed again without generating it again (bench/figures.sh).
void save_packing(const dem::Simulation& sim, const std::string& path) {
  std::FILE* f = std::fopen(path.c_str(), "w");
  if (!f) throw std::runtime_error("--save-packing: cannot write " + path);
  std::fprintf(f, "# dem-bench prepared case: %d elements, %d spheres\n", sim.element_count(), sim.sphere_count());
  const dem::WallBox& w = sim.walls();
  std::fprintf(f, "# box %.17g %.17g %.17g %.17g %.17g %.17g\n", w.wall(0, 0).position, w.wall(1, 0).position,
               w.wall(2, 0).position, w.wall(0, 1).position, w.wall(1, 1).position, w.wall(2, 1).position);
  for (int e = 0; e < sim.element_count(); ++e) {
    const int s0 = sim.sphere_begin(e), s1 = sim.sphere_begin(e + 1);
    for (int s = s0; s < s1; ++s) {
      const dem::Vec3& x = sim.sphere_positions()[s];
      std::fprintf(f, "%.17g %.17g %.17g %.17g %d\n", x[0], x[1], x[2], sim.sphere_radii()[s], s1 - s0 > 1 ? e : -1);
    }
  }
  if (std::fclose(f) != 0) throw std::runtime_error("--save-packing: cannot write " + path);
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"dem-bench: time the DEM core on a dense packing"};
  std::string case_name = "dense-3r", packing;
  int elements = 8000, threads = 2, steps = 1000, warmup = 200, repeat = 3;
  unsigned seed = 1;
  double skin_factor = 0.3;
  app.add_option("--case", case_name, "dense-1r | dense-3r")->check(CLI::IsMember({"dense-1r", "dense-3r"}));
  app.add_option("--elements", elements, "elements of a generated case")->check(CLI::Range(1, 10000000));
  app.add_option("--threads", threads, "OpenMP threads")->check(CLI::Range(1, 1024));
  app.add_option("--steps", steps, "timed steps")->check(CLI::Range(1, 100000000));
  app.add_option("--repeat", repeat, "timed blocks of --steps; the median block is reported")
      ->check(CLI::Range(1, 1000));
  app.add_option("--warmup", warmup, "untimed steps before timing")->check(CLI::Range(0, 100000000));
  app.add_option("--packing", packing, "packing file (x y z r clumpId), instead of a generated case")
      ->check(CLI::ExistingFile);
  app.add_option("--seed", seed, "seed of a generated case");
  std::string save_path;
  app.add_option("--save-packing", save_path, "write the prepared case as a packing file (then time it as usual)");
  app.add_option("--skin", skin_factor, "Verlet skin in units of the smallest sphere radius")
      ->check(CLI::Range(1e-3, 10.0));
  bool no_near_list = false;
  app.add_flag("--no-near-list", no_near_list, "visit every listed pair at every step (same results; for A/B)");
  CLI11_PARSE(app, argc, argv);

  const auto t_prep = std::chrono::steady_clock::now();
  dem::Simulation sim(bench_material(packing.empty() ? 5.0 : 30.0));
  sim.set_threads(threads);
  sim.set_near_list(!no_near_list);
  std::string label = case_name;
  if (packing.empty()) {
    prepare_dense(sim, case_name == "dense-1r" ? 1 : 3, elements, 100e3, seed);
    sim.set_friction_deg(30.0);
  } else {
    dem::add_packing(sim, dem::read_packing(packing));
    sim.sort_elements_spatially();
    label = packing.substr(packing.find_last_of('/') + 1);
  }
  if (!save_path.empty()) save_packing(sim, save_path);
  sim.set_time_step(sim.stable_time_step());
  sim.set_skin(skin_factor * *std::min_element(sim.sphere_radii().begin(), sim.sphere_radii().end()));
  const double prep_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_prep).count();

  sim.step(warmup);
  const int contacts_start = sim.sphere_contact_count();
  const dem::PhaseTimes before = sim.phase_times();
  const long builds0 = sim.neighbor_list().build_count();  // over all blocks
  const long near_builds0 = sim.near_list().margin_build_count();
  std::vector<double> block_s;
  for (int r = 0; r < repeat; ++r) {
    const auto t0 = std::chrono::steady_clock::now();
    sim.step(steps);
    block_s.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
  const dem::PhaseTimes& after = sim.phase_times();
  std::vector<double> sorted = block_s;
  std::sort(sorted.begin(), sorted.end());
  const double wall_s = sorted[sorted.size() / 2];
  const double phase_scale = 1.0 / repeat;  // phase times per block

  std::printf(
      "{\"case\":\"%s\",\"simd\":\"%s\",\"elements\":%d,\"spheres\":%d,\"contacts\":%d,\"wall_contacts\":%d,\"threads\":%d,"
      "\"steps\":%d,\"wall_s\":%.4f,\"sphere_steps_per_s\":%.4g,\"peak_rss_mb\":%.1f,\"dt\":%.4e,"
      "\"pairs_listed\":%d,\"pairs_near\":%d,\"near_builds\":%ld,\"list_builds\":%ld,\"contacts_start\":%d,\"coordination\":%.3f,"
      "\"mean_wall_stress_pa\":%.1f,\"porosity\":%.4f,\"prepare_s\":%.1f,"
      "\"phase_s\":{\"neighbor_build\":%.4f,\"pair_forces\":%.4f,\"elements\":%.4f,\"walls\":%.4f},"
      "\"state_hash\":\"%016llx\"}\n",
      label.c_str(), dem::simd::name(dem::simd::active()), sim.element_count(), sim.sphere_count(), sim.sphere_contact_count(), sim.wall_contact_count(),
      threads, steps, wall_s, static_cast<double>(sim.sphere_count()) * steps / wall_s, peak_rss_mb(),
      sim.time_step(), sim.neighbor_list().pair_count(), sim.near_list().pair_count(),
      sim.near_list().margin_build_count() - near_builds0, sim.neighbor_list().build_count() - builds0,
      contacts_start, sim.coordination_number(), sim.walls().mean_stress(), sim.porosity(), prep_s,
      phase_scale * (after.neighbor_build - before.neighbor_build),
      phase_scale * (after.pair_forces - before.pair_forces), phase_scale * (after.elements - before.elements),
      phase_scale * (after.walls - before.walls), static_cast<unsigned long long>(state_hash(sim)));
  return 0;
}
