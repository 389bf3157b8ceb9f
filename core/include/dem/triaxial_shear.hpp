#pragma once
// Drained triaxial compression (paper 3.1, DESIGN.md 4): from an isotropically compressed sample in a
// wall box, the two z walls close at a constant axial strain rate while the four lateral walls are
// servo-controlled to hold sigma_3. Optional unload-reload cycles; stops at a final axial strain.
//
// Strains are fractions, measured on the wall box from the state at the start of the shear:
// eps1 = 1 - Lz/Lz0 and eps3 = 1 - (Lx/Lx0 + Ly/Ly0)/2 (compression positive), eps_v = V/V0 - 1
// (positive for DILATION, as in the paper's figures). Stresses in Pa, compression positive:
// sigma1 = mean of the two z walls, sigma3 = mean of the four lateral walls, q = sigma1 - sigma3,
// p = (sigma1 + 2 sigma3)/3.
#include <cstddef>
#include <functional>
#include <string>
#include <vector>

#include "dem/checkpoint.hpp"
#include "dem/simulation.hpp"
#include "dem/triaxial_analysis.hpp"

namespace dem {

/// An unload-reload cycle: at axial strain `at_strain`, unload (walls reversed at the same rate) until
/// q falls to `unload_to_fraction` of its value there, then reload.
struct LoadCycle {
  double at_strain = 0.0;
  double unload_to_fraction = 0.5;
};

struct TriaxialParams {
  double strain_rate = 0.0;          ///< axial strain rate [1/s]; 0: from the inertial number
  /// Roux's reduced strain rate I = eps1_rate sqrt(m / (a sigma3)) (paper 5.2, ref. 57): m the mean
  /// element mass, a the diameter of a sphere of that mass (TriaxialResult::grain_diameter).
  double inertial_number = 1.7e-4;
  double final_strain = 0.20;        ///< stop at this eps1
  double sample_interval = 1e-3;     ///< record every this much eps1 ...
  double initial_sample_interval = 1e-4;  ///< ... and this much in the first 1% and during cycles
  std::vector<LoadCycle> cycles;     ///< in increasing at_strain
  /// Lateral walls' servo gains, per time step (WallBox::set_stress): the whole stiffness-estimated
  /// correction each step (the fastest a servo on the last force pass can be; stable, since the
  /// spheres follow a retreating wall, so the wall meets less stiffness than the estimate) and 0.2
  /// of it into the integral speed. Per step, they hold at every time step safety from 0.3 to 0.9.
  /// On 300-element 1R samples (RD 10 and 90 %) sheared at I = 1.7e-4 to 3e-3, the old 0.45 and
  /// 0.0225 on summed errors let sigma3 stray by 0.31-1.42 %; these hold it within 0.13-0.44 %
  /// (README, "sigma3 held").
  double servo_gain = 1.0;
  double servo_integral_gain = 0.2;
  long max_steps = 2'000'000'000;    ///< give up (std::runtime_error) beyond this many steps
  /// The shear's time step, Simulation::stable_time_step(time_step_safety), set at the start of the
  /// shear; 0 keeps the simulation's own (set_time_step). 1.5 times the engine's default 0.3: on 1,000
  /// 3R elements sheared to 20 % at I = 1.7e-4, q-eps1 at 0.45, 0.6 and 0.9 differs from 0.3 no more
  /// than a 1 % change of dt does (the chaos of a small sample after the peak); 1R, 2R (alpha 1) and
  /// 4R were stable to 0.9 (README, "The shear's time step").
  double time_step_safety = kShearTimeStepSafety;
  static constexpr double kShearTimeStepSafety = 0.45;
  /// Axial strains [-] at which to take a VTK snapshot (dem/vtk_snapshot.hpp), ascending, unique,
  /// each in [0, final_strain], at most kMaxSnapshots. 0 is the start of the shear. They do not
  /// change the results (nor job_spec_fingerprint).
  std::vector<double> snapshot_strains;
  static constexpr std::size_t kMaxSnapshots = 1000;
  static constexpr std::size_t kMaxCycles = 100;
  static constexpr double kMaxInertialNumber = 0.1;  ///< quasi-static at most
  static constexpr double kMaxFinalStrain = 0.9;
  static constexpr double kMaxStrainRate = 1e3;  ///< [1/s]
  /// Throws InputError naming the field ("triaxial.final_strain"), the value and the allowed range.
  void validate() const;
};

struct TriaxialSample {
  long step = 0;
  double time = 0.0;       ///< [s] since the start of the shear
  double eps1 = 0.0, eps3 = 0.0, eps_v = 0.0;
  double sigma1 = 0.0, sigma3 = 0.0, q = 0.0, p = 0.0;  ///< [Pa]
  double porosity = 0.0;
  double coordination = 0.0;
  double rotation = 0.0;    ///< mean absolute element rotation since the start of the shear [rad]
  /// mean rotation path since the start of the shear [rad]: each element's net rotation over every
  /// 1e-4 of eps1, summed (Simulation::mean_rotation_path), so that back-and-forth rotation counts
  double rotation_path = 0.0;
  double unbalanced = 0.0;  ///< unbalanced-force ratio
};

/// The columns analyse_triaxial reads (eps1, eps_v, sigma1, sigma3) of `samples`, in order.
TriaxialCurve curve_of(const std::vector<TriaxialSample>& samples);

struct TriaxialResult {
  std::vector<TriaxialSample> samples;
  double strain_rate = 0.0;       ///< used [1/s]
  double inertial_number = 0.0;   ///< achieved I = strain_rate sqrt(m / (a sigma3))
  double sigma3_max_deviation = 0.0;  ///< max over steps of |sigma3 - target| / target (mean lateral stress)
  /// a [m] used in I: the diameter of the sphere whose mass m = rho pi a^3 / 6 is the mean element mass.
  double grain_diameter = 0.0;
  long steps = 0;
  double time_step = 0.0;         ///< of the shear [s]
  MacroParameters macro;          ///< analyse_triaxial over the samples
};

/// A snapshot taken when eps1 first reached snapshot_strains[index]: the two .vtp texts of
/// dem/vtk_snapshot.hpp at that step.
struct TriaxialSnapshot {
  int index = 0;             ///< into TriaxialParams::snapshot_strains
  double eps1_target = 0.0;  ///< snapshot_strains[index] [-]
  double eps1 = 0.0;         ///< reached [-], >= eps1_target (by at most one step's strain)
  long step = 0;             ///< time steps since the start of the shear
  double time = 0.0;         ///< [s] since the start of the shear
  std::string particles_vtp;
  std::string walls_vtp;
};

using SampleFn = std::function<void(const TriaxialSample&)>;
/// Receives each snapshot as it is taken; may throw to stop the run.
using SnapshotFn = std::function<void(const TriaxialSnapshot&)>;
/// Progress of the shear every few hundred steps: the current state (not a recorded sample) and the
/// fraction of the final strain reached.
using ShearProgressFn = std::function<void(const TriaxialSample& now, double fraction)>;

/// Runs the shear on `sim` (which must have walls, and should already be compressed to sigma3).
/// `on_sample` (optional) receives every sample as it is recorded, for streaming; `on_progress`
/// (optional) the state every few hundred steps. Either may throw to stop the run.
/// sigma3 [Pa] is the lateral stress the servo holds (> 0; JobSpec::sigma3 in a job).
TriaxialResult run_triaxial(Simulation& sim, double sigma3, const TriaxialParams& params, const SampleFn& on_sample = {},
                            const ShearProgressFn& on_progress = {});
/// The same, resumable (dem/checkpoint.hpp): a safe point every 100 steps at the end of a loop
/// iteration (hook.safe_point receives the steps of the shear and the samples recorded so far). With
/// hook.resume, `sim` (empty, or holding the same templates) receives the saved simulation, the loop
/// goes on, on_sample receives only the samples after the checkpoint, and the result holds all of
/// them from the first.
///
/// `on_snapshot` (optional) receives a snapshot the first time eps1 reaches each of
/// params.snapshot_strains (checked after every step; strain 0 right after the first sample), read
/// from the state without changing it: the samples are bit-identical with and without snapshots.
/// On resume, the strains not above the largest eps1 known at the checkpoint (its current eps1
/// and its samples) count as taken; one reached only between samples just before an unload may
/// then be taken again on reloading (a consumer keyed on the index keeps the first).
TriaxialResult run_triaxial(Simulation& sim, double sigma3, const TriaxialParams& params, const SampleFn& on_sample,
                            const ShearProgressFn& on_progress, const Resumable& hook,
                            const SnapshotFn& on_snapshot = {});

}  // namespace dem
