#include "dem/triaxial_test.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "validate.hpp"

namespace dem {

void TriaxialParams::validate() const {
  detail::require_positive("sigma3 [Pa]", sigma3);
  detail::require_non_negative("strain_rate [1/s]", strain_rate);
  if (strain_rate == 0.0)
    detail::require(std::isfinite(inertial_number) && inertial_number > 0.0 && inertial_number <= 0.1,
                    "inertial_number", inertial_number, "(0, 0.1] (quasi-static)");
  detail::require(std::isfinite(final_strain) && final_strain > 0.0 && final_strain <= 0.9, "final_strain",
                  final_strain, "(0, 0.9]");
  detail::require(std::isfinite(sample_interval) && sample_interval > 0.0 && sample_interval <= final_strain,
                  "sample_interval", sample_interval, "(0, final_strain]");
  detail::require(std::isfinite(initial_sample_interval) && initial_sample_interval > 0.0 &&
                      initial_sample_interval <= sample_interval,
                  "initial_sample_interval", initial_sample_interval, "(0, sample_interval]");
  double previous = 0.0;
  for (std::size_t k = 0; k < cycles.size(); ++k) {
    const std::string at = "cycles[" + std::to_string(k) + "]";
    detail::require(std::isfinite(cycles[k].at_strain) && cycles[k].at_strain > previous &&
                        cycles[k].at_strain < final_strain,
                    at + ".at_strain", cycles[k].at_strain,
                    std::string("(").append(detail::format_value(previous)).append(", final_strain), increasing"));
    detail::require(std::isfinite(cycles[k].unload_to_fraction) && cycles[k].unload_to_fraction >= 0.0 &&
                        cycles[k].unload_to_fraction < 1.0,
                    at + ".unload_to_fraction", cycles[k].unload_to_fraction, "[0, 1)");
    previous = cycles[k].at_strain;
  }
  detail::require(std::isfinite(servo_gain) && servo_gain > 0.0 && servo_gain <= 1.0, "servo_gain", servo_gain,
                  "(0, 1]");
  detail::require(std::isfinite(servo_integral_gain) && servo_integral_gain >= 0.0 && servo_integral_gain <= 0.1,
                  "servo_integral_gain", servo_integral_gain, "[0, 0.1]");
  detail::require(max_steps >= 1, "max_steps", static_cast<double>(max_steps), ">= 1");
}

namespace {

// Mean element diameter [m] for the inertial number: twice the element's bounding radius.
double mean_element_diameter(const Simulation& sim) {
  double sum = 0.0;
  for (int e = 0; e < sim.element_count(); ++e)
    sum += 2.0 * sim.element_radius(e) * sim.element_template(sim.element_template_id(e)).bounding_radius();
  return sum / sim.element_count();
}

double lateral_stress(const WallBox& box) { return 0.5 * (box.axis_stress(0) + box.axis_stress(1)); }

// Records the current state against the box at the start of the shear.
TriaxialSample measure(const Simulation& sim, const double l0[3], double v0, long step, double time) {
  const WallBox& box = sim.walls();
  TriaxialSample s;
  s.step = step;
  s.time = time;
  s.eps1 = 1.0 - box.length(2) / l0[2];
  s.eps3 = 1.0 - 0.5 * (box.length(0) / l0[0] + box.length(1) / l0[1]);
  s.eps_v = box.volume() / v0 - 1.0;
  s.sigma1 = box.axis_stress(2);
  s.sigma3 = lateral_stress(box);
  s.q = s.sigma1 - s.sigma3;
  s.p = (s.sigma1 + 2.0 * s.sigma3) / 3.0;
  s.porosity = sim.porosity();
  s.coordination = sim.coordination_number();
  s.rotation = sim.mean_rotation();
  s.unbalanced = sim.unbalanced_force_ratio();
  return s;
}

enum class Phase { Loading, Unloading, Reloading };

constexpr long kShearProgressEvery = 500;  // steps between progress callbacks

}  // namespace

TriaxialResult run_triaxial(Simulation& sim, const TriaxialParams& p, const SampleFn& on_sample,
                            const ShearProgressFn& on_progress) {
  p.validate();
  if (!sim.has_walls()) throw std::invalid_argument("run_triaxial: the simulation has no wall box");
  if (sim.element_count() == 0) throw std::invalid_argument("run_triaxial: the simulation has no elements");
  if (sim.time_step() <= 0.0) sim.set_time_step(sim.stable_time_step());
  WallBox& box = sim.walls();
  const double l0[3] = {box.length(0), box.length(1), box.length(2)};
  const double v0 = box.volume();

  TriaxialResult r;
  r.mean_element_diameter = mean_element_diameter(sim);
  const double inertia_scale = r.mean_element_diameter * std::sqrt(sim.material().density / p.sigma3);
  r.strain_rate = p.strain_rate > 0.0 ? p.strain_rate : p.inertial_number / inertia_scale;
  r.inertial_number = r.strain_rate * inertia_scale;

  // Each z wall moves at half the axial length rate; the lateral walls may follow a dilation up to
  // ten times the axial rate before their cap binds.
  const double axial_speed = 0.5 * r.strain_rate * l0[2];
  const double lateral_cap = 10.0 * r.strain_rate * std::max(l0[0], l0[1]);
  for (int a = 0; a < 2; ++a) box.set_stress(a, p.sigma3, lateral_cap, p.servo_gain, p.servo_integral_gain);
  // The axial walls change speed gradually (over kRampSteps steps), at the start and at each
  // reversal: a sudden reversal is a shock that the lateral servo sees as a stress jump.
  constexpr double kRampSteps = 400.0;
  double axial_target = axial_speed, axial_now = 0.0;
  const auto drive_axial = [&] {
    const double change = axial_speed / kRampSteps;
    axial_now += std::clamp(axial_target - axial_now, -change, change);
    box.set_velocity(2, axial_now);
  };
  drive_axial();
  sim.set_rotation_reference();

  const long step0 = sim.step_count();
  const double time0 = sim.time();
  const auto record = [&](long step) {
    r.samples.push_back(measure(sim, l0, v0, step, sim.time() - time0));
    if (on_sample) on_sample(r.samples.back());
  };
  record(0);

  Phase phase = Phase::Loading;
  std::size_t next_cycle = 0;
  double cycle_q = 0.0, cycle_eps = 0.0;
  double last_eps = 0.0;
  for (long k = 1;; ++k) {
    if (k > p.max_steps)
      throw std::runtime_error("run_triaxial: max_steps = " + std::to_string(p.max_steps) +
                               " reached at eps1 = " + detail::format_value(r.samples.back().eps1));
    sim.step();
    drive_axial();
    const double eps1 = 1.0 - box.length(2) / l0[2];
    r.sigma3_max_deviation = std::max(r.sigma3_max_deviation, std::abs(lateral_stress(box) / p.sigma3 - 1.0));

    // Fine sampling in the first 1% and through the cycles (their strains are small).
    const double interval = eps1 < 0.01 || phase != Phase::Loading ? p.initial_sample_interval : p.sample_interval;
    const bool done = phase == Phase::Loading && eps1 >= p.final_strain;
    if (std::abs(eps1 - last_eps) >= interval - 1e-12 * interval || done) {
      record(k);
      last_eps = eps1;
    }
    if (done) break;
    if (on_progress && k % kShearProgressEvery == 0) {
      const TriaxialSample now = measure(sim, l0, v0, k, sim.time() - time0);
      on_progress(now, std::clamp(now.eps1 / p.final_strain, 0.0, 1.0));
    }

    const double q = box.axis_stress(2) - lateral_stress(box);
    if (phase == Phase::Loading && next_cycle < p.cycles.size() && eps1 >= p.cycles[next_cycle].at_strain) {
      phase = Phase::Unloading;
      cycle_q = q;
      cycle_eps = eps1;
      axial_target = -axial_speed;
      if (r.samples.back().step != k) record(k);  // the turning point
      last_eps = eps1;
    } else if (phase == Phase::Unloading && q <= p.cycles[next_cycle].unload_to_fraction * cycle_q) {
      phase = Phase::Reloading;
      axial_target = axial_speed;
      if (r.samples.back().step != k) record(k);
      last_eps = eps1;
    } else if (phase == Phase::Reloading && eps1 >= cycle_eps) {
      phase = Phase::Loading;
      ++next_cycle;
    }
  }
  r.steps = sim.step_count() - step0;
  for (int a = 0; a < 3; ++a) box.set_fixed(a);

  TriaxialCurve curve;
  for (const TriaxialSample& s : r.samples) {
    curve.eps1.push_back(s.eps1);
    curve.eps_v.push_back(s.eps_v);
    curve.sigma1.push_back(s.sigma1);
    curve.sigma3.push_back(s.sigma3);
  }
  if (curve.eps1.size() >= 5) r.macro = analyse_triaxial(curve);
  return r;
}

}  // namespace dem
