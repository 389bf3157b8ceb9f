// Sample preparation protocols (paper 2.3, 2.4; DESIGN.md 4): random generation, REFD porosity
// bounds, a sample at a target relative density, isotropic compression.
//
// REFD control law (radius growth at fixed walls). Every step, before the force pass, all radii are
// multiplied by exp(dlnR) with
//     dlnR = clamp(beta * (sigma0 - sigma) / S, -g, +g),   beta = kGrowthGain = 0.1, g = growth_rate,
// where sigma is the mean wall stress measured at the previous step and S = d sigma / d ln R is the
// stiffness of the packing against a uniform radius growth, estimated from the current contacts:
//     S = (1 / 3V) * sum over sphere-sphere contacts of K_n (n . l)^2,
// with l the branch vector between the two element centres (a uniform growth about fixed centres
// opens each overlap by n . l d ln R) and V the box volume. With no contact (S = 0) the radii grow at
// the full rate g. With RefdParams::growth_inertial_number I_g > 0, g is also capped once the
// coordination reaches 1 at I_g dt / sqrt(m / (a sigma0)) (Roux's inertial number of the growth:
// a speed that does not depend on E_c, sigma0 or dt); measured not to shorten the low-sigma0 creep
// (README section 6), so off by default. So: full-speed growth in the gas, a proportional approach to sigma0 once the
// packing carries load (the error of a static packing decays by (1 - beta) per step), and a gentle
// shrink (never faster than g) after an overshoot. S is re-estimated every 10 steps, and every step
// while the previous estimate is 0 and the walls carry stress. The time step is reset to
// stable_time_step() every kCheckEvery = 50 steps (dt is proportional to R; between resets the radii
// change by at most (1 + g)^50, at most 1.0025 for g <= 5e-5, well inside the safety factor 0.3).
// A state is stable when |sigma - sigma0| <= stress_tolerance * sigma0, the coordination number is at
// least 2 (a contact network carries the load) and the unbalanced-force ratio is below
// unbalanced_max, checked every 50 steps.
//
// find_porosity_bounds: growth to the first stable state (n_max, at the material's phi_mu), then
// phi_mu lowered in friction_steps equal decrements (the last one to exactly 0), a stable state after
// each (one RefdPoint each); the last is n_min. A frictionless material gives a single state, so
// n_max == n_min (eq. 8 is then undefined and relative_density rejects those bounds).
//
// prepare_sample: replays the same deterministic path up to the last recorded state still looser
// than the target (the bracket), then lowers phi_mu across the bracket in kSubSteps = 8 finer
// decrements (with FIRE, if they end looser than the target, the bracket is run again from its start
// in the bounds job's one decrement: see prepare_sample). During the friction phase the porosity is
// watched every step, and the run stops the moment it reaches the target porosity, stable or not
// (at fixed walls the porosity is a function of the radii only, so this is exactly "the closest
// configuration beyond the porosity sought"). Then
// phi_mu is restored and the sample stabilised under the same control law; the porosity moves only
// by what the control needs to bring the stress back to sigma0 (measured: |RD - target| < 0.5%).
//
// With RefdParams::fire_time_step_factor > 0, every step of the stages that lower phi_mu (and of any
// stage at phi_mu = 0) is followed by a FIRE update (dem/fire_relaxation.hpp), reset at the entry of
// each stage; the growth to n_max and the stabilisations after phi_mu is restored keep local damping
// alone. The stability test is the same in every stage.
//
// The preparation material (preparation_material): RefdParams::damping replaces the material's local
// damping while phi_mu > 0 and frictionless_damping at phi_mu = 0 (set at each stage's entry), and the
// contact modulus is capped at max_stiffness_ratio * sigma0 (the same preparation in reduced units as
// a softer material: lengths in R, forces in sigma0 R^2, times in sqrt(m / (sigma0 R)); the time step is
// 0.3 / sqrt(E_c / sigma0) of that time). prepare_sample then gives the sample the material's E_c and
// damping back in one more stage and stabilises it again before it is handed on.
//
// compress_isotropically: all six walls servo-controlled (engine servo, gain 0.3) with the velocity
// cap 2e-3 R_min / dt, checked every 100 steps.
//
// Checkpoints (dem/checkpoint.hpp): each protocol keeps its loop variables in an explicit state
// (RefdState, the stage index of find_porosity_bounds / prepare_sample, IsotropicResult) that its
// safe point writes together with the Simulation, and from which the loop restarts when resumed.
// REFD's safe point is the stability check every kCheckEvery steps when the state is not yet stable;
// a resumed stage skips its entry actions (friction, phase), which the saved state already holds.
// prepare_sample's friction sequence is computed up front (prepare_plan): the same values, in the
// same order, as the nested loops it replaces.
#include "dem/sample_preparation.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <random>
#include <stdexcept>
#include <utility>

#include "dem/fire_relaxation.hpp"
#include "dem/placement.hpp"
#include "dem/random.hpp"
#include "dem/stall_watch.hpp"
#include "validate.hpp"

namespace dem {

namespace {

constexpr double kInitialSolidFraction = 0.07;  // of the generated cloud in the cube
constexpr double kGrowthGain = 0.1;             // beta of the control law above
constexpr int kCheckEvery = 50;                 // stability checks and time-step resets [steps]
constexpr int kStiffnessEvery = 10;             // re-estimate S [steps]
constexpr int kProgressEvery = 500;             // progress callback [steps]
constexpr int kSubSteps = 8;                    // friction sub-decrements in prepare_sample's bracket
constexpr double kMinCoordination = 2.0;        // a stable REFD state has a contact network (jammed: ~4)
constexpr double kNetworkCoordination = 1.0;    // from here the growth is capped by growth_inertial_number
constexpr long kModulusRampSteps = 2000;        // prepare_sample: preparation E_c -> the material's [steps]


void require_fraction_open(const std::string& field, double v) {
  detail::require(std::isfinite(v) && v > 0.0 && v < 1.0, field, v, "(0, 1)");
}

constexpr std::uint32_t kRefdTag = 0x52454644;         // "REFD": the runner's state
constexpr std::uint32_t kRefd2Tag = 0x52454632;        // "REF2": the same and the FIRE state
constexpr std::uint32_t kBoundsTag = 0x424f554e;       // "BOUN": find_porosity_bounds
constexpr std::uint32_t kPrepareTag = 0x50524550;      // "PREP": prepare_sample before the restored stage
constexpr std::uint32_t kPrepare2Tag = 0x50525032;     // "PRP2": the same and the porosity, z at its start
constexpr std::uint32_t kPrepare3Tag = 0x50525033;     // "PRP3": the same and the bracket's replay state
constexpr std::uint32_t kIsotropicTag = 0x49534f54;    // "ISOT": compress_isotropically

/// A progress report of a phase that waits for a stable state (unbalanced-force ratio under
/// unbalanced_max): the figures of `sim` now.
Progress stability_progress(const Simulation& sim, std::string phase, double fraction, long step,
                            double unbalanced_max) {
  Progress pr;
  pr.phase = std::move(phase);
  pr.porosity = sim.porosity();
  pr.mean_stress = sim.walls().mean_stress();
  pr.fraction = fraction;
  pr.step = step;
  pr.unbalanced = sim.unbalanced_force_ratio();
  pr.unbalanced_max = unbalanced_max;
  return pr;
}

/// The state a RefdRunner carries from one step to the next (besides the Simulation).
struct RefdState {
  std::vector<double> base;  // radii at the start, scaled by exp(log_scale)
  double log_scale = 0.0;
  double stiffness = 0.0;    // S, the last estimate
  long steps = 0;
  std::string phase = "growth";
  double fraction = 0.0;
  FireRelaxation fire;  // reset at each stage's entry (RefdRunner::set_phase)

  void save(BinaryWriter& w) const {
    w.u32(kRefd2Tag);
    w.f64_vector(base);
    w.f64(log_scale);
    w.f64(stiffness);
    w.i64(steps);
    w.str(phase);
    w.f64(fraction);
    fire.save(w);
  }
  /// Reads REF2, and REFD (written before FIRE: then off).
  void load(BinaryReader& r) {
    const std::uint32_t tag = r.u32("REFD tag");
    BinaryReader::check(tag == kRefdTag || tag == kRefd2Tag, "REFD runner section missing");
    base = r.f64_vector("REFD base radii");
    log_scale = r.f64("REFD log scale");
    stiffness = r.f64("REFD stiffness");
    steps = r.i64("REFD steps");
    phase = r.str("REFD phase");
    fraction = r.f64("REFD fraction");
    fire = FireRelaxation();
    if (tag == kRefd2Tag) fire.load(r);
  }
};

/// Drives one REFD run: radius growth at fixed walls under the control law in the file comment.
/// Its safe point (checkpoints) is the stability check every kCheckEvery steps when the state is not
/// yet stable: a resumed runner then re-enters stabilise() at the start of its loop.
class RefdRunner {
 public:
  RefdRunner(Simulation& sim, const RefdParams& p, const ProgressFn& progress)
      : sim_(sim), p_(p), progress_(progress) {
    st_.base.resize(sim.element_count());
    for (int e = 0; e < sim.element_count(); ++e) st_.base[e] = sim.element_radius(e);
  }

  long steps() const { return st_.steps; }
  const RefdState& state() const { return st_; }
  /// Raise (or lower) the contact modulus geometrically to `to` over `steps` steps under the radius
  /// control, the time step and S following it every step. Switched at once, a static packing's
  /// contact forces all jump by the ratio, and the stored elastic energy released as the control
  /// takes the overlap back is the ratio squared times that at sigma_0: enough to rearrange it
  /// (seen: a 100-element sample 0.002 looser). No safe point inside: the ramp is short.
  void ramp_contact_modulus(double to, long steps) {
    const double from = sim_.material().contact_modulus;
    for (long k = 1; k <= steps; ++k) {
      const double e = k == steps ? to : from * std::pow(to / from, static_cast<double>(k) / steps);
      st_.stiffness *= e / sim_.material().contact_modulus;  // S is linear in E_c
      sim_.set_contact_modulus(e);
      sim_.set_time_step(sim_.stable_time_step());
      one_step();
    }
    apply_pending_motion();
  }
  /// Enter a stage: its phase name and progress fraction; FIRE starts afresh.
  void set_phase(std::string phase, double fraction) {
    st_.phase = std::move(phase);
    st_.fraction = fraction;
    st_.fire = fresh_fire();
    watch_ = StallWatch(p_.stall_steps, st_.steps);
  }
  /// Continue from a saved state (of a runner on this simulation).
  void set_state(RefdState st) {
    BinaryReader::check(static_cast<int>(st.base.size()) == sim_.element_count(), "REFD base radii count");
    st_ = std::move(st);
    watch_ = StallWatch(p_.stall_steps, st_.steps);  // not checkpointed: a fresh window from here
  }
  /// Safe points: `hook.safe_point` receives a writer of driver_state (the caller's loop state), then
  /// the runner's state, then the simulation.
  void set_hook(const Resumable* hook, std::function<void(BinaryWriter&)> driver_state) {
    hook_ = hook;
    driver_state_ = std::move(driver_state);
  }

  /// Step under radius control until a stable state (checked every kCheckEvery steps). With
  /// stop_porosity > 0, stop early (returning true) as soon as the porosity is at or below it
  /// (checked every step: at fixed walls the porosity only changes with the radii).
  bool stabilise(double stop_porosity = 0.0) {
    for (;;) {
      for (int k = 0; k < kCheckEvery; ++k) {
        one_step();
        if (stop_porosity > 0.0 && sim_.porosity() <= stop_porosity) {
          apply_pending_motion();
          // Steered velocities would carry the sample on past the target once phi_mu is restored
          // (seen: RD +2 points on 100 elements); the damped path keeps its velocities, as before.
          if (fire_active()) FireRelaxation::stop(sim_);
          return true;
        }
      }
      sim_.set_time_step((fire_active() ? st_.fire.time_step_factor() : 1.0) * sim_.stable_time_step());
      const double s = sim_.walls().mean_stress();
      // A load-bearing network, not spheres pressed only against the walls: the unbalanced-force
      // ratio alone would call a gas without inter-element contacts static.
      if (std::abs(s - p_.sigma0) <= p_.stress_tolerance * p_.sigma0 &&
          sim_.coordination_number() >= kMinCoordination && sim_.unbalanced_force_ratio() < p_.unbalanced_max) {
        apply_pending_motion();
        return false;
      }
      if (watch_.stalled(st_.steps, stability_distance(), sim_.porosity())) throw_stalled();
      apply_pending_motion();  // the safe point saves the motion
      if (hook_ && hook_->safe_point)
        hook_->safe_point(st_.steps, 0, [this](BinaryWriter& w) {
          if (driver_state_) driver_state_(w);
          st_.save(w);
          sim_.save_state(w);
        });
    }
  }

  /// How far the state is from stable: the largest of the three criteria's ratios (<= 1 each when met).
  double stability_distance() const {
    const double stress = std::abs(sim_.walls().mean_stress() - p_.sigma0) / (p_.stress_tolerance * p_.sigma0);
    const double network = kMinCoordination / std::max(sim_.coordination_number(), 1e-3);
    return std::max({stress, network, sim_.unbalanced_force_ratio() / p_.unbalanced_max});
  }
  [[noreturn]] void throw_stalled() const {
    throw std::runtime_error(
        "REFD: phase " + st_.phase + " at phi_mu = " + shown_number(sim_.material().friction_deg) +
        " deg made no progress towards a stable state in " + std::to_string(watch_.steps_since_progress(st_.steps)) +
        " time steps (stall_steps = " + std::to_string(p_.stall_steps) + ", or half the phase's " +
        std::to_string(watch_.steps_in_stage(st_.steps)) + " steps): mean wall stress " +
        shown_number(sim_.walls().mean_stress()) + " Pa (sigma0 " + shown_number(p_.sigma0) + " Pa +- " + shown_number(100.0 * p_.stress_tolerance) +
        " %), coordination " + shown_number(sim_.coordination_number()) + " (at least " + shown_number(kMinCoordination) +
        "), unbalanced-force ratio " + shown_number(sim_.unbalanced_force_ratio()) + " (below " + shown_number(p_.unbalanced_max) +
        "), porosity " + shown_number(sim_.porosity()));
  }

  RefdPoint point() const {
    RefdPoint r;
    r.friction_deg = sim_.material().friction_deg;
    r.porosity = sim_.porosity();
    r.coordination = sim_.coordination_number();
    r.mean_stress = sim_.walls().mean_stress();
    r.step = st_.steps;
    return r;
  }

 private:
  void one_step() {
    const double sigma = sim_.walls().mean_stress();
    if ((st_.steps % kStiffnessEvery == 0) || (st_.stiffness <= 0.0 && sigma > 0.0)) st_.stiffness = growth_stiffness();
    const double cap = growth_cap();
    double dlnr = cap;
    if (st_.stiffness > 0.0) dlnr = std::clamp(kGrowthGain * (p_.sigma0 - sigma) / st_.stiffness, -cap, cap);
    if (dlnr != 0.0) {
      st_.log_scale += dlnr;
      // FIRE's pending velocity update with the radii: one pass over the elements instead of two.
      Simulation::MotionUpdate motion;
      if (pending_) motion = [this](int e, Vec3& v, Vec3& w) { mix_(sim_, e, v, w); };
      sim_.scale_element_radii(st_.base, std::exp(st_.log_scale), motion);
      pending_ = false;
    }
    apply_pending_motion();
    sim_.step();
    if (fire_active()) {
      mix_ = st_.fire.next_mix(sim_);
      pending_ = true;
    }
    ++st_.steps;
    if (st_.steps > p_.max_steps)
      throw std::runtime_error("REFD: no stable state within max_steps = " + std::to_string(p_.max_steps) +
                               " time steps (phase " + st_.phase + ", porosity " + shown_number(sim_.porosity()) +
                               ", mean wall stress " + shown_number(sim_.walls().mean_stress()) + " Pa)");
    if (progress_ && st_.steps % kProgressEvery == 0)
      progress_(stability_progress(sim_, st_.phase, st_.fraction, st_.steps, p_.unbalanced_max));
  }

  /// FIRE relaxes the stages that lower phi_mu (phases "friction...") and any stage at phi_mu = 0 (a
  /// frictionless material), when RefdParams::fire_time_step_factor > 0. Not the growth to n_max
  /// at the material's phi_mu, nor the stabilisations of prepare_sample after phi_mu is restored.
  bool fire_active() const {
    return p_.fire_time_step_factor > 0.0 && (st_.phase.starts_with("friction") || sim_.material().friction_deg == 0.0);
  }
  FireRelaxation fresh_fire() const { return FireRelaxation(std::max(1.0, p_.fire_time_step_factor)); }
  /// FIRE's mix of the last step, if one_step left it for the next step's radius update; applied
  /// before anything outside one_step sees the motion (checks, safe points, the caller).
  void apply_pending_motion() {
    if (!pending_) return;
    FireRelaxation::apply(sim_, mix_);
    pending_ = false;
  }

  /// The largest |d ln R| of this step: growth_rate, and once the elements form a network
  /// (coordination >= kNetworkCoordination) at most growth_inertial_number in Roux's units: the
  /// growth strain rate times sqrt(m / (a sigma0)) = a sqrt(pi rho / (6 sigma0)). Computed from the
  /// state each step (no extra checkpoint state).
  double growth_cap() const {
    if (p_.growth_inertial_number <= 0.0 || sim_.coordination_number() < kNetworkCoordination) return p_.growth_rate;
    const double inertial_time =
        sim_.grain_diameter() * std::sqrt(std::numbers::pi * sim_.material().density / (6.0 * p_.sigma0));
    return std::min(p_.growth_rate, p_.growth_inertial_number * sim_.time_step() / inertial_time);
  }

  /// S = d sigma / d ln R = (1/3V) sum_contacts K_n (n . l)^2 (see the file comment).
  double growth_stiffness() const {
    const NeighborList& nl = sim_.neighbor_list();
    const auto& pf = sim_.pair_forces();
    const auto& pi = nl.pair_i();
    const auto& pj = nl.partner();
    if (pf.size() != pj.size() || pi.size() != pj.size()) return 0.0;
    const auto& sp = sim_.sphere_positions();
    const auto& sr = sim_.sphere_radii();
    const auto& se = sim_.sphere_elements();
    const auto& x = sim_.positions();
    const double ec = sim_.material().contact_modulus;
    double sum = 0.0;
    for (std::size_t p = 0; p < pf.size(); ++p) {
      if (pf[p].normal_force <= 0.0) continue;
      const int i = pi[p], j = pj[p];
      const Vec3 d = sp[j] - sp[i];
      const double len = d.norm();
      if (len <= 0.0) continue;
      const double nl_ = (d / len).dot(x[se[j]] - x[se[i]]);
      sum += pair_normal_stiffness(ec, sr[i], sr[j]) * nl_ * nl_;
    }
    return sum / (3.0 * sim_.walls().volume());
  }

  Simulation& sim_;
  RefdParams p_;
  StallWatch watch_{p_.stall_steps};
  const ProgressFn& progress_;
  RefdState st_;
  const Resumable* hook_ = nullptr;
  std::function<void(BinaryWriter&)> driver_state_;
  FireRelaxation::Mix mix_;
  bool pending_ = false;  // mix_ not yet applied
};

/// prepare_sample's friction sequence after the growth stage: the recorded path up to the bracket
/// (last state kb still looser than the target), kSubSteps finer decrements across the bracket, then
/// the regular decrements on to 0 (in case the replay drifted). Each: phi_mu and progress fraction.
struct FrictionItem {
  double friction;
  double fraction;
};

std::vector<FrictionItem> prepare_plan(int friction_steps, double phi, int kb) {
  const int n = friction_steps;
  const double states = n + 1.0;
  const auto friction_at = [&](int i) { return i >= n ? 0.0 : phi * (1.0 - static_cast<double>(i) / n); };
  std::vector<FrictionItem> items;
  int i = 0;
  while (i < kb) {
    ++i;
    items.push_back({friction_at(i), i / states});
  }
  if (i < n) {
    const double hi = friction_at(i), lo = friction_at(i + 1);
    for (int j = 1; j <= kSubSteps; ++j)
      items.push_back({j == kSubSteps ? lo : hi - (hi - lo) * j / kSubSteps, (i + static_cast<double>(j) / kSubSteps) / states});
    ++i;
  }
  while (i < n) {
    ++i;
    items.push_back({friction_at(i), i / states});
  }
  return items;
}

/// The simulation of a REFD protocol resumed from a checkpoint: a fresh one (templates rebuilt) with
/// the saved state and the spec's thread count.
Simulation resumed_sample(const SampleSpec& spec, const Material& material, BinaryReader& r) {
  Simulation sim(material);
  sim.load_state(r);
  sim.set_threads(spec.threads);
  BinaryReader::check(sim.has_walls(), "REFD simulation without walls");
  return sim;
}

}  // namespace

void write_refd_point(BinaryWriter& w, const RefdPoint& p) {
  w.f64(p.friction_deg);
  w.f64(p.porosity);
  w.f64(p.coordination);
  w.f64(p.mean_stress);
  w.i64(p.step);
}

RefdPoint read_refd_point(BinaryReader& r) {
  RefdPoint p;
  p.friction_deg = r.f64("REFD point");
  p.porosity = r.f64("REFD point");
  p.coordination = r.f64("REFD point");
  p.mean_stress = r.f64("REFD point");
  p.step = r.i64("REFD point");
  return p;
}

// ---------------------------------------------------------------------------------------------
// Eq. 8.

namespace {
void check_bounds(double n_min, double n_max) {
  detail::require(std::isfinite(n_min) && n_min >= 0.0 && n_min < 1.0, "n_min", n_min, "[0, 1)");
  detail::require(std::isfinite(n_max) && n_max > n_min && n_max < 1.0, "n_max", n_max,
                  "(n_min = " + shown_number(n_min) + ", 1)");
}
}  // namespace

double relative_density(double n, double n_min, double n_max) {
  check_bounds(n_min, n_max);
  detail::require(std::isfinite(n) && n >= 0.0 && n < 1.0, "porosity n", n, "[0, 1)");
  return (n_max - n) * (1.0 - n_min) / ((n_max - n_min) * (1.0 - n));
}

double porosity_at_relative_density(double rd, double n_min, double n_max) {
  check_bounds(n_min, n_max);
  detail::require(std::isfinite(rd) && rd >= 0.0 && rd <= 1.0, "relative density rd", rd, "[0, 1] (a fraction)");
  // RD (1 - n) c' = n_max - n with c = RD (n_max - n_min) / (1 - n_min): c - c n = n_max - n.
  const double c = rd * (n_max - n_min) / (1.0 - n_min);
  return (n_max - c) / (1.0 - c);
}

// ---------------------------------------------------------------------------------------------
// Validation.

void SampleSpec::validate(const JobLimits& limits) const {
  detail::require(spheres_per_element >= 1 && spheres_per_element <= 4, "sample.spheres_per_element",
                  spheres_per_element, "1..4 (1R..4R)");
  // Above 1 + 1.005 every 2R..4R template is crossable (README, "Crossing check"); 1e308 would
  // overflow the sphere offsets before the crossing check could say so.
  detail::require(std::isfinite(angularity) && angularity >= 0.0 && angularity <= kMaxAngularity, "sample.angularity",
                  angularity, "[0, " + shown_number(kMaxAngularity) + "] (crossable above 2.005)");
  detail::require(elements >= 1 && elements <= limits.max_elements, "sample.elements", elements,
                  "1.." + std::to_string(limits.max_elements) +
                      (limits.elements_source.empty() ? "" : " " + limits.elements_source));
  detail::require(std::isfinite(rmax_over_rmin) && rmax_over_rmin >= 1.0 && rmax_over_rmin <= kMaxRadiusRatio,
                  "sample.rmax_over_rmin", rmax_over_rmin, "[1, " + shown_number(kMaxRadiusRatio) + "]");
  detail::require(std::isfinite(box_volume) && box_volume > 0.0 && box_volume <= kMaxBoxVolume, "sample.box_volume_m3",
                  box_volume, "(0, 1e6]");
  detail::require(threads >= 1 && threads <= kMaxThreads, "sample.threads", threads, "1.." + std::to_string(kMaxThreads));
}

void RefdParams::validate() const {
  detail::require_positive("refd.sigma0_pa", sigma0);
  detail::require(std::isfinite(growth_rate) && growth_rate > 0.0 && growth_rate <= kMaxGrowthRate, "refd.growth_rate",
                  growth_rate, "(0, " + shown_number(kMaxGrowthRate) + "]");
  detail::require(std::isfinite(growth_inertial_number) && growth_inertial_number >= 0.0 && growth_inertial_number <= 1.0,
                  "refd.growth_inertial_number", growth_inertial_number, "[0, 1] (0: no cap)");
  detail::require(damping == -1.0 || (damping >= 0.0 && damping < 1.0), "refd.damping", damping,
                  "[0, 1), or -1 for the material's local damping");
  detail::require(frictionless_damping == -1.0 || (frictionless_damping >= 0.0 && frictionless_damping < 1.0),
                  "refd.frictionless_damping", frictionless_damping, "[0, 1), or -1 for damping's");
  detail::require(std::isfinite(max_stiffness_ratio) && (max_stiffness_ratio == 0.0 || (max_stiffness_ratio >= kMinStiffnessCap && max_stiffness_ratio <= kMaxStiffnessCap)),
                  "refd.max_stiffness_ratio", max_stiffness_ratio,
                  "0 (off) or [100, 1e12]");
  detail::require(fire_time_step_factor == 0.0 || (fire_time_step_factor >= 1.0 && fire_time_step_factor <= kMaxFireFactor),
                  "refd.fire_time_step_factor", fire_time_step_factor,
                  "0 (FIRE off) or [1, " + shown_number(kMaxFireFactor) + "]");
  require_fraction_open("refd.unbalanced_max", unbalanced_max);
  require_fraction_open("refd.stress_tolerance", stress_tolerance);
  detail::require(friction_steps >= 1 && friction_steps <= kMaxFrictionSteps, "refd.friction_steps", friction_steps,
                  "1.." + std::to_string(kMaxFrictionSteps));
  detail::require(max_steps >= 1 && max_steps <= kMaxSteps, "refd.max_steps", static_cast<double>(max_steps), "1..1e10");
  detail::require(stall_steps >= 1, "refd.stall_steps", static_cast<double>(stall_steps), ">= 1");
}

Material preparation_material(const Material& material, const RefdParams& refd) {
  Material m = material;
  if (refd.damping != -1.0) m.local_damping = refd.damping;
  if (refd.max_stiffness_ratio > 0.0) m.contact_modulus = std::min(m.contact_modulus, refd.max_stiffness_ratio * refd.sigma0);
  return m;
}

double preparation_damping(const Material& material, const RefdParams& refd, double phi_mu_deg) {
  if (phi_mu_deg == 0.0 && refd.frictionless_damping != -1.0) return refd.frictionless_damping;
  return preparation_material(material, refd).local_damping;
}

void PorosityBounds::validate() const {
  detail::require(std::isfinite(n_min) && n_min >= 0.0 && n_min < 1.0, "bounds.n_min", n_min, "[0, 1)");
  detail::require(std::isfinite(n_max) && n_max > n_min && n_max < 1.0, "bounds.n_max", n_max,
                  "(n_min = " + shown_number(n_min) + ", 1)");
  detail::require_count("bounds.path", path.size(), "points", kMaxPathPoints);
  for (std::size_t i = 0; i < path.size(); ++i) {
    const RefdPoint& p = path[i];
    const std::string at = "bounds.path[" + std::to_string(i) + "].";
    detail::require(std::isfinite(p.friction_deg) && p.friction_deg >= 0.0 && p.friction_deg < 90.0, at + "friction_deg",
                    p.friction_deg, "[0, 90)");
    detail::require(std::isfinite(p.porosity) && p.porosity >= 0.0 && p.porosity < 1.0, at + "porosity", p.porosity,
                    "[0, 1)");
    detail::require(std::isfinite(p.coordination) && p.coordination >= 0.0, at + "coordination", p.coordination,
                    ">= 0 and finite");
    detail::require(std::isfinite(p.mean_stress) && p.mean_stress >= 0.0, at + "mean_stress_pa", p.mean_stress,
                    ">= 0 and finite");
    detail::require(p.step >= 0, at + "step", static_cast<double>(p.step), ">= 0");
  }
  if (steps < 0) throw InputError("bounds.steps", std::to_string(steps), ">= 0");
}

// ---------------------------------------------------------------------------------------------
// Generation.

Simulation generate_sample(const SampleSpec& spec, const Material& material) {
  spec.validate();
  const ElementTemplate tmpl = ElementTemplate::standard(spec.spheres_per_element, spec.angularity);
  check_not_crossable(tmpl, spec.rmax_over_rmin);
  Simulation sim(material);
  const int tid = sim.add_template(tmpl);

  // R_min such that the elements fill kInitialSolidFraction of the cube: E[R^3] for R uniform in
  // [R_min, k R_min] is R_min^3 (k^4 - 1) / (4 (k - 1)) (R_min^3 when k = 1).
  const double k = spec.rmax_over_rmin;
  const double mean_r3 = k > 1.0 ? (std::pow(k, 4) - 1.0) / (4.0 * (k - 1.0)) : 1.0;
  const double side = std::cbrt(spec.box_volume);
  const double rmin = std::cbrt(kInitialSolidFraction * spec.box_volume / (spec.elements * tmpl.volume() * mean_r3));
  const double rmax = k * rmin;
  if (side <= 2.0 * tmpl.bounding_radius() * rmax)
    throw std::invalid_argument("elements = " + std::to_string(spec.elements) +
                                ": too few for a cube of this size (an element is as large as the box)");
  PlacementSpec place;
  place.templates = {tid};
  place.count = spec.elements;
  place.rmin = rmin;
  place.rmax = rmax;
  place.lo = Vec3::Zero();
  place.hi = Vec3::Constant(side);
  PortableRng rng(spec.seed);
  place_random_elements(sim, place, rng);
  sim.sort_elements_spatially();
  sim.set_walls(WallBox(Vec3::Zero(), Vec3::Constant(side)));
  sim.set_time_step(sim.stable_time_step());
  sim.set_threads(spec.threads);
  return sim;
}

// ---------------------------------------------------------------------------------------------
// REFD.

PorosityBounds find_porosity_bounds(const SampleSpec& spec, const Material& material, const RefdParams& refd,
                                    const ProgressFn& progress) {
  return find_porosity_bounds(spec, material, refd, progress, Resumable{});
}

PorosityBounds find_porosity_bounds(const SampleSpec& spec, const Material& material, const RefdParams& refd,
                                    const ProgressFn& progress, const Resumable& hook) {
  refd.validate();
  const Material prep = preparation_material(material, refd);
  const double phi = material.friction_deg;
  const double states = refd.friction_steps + 1.0;
  // Stage 0: growth to n_max; stage i = 1..friction_steps: phi_mu lowered to its i-th value.
  const int stages = phi > 0.0 ? refd.friction_steps + 1 : 1;
  PorosityBounds b;
  int stage = 0;
  RefdState saved;
  bool resumed = hook.resume != nullptr;
  Simulation sim(prep);
  if (resumed) {
    spec.validate();
    BinaryReader& r = *hook.resume;
    BinaryReader::check(r.u32("porosity bounds tag") == kBoundsTag, "porosity bounds section missing");
    stage = r.i32("porosity bounds stage");
    const std::size_t n = r.count(5 * sizeof(double), "REFD path");
    for (std::size_t k = 0; k < n; ++k) b.path.push_back(read_refd_point(r));
    BinaryReader::check(stage >= 0 && stage < stages && b.path.size() == static_cast<std::size_t>(stage),
                        "porosity bounds stage " + std::to_string(stage));
    saved.load(r);
    sim = resumed_sample(spec, prep, r);
  } else {
    sim = generate_sample(spec, prep);
  }
  RefdRunner run(sim, refd, progress);
  if (resumed) run.set_state(std::move(saved));
  run.set_hook(&hook, [&](BinaryWriter& w) {
    w.u32(kBoundsTag);
    w.i32(stage);
    w.u64(b.path.size());
    for (const RefdPoint& p : b.path) write_refd_point(w, p);
  });
  for (; stage < stages; ++stage) {
    if (!resumed) {  // a resumed stage has its friction and phase already
      if (stage == 0) {
        run.set_phase("growth", 0.0);
      } else {
        const int i = stage;
        sim.set_friction_deg(i == refd.friction_steps ? 0.0 : phi * (1.0 - static_cast<double>(i) / refd.friction_steps));
        run.set_phase("friction", i / states);
      }
      sim.set_local_damping(preparation_damping(material, refd, sim.material().friction_deg));
    }
    resumed = false;
    run.stabilise();
    b.path.push_back(run.point());
  }
  b.n_max = b.path.front().porosity;
  b.n_min = b.path.back().porosity;
  b.steps = run.steps();
  return b;
}

SampleResult prepare_sample(const SampleSpec& spec, const Material& material, const RefdParams& refd,
                            const PorosityBounds& bounds, double rd, Simulation* out, const ProgressFn& progress) {
  return prepare_sample(spec, material, refd, bounds, rd, out, progress, Resumable{});
}

SampleResult prepare_sample(const SampleSpec& spec, const Material& material, const RefdParams& refd,
                            const PorosityBounds& bounds, double rd, Simulation* out, const ProgressFn& progress,
                            const Resumable& hook) {
  if (!out) throw std::invalid_argument("prepare_sample: sim is null: allowed a Simulation to receive the sample");
  refd.validate();
  SampleResult res;
  res.target_rd = rd;
  res.target_porosity = porosity_at_relative_density(rd, bounds.n_min, bounds.n_max);
  const double target = res.target_porosity;
  const double phi = material.friction_deg;

  // The bracket on the recorded path: last state (index kb) still looser than the target.
  int kb = -1;
  for (int i = 0; i < static_cast<int>(bounds.path.size()); ++i)
    if (bounds.path[i].porosity > target) kb = i;

  // Replay the path up to the bracket, then lower phi_mu in kSubSteps finer decrements across it,
  // then (if the replay drifted) on along the regular decrements. In the friction phase the porosity
  // is watched every step, and the run stops the moment it reaches the target, even in the middle
  // of a collapse. Stage 0: growth; 1..items: the friction sequence; items + 1: phi_mu restored and
  // stabilised.
  // With a preparation material of its own (RefdParams damping, max_stiffness_ratio), one more
  // stage, restored_stage, gives the sample the material's E_c and damping and stabilises it again:
  // the radius control takes back the extra overlap of the softer contacts.
  const Material prep = preparation_material(material, refd);
  const bool own_material = prep.contact_modulus != material.contact_modulus ||
                            preparation_damping(material, refd, phi) != material.local_damping;
  const std::vector<FrictionItem> items = prepare_plan(refd.friction_steps, phi, kb);
  const int item_count = static_cast<int>(items.size());  // items are stages 1..item_count
  // With FIRE, the finer decrements can end looser than the bounds job's one decrement across the
  // bracket (seen: 300 1R elements at phi_mu = 0, 0.006 looser, and RD 90 % came out at 80 %). Then
  // the bracket is run again from its start (saved when the first sub-decrement begins) in the
  // bounds job's decrement: the same trajectory bit for bit, so certain to cross the target. That is
  // fallback_stage, after the items; the steps of the discarded attempt are counted in res.steps.
  const bool has_bracket = kb >= 0 && kb < refd.friction_steps && phi > 0.0;
  const int first_sub = kb + 1, last_sub = kb + kSubSteps;  // their stage numbers
  const int fallback_stage = refd.fire_time_step_factor > 0.0 && has_bracket ? item_count + 1 : -1;
  const int final_stage = item_count + 1 + (fallback_stage > 0 ? 1 : 0);
  const int restored_stage = final_stage + 1;
  const int last_stage = own_material ? restored_stage : final_stage;
  int stage = 0;
  std::string bracket;     // runner and simulation state at the bracket's start (fallback_stage)
  long discarded = 0;      // steps of a fine attempt that fallback_stage replaced
  RefdState saved;
  bool resumed = hook.resume != nullptr;
  Simulation sim(prep);
  if (resumed) {
    spec.validate();
    BinaryReader& r = *hook.resume;
    const std::uint32_t tag = r.u32("sample tag");
    BinaryReader::check(tag == kPrepareTag || tag == kPrepare2Tag || tag == kPrepare3Tag,
                        "sample preparation section missing");
    stage = r.i32("sample stage");
    res.friction_at_stop_deg = r.f64("sample friction at stop");
    if (tag != kPrepareTag) {
      res.porosity = r.f64("sample porosity");
      res.coordination = r.f64("sample coordination");
    }
    if (tag == kPrepare3Tag) {
      discarded = r.i64("sample discarded steps");
      bracket = r.str("sample bracket state");
    }
    BinaryReader::check(stage >= 0 && stage <= last_stage, "sample stage " + std::to_string(stage));
    saved.load(r);
    sim = resumed_sample(spec, prep, r);
  } else {
    sim = generate_sample(spec, prep);
  }
  RefdRunner run(sim, refd, progress);
  if (resumed) run.set_state(std::move(saved));
  run.set_hook(&hook, [&](BinaryWriter& w) {
    w.u32(kPrepare3Tag);
    w.i32(stage);
    w.f64(res.friction_at_stop_deg);
    w.f64(res.porosity);
    w.f64(res.coordination);
    w.i64(discarded);
    w.str(bracket);
  });
  // A stage's entry: phi_mu, the preparation damping that goes with it, the phase (FIRE reset).
  const auto enter_stage = [&](double friction, std::string phase, double fraction) {
    sim.set_friction_deg(friction);
    sim.set_local_damping(preparation_damping(material, refd, friction));
    run.set_phase(std::move(phase), fraction);
  };
  // The stage after friction item `s` (1-based), or the final one after the last item.
  const auto after_item = [&](int s) { return s < item_count ? s + 1 : final_stage; };
  for (;;) {
    const bool enter = !resumed;  // a resumed stage has its friction and phase already
    resumed = false;
    if (stage == 0) {
      if (enter) {
        run.set_phase("growth", 0.0);
        sim.set_local_damping(preparation_damping(material, refd, phi));
      }
      run.stabilise();
      const bool done = sim.porosity() <= target || phi <= 0.0;
      stage = done ? final_stage : 1;
    } else if (stage == fallback_stage) {
      const FrictionItem& lo = items[last_sub - 1];
      if (enter) {
        discarded += run.steps();
        BinaryReader r(bracket);
        RefdState st;
        st.load(r);
        sim.load_state(r);
        discarded -= st.steps;
        run.set_state(std::move(st));
        bracket.clear();
        enter_stage(lo.friction, "friction, bracket again", lo.fraction);
      }
      const bool done = run.stabilise(target) || sim.porosity() <= target;
      // Not crossed (not expected: the bounds job's own trajectory): on along the regular decrements.
      stage = done ? final_stage : after_item(last_sub);
    } else if (stage < final_stage) {
      const FrictionItem& it = items[stage - 1];
      if (enter) {
        if (stage == first_sub && fallback_stage > 0) {
          BinaryWriter w;
          run.state().save(w);
          sim.save_state(w);
          bracket = w.take();
        }
        enter_stage(it.friction, "friction", it.fraction);
      }
      const bool done = run.stabilise(target) || sim.porosity() <= target;
      stage = done ? final_stage : (stage == last_sub && fallback_stage > 0 ? fallback_stage : after_item(stage));
    } else if (stage == final_stage) {
      if (enter) {
        res.friction_at_stop_deg = sim.material().friction_deg;
        enter_stage(phi, "stabilise", 1.0);
      }
      run.stabilise();
      // The sample as eq. 8 sees it: at the preparation's stiffness, like the bounds it is compared
      // with (with the material's E_c, the sample and both bounds would all be ~20 / (E_c / sigma0)
      // looser: measured +0.002 at E_c / sigma0 = 1e4).
      res.porosity = sim.porosity();
      res.coordination = sim.coordination_number();
      if (stage == last_stage) break;
      stage = restored_stage;
    } else {
      if (enter) {
        run.set_phase("stabilise", 1.0);
        sim.set_local_damping(material.local_damping);
        if (sim.material().contact_modulus != material.contact_modulus)
          run.ramp_contact_modulus(material.contact_modulus, kModulusRampSteps);
      }
      run.stabilise();
      break;
    }
  }
  res.rd = relative_density(res.porosity, bounds.n_min, bounds.n_max);
  res.steps = run.steps() + discarded;
  *out = std::move(sim);
  return res;
}

// ---------------------------------------------------------------------------------------------
// Isotropic compression.

IsotropicResult compress_isotropically(Simulation& sim, double sigma3, double tolerance, double unbalanced_max,
                                       long max_steps, const ProgressFn& progress) {
  return compress_isotropically(sim, sigma3, tolerance, unbalanced_max, max_steps, progress, Resumable{});
}

IsotropicResult compress_isotropically(Simulation& sim, double sigma3, double tolerance, double unbalanced_max,
                                       long max_steps, const ProgressFn& progress, const Resumable& hook,
                                       long stall_steps) {
  detail::require_positive("sigma3_pa", sigma3);
  detail::require(stall_steps >= 1, "isotropic.stall_steps", static_cast<double>(stall_steps), ">= 1");
  require_fraction_open("isotropic.tolerance", tolerance);
  require_fraction_open("isotropic.unbalanced_max", unbalanced_max);
  detail::require(max_steps >= 1, "isotropic.max_steps", static_cast<double>(max_steps), ">= 1");
  IsotropicResult r;
  if (hook.resume) {
    BinaryReader& in = *hook.resume;
    BinaryReader::check(in.u32("isotropic tag") == kIsotropicTag, "isotropic compression section missing");
    r.steps = in.i64("isotropic steps");
    r.max_stress_error = in.f64("isotropic stress error");
    sim.load_state(in);
  }
  if (!sim.has_walls()) throw std::invalid_argument("compress_isotropically: the simulation has no wall box");
  if (sim.element_count() == 0) throw std::invalid_argument("compress_isotropically: the simulation has no element");
  if (!hook.resume) {
    // Wall speed cap: 2e-3 R_min per time step (as the engine's tested six-wall servo packing): slow
    // next to the contact overlap scale, fast enough to reach sigma3 in a few thousand steps.
    sim.set_time_step(sim.stable_time_step());
    double rmin = std::numeric_limits<double>::infinity();
    for (int e = 0; e < sim.element_count(); ++e) rmin = std::min(rmin, sim.element_radius(e));
    const double cap = 2e-3 * rmin / sim.time_step();
    for (int a = 0; a < 3; ++a) sim.walls().set_stress(a, sigma3, cap);
  }
  const auto error = [&] {
    double m = 0.0;
    for (const Wall& w : sim.walls().walls()) m = std::max(m, std::abs(w.stress - sigma3) / sigma3);
    return m;
  };
  StallWatch watch(stall_steps, r.steps);  // not checkpointed: a resumed run starts a fresh window
  for (;;) {
    sim.step(100);
    r.steps += 100;
    r.max_stress_error = error();
    if (r.max_stress_error <= tolerance && sim.unbalanced_force_ratio() < unbalanced_max) break;
    if (watch.stalled(r.steps, std::max(r.max_stress_error / tolerance, sim.unbalanced_force_ratio() / unbalanced_max),
                      sim.porosity()))
      throw std::runtime_error("compress_isotropically: no progress towards sigma3 in " +
                               std::to_string(watch.steps_since_progress(r.steps)) + " time steps (stall_steps = " +
                               std::to_string(stall_steps) + ", or half the compression's " +
                               std::to_string(r.steps) + " steps): max wall stress error " +
                               shown_number(r.max_stress_error) + " (within " + shown_number(tolerance) +
                               "), unbalanced-force ratio " + shown_number(sim.unbalanced_force_ratio()) + " (below " +
                               shown_number(unbalanced_max) + "), porosity " + shown_number(sim.porosity()));
    if (progress && r.steps % kProgressEvery == 0)
      progress(stability_progress(sim, "isotropic", std::min(1.0, sim.walls().mean_stress() / sigma3), r.steps,
                                  unbalanced_max));
    if (r.steps >= max_steps)
      throw std::runtime_error("compress_isotropically: walls not within tolerance = " + shown_number(tolerance) +
                               " of sigma3 within max_steps = " + std::to_string(max_steps) +
                               " (max wall stress error " + shown_number(r.max_stress_error) + ")");
    // Safe point: the end of an iteration, the whole state in r and sim.
    if (hook.safe_point)
      hook.safe_point(r.steps, 0, [&](BinaryWriter& w) {
        w.u32(kIsotropicTag);
        w.i64(r.steps);
        w.f64(r.max_stress_error);
        sim.save_state(w);
      });
  }
  r.porosity = sim.porosity();
  r.coordination = sim.coordination_number();
  return r;
}

}  // namespace dem
