#pragma once
// Sample preparation protocols of the paper (sections 2.3, 2.4; DESIGN.md 4): random generation of
// small elements in a box, REFD (radius expansion - friction decrease) to find the porosity bounds
// n_max and n_min, a sample at a target relative density (eq. 8), and isotropic compression to sigma_3.
// SI units throughout (stresses in Pa, angles in degrees where named _deg).
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "dem/checkpoint.hpp"
#include "dem/job_limits.hpp"
#include "dem/material.hpp"
#include "dem/simulation.hpp"
#include "dem/stall_watch.hpp"

namespace dem {

/// Relative density, eq. 8: RD = (n_max - n)(1 - n_min) / ((n_max - n_min)(1 - n)), as a fraction
/// (0 at n_max, 1 at n_min). Throws std::invalid_argument unless 0 <= n_min < n_max < 1.
double relative_density(double n, double n_min, double n_max);
/// Eq. 8 solved for the porosity n that has relative density rd (a fraction in [0, 1]).
double porosity_at_relative_density(double rd, double n_min, double n_max);

/// What the sample is made of (the paper's element model and granulometry).
struct SampleSpec {
  int spheres_per_element = 3;   ///< 1..4 (1R..4R)
  double angularity = 1.3;       ///< ang = d/(2R), eq. 7
  int elements = 8000;           ///< number of elements (paper 3.1: 8,000)
  double rmax_over_rmin = 2.0;   ///< R_max/R_min, radii uniform in [R_min, R_max]
  double box_volume = 1.0;       ///< initial cube volume [m^3]
  std::uint64_t seed = 1;        ///< same seed, same sample
  int threads = 1;               ///< threads (results do not depend on it)
  static constexpr double kMaxAngularity = 10.0;
  static constexpr double kMaxRadiusRatio = 100.0;
  static constexpr double kMaxBoxVolume = 1e6;  ///< [m^3]
  static constexpr int kMaxThreads = 1024;
  /// Throws InputError naming the field ("sample.elements"), the value and the allowed range;
  /// sample.elements at most limits.max_elements.
  void validate(const JobLimits& limits = {}) const;
};

/// Numerical parameters of the REFD protocol.
struct RefdParams {
  double sigma0 = 1e3;              ///< sigma_0 [Pa], the small stress held on the walls (default 1 kPa)
  double growth_rate = 2e-5;        ///< relative radius growth per step while below sigma_0 [-]
  /// Once the elements form a network (coordination >= 1), the growth is also capped at this inertial
  /// number: d ln R / dt <= I_g / sqrt(m / (a sigma_0)) (Roux's form, a = Simulation::grain_diameter),
  /// the paper's "sufficiently low speed at which the elements enlarge" in units that do not depend on
  /// E_c, sigma_0 or the time step. 0: no cap (only growth_rate).
  double growth_inertial_number = 0.0;
  /// Local damping during the preparation (REFD and the sample at RD) [-], in [0, 1); -1: the
  /// material's. The material's damping is restored with its phi_mu before the sample is handed on.
  /// The default, 0.05, gives both of the paper's Table 2 cases within 0.01 at 8,000 elements (0.2
  /// left n_max 0.02-0.03 too loose: README section 6).
  double damping = 0.05;
  /// Local damping while phi_mu = 0 (the n_min stage, and a frictionless material) [-], in [0, 1);
  /// -1: `damping`'s. Without FIRE (fire_time_step_factor = 0) the damping is all that dissipates,
  /// and 0.2 then takes fewer steps than 0.05; with FIRE, 0.05 does (README section 6).
  double frictionless_damping = 0.05;
  /// In the stages that lower phi_mu (and any stage at phi_mu = 0), relax with FIRE
  /// (dem/fire_relaxation.hpp) beside the local damping, the time step growing up to this multiple of
  /// the stable one [-]: 0 (off) or [1, 10]. These stages creep towards the stability criterion (at
  /// phi_mu = 0 nothing but the damping stops the soft collective modes); FIRE steers the velocities
  /// along the forces and stops them when the power turns negative. Not used in the growth to n_max
  /// nor once phi_mu is restored. Default 2; 3 left n_min up to 0.005 looser (README section 6).
  double fire_time_step_factor = 2.0;
  /// Largest E_c / sigma_0 the preparation uses [-]: a stiffer material is prepared with the contact
  /// modulus max_stiffness_ratio * sigma_0 and gets its own back at the end (prepare_sample). In
  /// reduced units the preparation depends on E_c and sigma_0 only through their ratio, and the steps
  /// it needs grow faster than its square root, while above ~1e4 the packing is in the rigid limit
  /// (overlaps ~1e-4 of a radius). 0: always the material's E_c. The default, 1e4, prepares a sample
  /// at sigma_0 = 1 kPa in the steps one at 100 kPa takes (README section 6).
  double max_stiffness_ratio = 1e4;
  double unbalanced_max = 1e-2;     ///< a state is stable when the unbalanced-force ratio is below this
  double stress_tolerance = 0.05;   ///< and the mean wall stress within this fraction of sigma_0
  int friction_steps = 10;          ///< phi_mu is lowered to 0 in this many equal decrements
  long max_steps = 20'000'000;      ///< give up (std::runtime_error) beyond this many time steps
  /// Give up (std::runtime_error) when a phase gets no nearer to a stable state in this many steps,
  /// or half the phase's steps so far if more (dem/stall_watch.hpp). Reads the state only, so not
  /// an input of the result (not in the fingerprint nor on the wire).
  long stall_steps = StallWatch::kDefaultMinWindow;
  static constexpr double kMaxGrowthRate = 0.01;
  static constexpr double kMinStiffnessCap = 100.0, kMaxStiffnessCap = 1e12;  ///< max_stiffness_ratio when on
  static constexpr double kMaxFireFactor = 10.0;
  static constexpr int kMaxFrictionSteps = 1000;  ///< the paper: 10
  static constexpr long kMaxSteps = 10'000'000'000;
  /// Throws InputError naming the field ("refd.sigma0_pa"), the value and the allowed range.
  void validate() const;
};

/// One stabilised state on the REFD path.
struct RefdPoint {
  double friction_deg = 0.0;  ///< phi_mu at this state
  double porosity = 0.0;      ///< n
  double coordination = 0.0;  ///< z
  double mean_stress = 0.0;   ///< mean wall stress [Pa]
  long step = 0;              ///< time steps since the start of the protocol
};
/// A RefdPoint in a checkpoint (dem/checkpoint.hpp): four doubles and the step.
void write_refd_point(BinaryWriter& w, const RefdPoint& p);
RefdPoint read_refd_point(BinaryReader& r);

struct PorosityBounds {
  double n_max = 0.0;
  double n_min = 0.0;
  std::vector<RefdPoint> path;  ///< from phi_mu (n_max) down to 0 (n_min)
  long steps = 0;
  static constexpr std::size_t kMaxPathPoints = 10'000;  ///< REFD: friction_steps + 1
  /// 0 <= n_min < n_max < 1, both finite, a path of valid points, steps >= 0; throws InputError
  /// naming the field ("bounds.n_min").
  void validate() const;
};

/// Progress of a long protocol, for a terminal line or a stream: phase name, porosity, mean wall
/// stress [Pa] and a fraction done in [0, 1] (for an ETA). A protocol that waits for a stable state
/// also gives the unbalanced-force ratio now and the value it must fall under: a stabilisation can
/// take most of a run (hours for a frictionless 8,000-element packing) with the fraction unchanged.
struct Progress {
  std::string phase;
  double porosity = 0.0;
  double mean_stress = 0.0;
  double fraction = 0.0;
  long step = 0;
  double unbalanced = 0.0;      ///< unbalanced-force ratio (Simulation::unbalanced_force_ratio)
  double unbalanced_max = 0.0;  ///< stable below this; 0 when the phase does not wait for it
};
using ProgressFn = std::function<void(const Progress&)>;

/// The material a preparation under `refd` works with: `material` with RefdParams::damping and
/// the contact modulus capped at max_stiffness_ratio * sigma0 (each only when set).
Material preparation_material(const Material& material, const RefdParams& refd);
/// The local damping of a preparation stage at friction angle phi_mu_deg: frictionless_damping at
/// 0 (when set), else the preparation material's.
double preparation_damping(const Material& material, const RefdParams& refd, double phi_mu_deg);

/// A simulation holding a freshly generated sample: elements of `spec` at random positions and
/// orientations without contact, small, in a cube of spec.box_volume, six fixed walls, time step set.
Simulation generate_sample(const SampleSpec& spec, const Material& material);

/// REFD from a fresh sample: n_max at the material's phi_mu, then n_min at phi_mu = 0.
PorosityBounds find_porosity_bounds(const SampleSpec& spec, const Material& material, const RefdParams& refd,
                                    const ProgressFn& progress = {});
/// The same, resumable (dem/checkpoint.hpp): a safe point at every stability check that finds the
/// state not yet stable (every 50 steps); with hook.resume, continues from a state written there.
PorosityBounds find_porosity_bounds(const SampleSpec& spec, const Material& material, const RefdParams& refd,
                                    const ProgressFn& progress, const Resumable& hook);

struct SampleResult {
  double target_rd = 0.0;        ///< requested RD (fraction)
  double target_porosity = 0.0;  ///< eq. 8 solved for n
  double porosity = 0.0;         ///< after restoring phi_mu and stabilising, at the preparation's E_c (as the bounds)
  double rd = 0.0;               ///< eq. 8 at the reached porosity (the simulation handed on has the
                                 ///< material's E_c and is ~20 / (E_c / sigma0) of the preparation looser)
  double coordination = 0.0;     ///< z
  double friction_at_stop_deg = 0.0;  ///< phi_mu on the REFD path where the target was passed
  long steps = 0;
};

/// Reruns the REFD path of `spec` (deterministic, so the same path) up to the last state still looser
/// than the porosity of `rd` (a fraction), lowers phi_mu across that bracket in finer decrements and
/// stops at the first configuration at or beyond the target porosity (paper 2.4: "the closest
/// geometric configuration beyond the porosity sought"), restores the material's phi_mu and
/// stabilises. `sim` receives the sample. Stopping only at stable states would overshoot by tens of
/// percent of RD between two friction decrements.
SampleResult prepare_sample(const SampleSpec& spec, const Material& material, const RefdParams& refd,
                            const PorosityBounds& bounds, double rd, Simulation* sim,
                            const ProgressFn& progress = {});
/// The same, resumable: safe points as in find_porosity_bounds. Resuming needs the same spec,
/// material, refd, bounds and rd as the run that wrote the state.
SampleResult prepare_sample(const SampleSpec& spec, const Material& material, const RefdParams& refd,
                            const PorosityBounds& bounds, double rd, Simulation* sim, const ProgressFn& progress,
                            const Resumable& hook);

struct IsotropicResult {
  double porosity = 0.0;
  double coordination = 0.0;
  double max_stress_error = 0.0;  ///< max over the six walls of |sigma - sigma_3| / sigma_3 at the end
  long steps = 0;
};

/// All six walls servo-controlled to sigma3 [Pa] until every wall is within `tolerance` (fraction,
/// default 1%) of it and the unbalanced-force ratio is below `unbalanced_max`.
IsotropicResult compress_isotropically(Simulation& sim, double sigma3, double tolerance = 0.01,
                                       double unbalanced_max = 1e-2, long max_steps = 20'000'000,
                                       const ProgressFn& progress = {});
/// The same, resumable: a safe point every 100 steps (end of a loop iteration); with hook.resume,
/// `sim` (empty, or holding the same templates) receives the saved simulation and the loop goes on.
/// Fails (std::runtime_error) when the walls get no nearer to sigma3 in stall_steps steps (or half the
/// steps so far, whichever is more: dem/stall_watch.hpp).
IsotropicResult compress_isotropically(Simulation& sim, double sigma3, double tolerance, double unbalanced_max,
                                       long max_steps, const ProgressFn& progress, const Resumable& hook,
                                       long stall_steps = StallWatch::kDefaultMinWindow);

}  // namespace dem
