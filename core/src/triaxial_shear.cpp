#include "dem/triaxial_shear.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>
#include <utility>

#include "dem/checkpoint.hpp"
#include "dem/vtk_snapshot.hpp"
#include "validate.hpp"

namespace dem {

void TriaxialParams::validate() const {
  detail::require(std::isfinite(strain_rate) && strain_rate >= 0.0 && strain_rate <= kMaxStrainRate,
                  "triaxial.strain_rate_per_s", strain_rate, "[0, " + shown_number(kMaxStrainRate) + "]");
  if (strain_rate == 0.0)
    detail::require(std::isfinite(inertial_number) && inertial_number > 0.0 && inertial_number <= kMaxInertialNumber,
                    "triaxial.inertial_number", inertial_number, "(0, " + shown_number(kMaxInertialNumber) + "] (quasi-static)");
  detail::require(std::isfinite(final_strain) && final_strain > 0.0 && final_strain <= kMaxFinalStrain, "triaxial.final_strain",
                  final_strain, "(0, " + shown_number(kMaxFinalStrain) + "]");
  detail::require(std::isfinite(sample_interval) && sample_interval > 0.0 && sample_interval <= final_strain,
                  "triaxial.sample_interval", sample_interval, "(0, final_strain]");
  detail::require(std::isfinite(initial_sample_interval) && initial_sample_interval > 0.0 &&
                      initial_sample_interval <= sample_interval,
                  "triaxial.initial_sample_interval", initial_sample_interval, "(0, sample_interval]");
  detail::require_count("triaxial.cycles", cycles.size(), "cycles", kMaxCycles);
  double previous = 0.0;
  for (std::size_t k = 0; k < cycles.size(); ++k) {
    const std::string at = "triaxial.cycles[" + std::to_string(k) + "]";
    detail::require(std::isfinite(cycles[k].at_strain) && cycles[k].at_strain > previous &&
                        cycles[k].at_strain < final_strain,
                    at + ".at_strain", cycles[k].at_strain,
                    std::string("(").append(shown_number(previous)).append(", final_strain), increasing"));
    detail::require(std::isfinite(cycles[k].unload_to_fraction) && cycles[k].unload_to_fraction >= 0.0 &&
                        cycles[k].unload_to_fraction < 1.0,
                    at + ".unload_to_fraction", cycles[k].unload_to_fraction, "[0, 1)");
    previous = cycles[k].at_strain;
  }
  detail::require(std::isfinite(servo_gain) && servo_gain > 0.0 && servo_gain <= 1.0, "triaxial.servo_gain", servo_gain,
                  "(0, 1]");
  detail::require(std::isfinite(servo_integral_gain) && servo_integral_gain >= 0.0 && servo_integral_gain <= 1.0,
                  "triaxial.servo_integral_gain", servo_integral_gain, "[0, 1]");
  detail::require(max_steps >= 1, "triaxial.max_steps", static_cast<double>(max_steps), ">= 1");
  detail::require(time_step_safety == 0.0 || (std::isfinite(time_step_safety) && time_step_safety > 0.0 &&
                                               time_step_safety <= 1.0),
                  "triaxial.time_step_safety", time_step_safety, "0 (keep the simulation's) or (0, 1]");
  detail::require_count("triaxial.snapshot_strains", snapshot_strains.size(), "strains", kMaxSnapshots);
  for (std::size_t k = 0; k < snapshot_strains.size(); ++k) {
    const double e = snapshot_strains[k];
    const std::string at = "triaxial.snapshot_strains[" + std::to_string(k) + "]";
    detail::require(std::isfinite(e) && e >= 0.0 && e <= final_strain, at, e,
                    "[0, final_strain = " + shown_number(final_strain) + "]");
    if (k > 0)
      detail::require(e > snapshot_strains[k - 1], at, e,
                      "> snapshot_strains[" + std::to_string(k - 1) + "] = " +
                          shown_number(snapshot_strains[k - 1]) + " (ascending, no repeats)");
  }
}

namespace {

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
  s.rotation_path = sim.mean_rotation_path();
  s.unbalanced = sim.unbalanced_force_ratio();
  return s;
}

enum class Phase { Loading, Unloading, Reloading };

constexpr long kShearProgressEvery = 500;  // steps between progress callbacks
constexpr long kSafePointEvery = 100;      // steps between safe points (checkpoints)
constexpr std::uint32_t kTriaxialTag = 0x54524958;  // "TRIX"
// |change of eps1| between two accumulations of the rotation path (TriaxialSample::rotation_path)
constexpr double kRotationPathStrain = 1e-4;

void write_sample(BinaryWriter& w, const TriaxialSample& s) {
  w.i64(s.step);
  for (double v : {s.time, s.eps1, s.eps3, s.eps_v, s.sigma1, s.sigma3, s.q, s.p, s.porosity, s.coordination,
                   s.rotation, s.unbalanced, s.rotation_path})
    w.f64(v);
}

TriaxialSample read_sample(BinaryReader& r) {
  TriaxialSample s;
  s.step = r.i64("triaxial sample");
  for (double* v : {&s.time, &s.eps1, &s.eps3, &s.eps_v, &s.sigma1, &s.sigma3, &s.q, &s.p, &s.porosity,
                    &s.coordination, &s.rotation, &s.unbalanced, &s.rotation_path})
    *v = r.f64("triaxial sample");
  return s;
}

/// Everything the shear loop carries from one iteration to the next (besides the Simulation).
struct ShearState {
  double l0[3] = {0, 0, 0};
  double v0 = 0.0;
  long step0 = 0;
  double time0 = 0.0;
  double axial_speed = 0.0, axial_target = 0.0, axial_now = 0.0;
  Phase phase = Phase::Loading;
  std::uint64_t next_cycle = 0;
  double cycle_q = 0.0, cycle_eps = 0.0, last_eps = 0.0;
  double path_eps = 0.0;  // eps1 at the last accumulation of the rotation path
  long k = 0;  // the last step done
  TriaxialResult r;  // samples so far, strain rate, deviation

  void save(BinaryWriter& w) const {
    w.u32(kTriaxialTag);
    for (double v : l0) w.f64(v);
    w.f64(v0);
    w.i64(step0);
    w.f64(time0);
    w.f64(axial_speed);
    w.f64(axial_target);
    w.f64(axial_now);
    w.u8(static_cast<std::uint8_t>(phase));
    w.u64(next_cycle);
    w.f64(cycle_q);
    w.f64(cycle_eps);
    w.f64(last_eps);
    w.f64(path_eps);
    w.i64(k);
    w.f64(r.strain_rate);
    w.f64(r.inertial_number);
    w.f64(r.sigma3_max_deviation);
    w.f64(r.grain_diameter);
    w.u64(r.samples.size());
    for (const TriaxialSample& x : r.samples) write_sample(w, x);
  }
  void load(BinaryReader& in, std::size_t cycles) {
    BinaryReader::check(in.u32("triaxial tag") == kTriaxialTag, "triaxial section missing");
    for (double& v : l0) v = in.f64("triaxial l0");
    v0 = in.f64("triaxial v0");
    step0 = in.i64("triaxial step0");
    time0 = in.f64("triaxial time0");
    axial_speed = in.f64("triaxial axial speed");
    axial_target = in.f64("triaxial axial target");
    axial_now = in.f64("triaxial axial now");
    const std::uint8_t ph = in.u8("triaxial phase");
    BinaryReader::check(ph <= static_cast<std::uint8_t>(Phase::Reloading), "triaxial phase");
    phase = static_cast<Phase>(ph);
    next_cycle = in.u64("triaxial next cycle");
    BinaryReader::check(next_cycle <= cycles, "triaxial cycle index");
    cycle_q = in.f64("triaxial cycle q");
    cycle_eps = in.f64("triaxial cycle eps");
    last_eps = in.f64("triaxial last eps");
    path_eps = in.f64("triaxial path eps");
    k = in.i64("triaxial step");
    r.strain_rate = in.f64("triaxial strain rate");
    r.inertial_number = in.f64("triaxial inertial number");
    r.sigma3_max_deviation = in.f64("triaxial deviation");
    r.grain_diameter = in.f64("triaxial diameter");
    const std::size_t n = in.count(14 * sizeof(double), "triaxial samples");
    r.samples.clear();
    for (std::size_t j = 0; j < n; ++j) r.samples.push_back(read_sample(in));
    BinaryReader::check(!r.samples.empty() && k >= 0, "triaxial state");
  }
};

}  // namespace

TriaxialCurve curve_of(const std::vector<TriaxialSample>& samples) {
  TriaxialCurve curve;
  for (const TriaxialSample& s : samples) {
    curve.eps1.push_back(s.eps1);
    curve.eps_v.push_back(s.eps_v);
    curve.sigma1.push_back(s.sigma1);
    curve.sigma3.push_back(s.sigma3);
  }
  return curve;
}

TriaxialResult run_triaxial(Simulation& sim, double sigma3, const TriaxialParams& p, const SampleFn& on_sample,
                            const ShearProgressFn& on_progress) {
  return run_triaxial(sim, sigma3, p, on_sample, on_progress, Resumable{});
}

TriaxialResult run_triaxial(Simulation& sim, double sigma3, const TriaxialParams& p, const SampleFn& on_sample,
                            const ShearProgressFn& on_progress, const Resumable& hook,
                            const SnapshotFn& on_snapshot) {
  detail::require_positive("sigma3_pa", sigma3);
  p.validate();
  ShearState st;
  if (hook.resume) {
    st.load(*hook.resume, p.cycles.size());
    sim.load_state(*hook.resume);
  }
  if (!sim.has_walls()) throw std::invalid_argument("run_triaxial: the simulation has no wall box");
  if (sim.element_count() == 0) throw std::invalid_argument("run_triaxial: the simulation has no elements");
  WallBox& box = sim.walls();
  TriaxialResult& r = st.r;
  const double* l0 = st.l0;
  // The axial walls change speed gradually (over kRampSteps steps), at the start and at each
  // reversal: a sudden reversal is a shock that the lateral servo sees as a stress jump.
  constexpr double kRampSteps = 400.0;
  const auto drive_axial = [&] {
    const double change = st.axial_speed / kRampSteps;
    st.axial_now += std::clamp(st.axial_target - st.axial_now, -change, change);
    box.set_velocity(2, st.axial_now);
  };
  const auto record = [&](long step) {
    r.samples.push_back(measure(sim, l0, st.v0, step, sim.time() - st.time0));
    if (on_sample) on_sample(r.samples.back());
  };
  if (!hook.resume) {
    if (p.time_step_safety > 0.0)
      sim.set_time_step(sim.stable_time_step(p.time_step_safety));
    else if (sim.time_step() <= 0.0)
      sim.set_time_step(sim.stable_time_step());
    for (int a = 0; a < 3; ++a) st.l0[a] = box.length(a);
    st.v0 = box.volume();
    r.grain_diameter = sim.grain_diameter();
    // sqrt(m / (a sigma3)) with m = rho pi a^3 / 6: the inertial time of a grain under sigma3 [s]
    // (Roux & Chevoir 2005; paper 5.2, ref. 57). a is the equal-mass sphere's diameter, so that a 1R
    // sample gets exactly Roux's I; the bounding diameter would count a clump's empty corners (2-3
    // times Roux's value for 3R at ang 1.3).
    const double inertia_scale = r.grain_diameter * std::sqrt(std::numbers::pi * sim.material().density / (6.0 * sigma3));
    r.strain_rate = p.strain_rate > 0.0 ? p.strain_rate : p.inertial_number / inertia_scale;
    r.inertial_number = r.strain_rate * inertia_scale;

    // Each z wall moves at half the axial length rate; the lateral walls may follow a dilation up to
    // ten times the axial rate before their cap binds.
    st.axial_speed = 0.5 * r.strain_rate * l0[2];
    const double lateral_cap = 10.0 * r.strain_rate * std::max(l0[0], l0[1]);
    for (int a = 0; a < 2; ++a) box.set_stress(a, sigma3, lateral_cap, p.servo_gain, p.servo_integral_gain);
    st.axial_target = st.axial_speed;
    st.axial_now = 0.0;
    drive_axial();
    sim.set_rotation_reference();

    st.step0 = sim.step_count();
    st.time0 = sim.time();
    record(0);
  }
  const double axial_speed = st.axial_speed;

  // Snapshots read the state only (no step, no force pass), so the run is the same without them.
  const std::vector<double>& snap = p.snapshot_strains;
  std::size_t next_snap = 0;
  const auto take_snapshots = [&](double eps1, long step) {
    for (; next_snap < snap.size() && eps1 >= snap[next_snap]; ++next_snap) {
      if (!on_snapshot) continue;
      TriaxialSnapshot s;
      s.index = static_cast<int>(next_snap);
      s.eps1_target = snap[next_snap];
      s.eps1 = eps1;
      s.step = step;
      s.time = sim.time() - st.time0;
      s.particles_vtp = particles_vtp(sim, SnapshotStamp{eps1, step, s.time});
      s.walls_vtp = walls_vtp(box);
      on_snapshot(s);
    }
  };
  if (hook.resume) {
    // Taken before the checkpoint: every strain up to the largest eps1 the checkpoint knows of.
    double reached = 1.0 - box.length(2) / l0[2];
    for (const TriaxialSample& x : r.samples) reached = std::max(reached, x.eps1);
    while (next_snap < snap.size() && snap[next_snap] <= reached) ++next_snap;
  } else {
    take_snapshots(0.0, 0);
  }

  for (long k = st.k + 1;; ++k) {
    if (k > p.max_steps)
      throw std::runtime_error("run_triaxial: max_steps = " + std::to_string(p.max_steps) +
                               " reached at eps1 = " + shown_number(r.samples.back().eps1));
    sim.step();
    drive_axial();
    const double eps1 = 1.0 - box.length(2) / l0[2];
    r.sigma3_max_deviation = std::max(r.sigma3_max_deviation, std::abs(lateral_stress(box) / sigma3 - 1.0));

    // Fine sampling in the first 1% and through the cycles (their strains are small).
    const double interval =
        eps1 < 0.01 || st.phase != Phase::Loading ? p.initial_sample_interval : p.sample_interval;
    const bool done = st.phase == Phase::Loading && eps1 >= p.final_strain;
    if (std::abs(eps1 - st.last_eps) >= interval - 1e-12 * interval || done) {
      record(k);
      st.last_eps = eps1;
    }
    take_snapshots(eps1, k);
    if (done) break;
    if (on_progress && k % kShearProgressEvery == 0) {
      const TriaxialSample now = measure(sim, l0, st.v0, k, sim.time() - st.time0);
      on_progress(now, std::clamp(now.eps1 / p.final_strain, 0.0, 1.0));
    }

    const double q = box.axis_stress(2) - lateral_stress(box);
    if (st.phase == Phase::Loading && st.next_cycle < p.cycles.size() && eps1 >= p.cycles[st.next_cycle].at_strain) {
      st.phase = Phase::Unloading;
      st.cycle_q = q;
      st.cycle_eps = eps1;
      st.axial_target = -axial_speed;
      if (r.samples.back().step != k) record(k);  // the turning point
      st.last_eps = eps1;
    } else if (st.phase == Phase::Unloading && q <= p.cycles[st.next_cycle].unload_to_fraction * st.cycle_q) {
      st.phase = Phase::Reloading;
      st.axial_target = axial_speed;
      if (r.samples.back().step != k) record(k);
      st.last_eps = eps1;
    } else if (st.phase == Phase::Reloading && eps1 >= st.cycle_eps) {
      st.phase = Phase::Loading;
      ++st.next_cycle;
    }
    // The rotation path is resolved in strain, not in steps: what a grain does per unit of the
    // sample's deformation, the same at any time step or strain rate, and coarse enough that the
    // contacts' vibration over a few steps is not counted.
    if (std::abs(eps1 - st.path_eps) >= kRotationPathStrain) {
      sim.accumulate_rotation_path();
      st.path_eps = eps1;
    }
    // Safe point: the end of an iteration, every state of the loop in st and sim.
    if (hook.safe_point && k % kSafePointEvery == 0) {
      st.k = k;
      hook.safe_point(k, static_cast<long>(r.samples.size()), [&](BinaryWriter& w) {
        st.save(w);
        sim.save_state(w);
      });
    }
  }
  const long step0 = st.step0;
  r.steps = sim.step_count() - step0;
  r.time_step = sim.time_step();
  for (int a = 0; a < 3; ++a) box.set_fixed(a);

  if (r.samples.size() >= 5) r.macro = analyse_triaxial(curve_of(r.samples));
  return std::move(st.r);
}

}  // namespace dem
