#pragma once
// The paper's four-step micro-macro calibration (section 4.4, Fig. 18) as a pure planner.
//
// Steps, each a 1-D search of one micro parameter against one macro target of the experiment:
//   (a) ang -> phi_c (switching 2R -> 3R when 2R cannot reach phi_c), (b) alpha -> nu0,
//   (c) E_c -> E0, (d) phi_mu -> phi_peak.
// Each step starts from the best values of the steps before it; the parameters of later steps stay
// at their starting values (the paper's Table 1: phi_c depends on ang and the model, nu0 on alpha,
// E0 on E_c, phi_peak on all).
//
// The planner keeps no state of its own: plan() replays the history of evaluated candidates (in the
// order they were proposed) and returns the next round of candidates, or the calibrated result. So
// whoever drives it (the server, durably; a test, in-process) stores only the history, and a driver
// restarted with the same history makes the same decisions.
//
// One step's search, in a coordinate u (ang, alpha, phi_mu themselves; ln E_c), over a range [L, H],
// with each macro assumed monotone in its parameter (phi_c, E0, phi_peak rise with ang, E_c, phi_mu;
// nu0 falls with alpha) and e(u) = direction * (macro - target):
//  - first round: the starting value u0 and, for more parallel candidates, u0 + h, u0 - h, u0 + 2h, ...
//    (clipped into the range) with h = 0.2 in ang, 0.1 in alpha, ln 1.5 in ln E_c, 4 deg in phi_mu;
//  - then, if two neighbouring points (sorted by u) bracket the target (e changes sign), the next
//    round is the secant root between them plus evenly spaced points inside the bracket; otherwise
//    the round walks toward the target: the secant extrapolation (or, before two points, the prior
//    slope: d ln E0 / d ln E_c = 1; else a step h) and, for more candidates, 2x, 3x as far, clipped
//    at the range end (an end evaluated and still short of the target: out of range);
//  - steps (b)-(d) start from the previous step's best candidate (already evaluated: no new job);
//  - the step ends when a point is within the tolerance (converged), the bracket is narrower than the
//    resolution (resolution: the best point), the target lies beyond a range end that was evaluated
//    (out of range; for step (a) on 2R: switch to 3R and search again), or no new point can be
//    proposed. The step's result is the point with the smallest |macro - target|.
//  - The budget bounds the number of candidates (triaxial jobs) of the whole campaign; when it is
//    spent the campaign ends with the best values found so far.
// A candidate that failed (its job failed) is a point without a value: never proposed again, and
// replaced in the next round: before any candidate of the step succeeded, by the first round's
// sequence continued (u0 + 2h, u0 - 2h, ...); after, by the point halfway back toward the nearest
// evaluated one (halved again while that failed too). A step fails only when its whole sequence
// over the range failed (or the budget ends first).
#include <optional>
#include <string>
#include <vector>

#include "dem/job.hpp"
#include "dem/triaxial_analysis.hpp"

namespace dem::calibration {

enum class Step { Angularity = 0, StiffnessRatio = 1, ContactModulus = 2, Friction = 3 };
constexpr int kStepCount = 4;
/// "ang -> phi_c", "alpha -> nu0", "E_c -> E0", "phi_mu -> phi_peak"
const char* step_label(Step step);

/// The micro parameters a campaign calibrates (SI: E_c in Pa, phi_mu in degrees).
struct Parameters {
  int spheres_per_element = 2;  ///< 2 (2R) or 3 (3R)
  double angularity = 1.0;      ///< ang
  double stiffness_ratio = 0.1; ///< alpha
  double contact_modulus = 800e6;  ///< E_c [Pa]
  double friction_deg = 25.0;   ///< phi_mu [deg]
  bool operator==(const Parameters&) const = default;
};

/// The experiment's macro parameters the steps aim at.
struct Targets {
  double phi_c_deg = 0.0;
  double nu0 = 0.0;
  double E0 = 0.0;  ///< [Pa]
  double phi_peak_deg = 0.0;
};

/// A search range; min == max fixes the parameter at that value and skips its step (status "fixed"),
/// e.g. an angularity known from grain-shape measurements.
struct Range {
  double min = 0.0;
  double max = 0.0;
};

struct Settings {
  int candidates_per_round = 2;  ///< evaluated in parallel, 1..16
  int budget = 24;               ///< candidates (triaxial jobs) in the whole campaign, 1..1000
  double tolerance_phi_c_deg = 0.5;
  double tolerance_nu0 = 0.02;
  double tolerance_E0 = 0.05;       ///< relative: |E0 / E0_target - 1|
  double tolerance_phi_peak_deg = 0.5;
  Range angularity{0.0, 1.4};
  Range stiffness_ratio{0.02, 1.0};
  Range contact_modulus{1e6, 1e11};  ///< [Pa], searched in ln E_c
  Range friction_deg{15.0, 45.0};    ///< the paper: phi_mu > 15 deg
  bool switch_to_3r = true;          ///< step (a): 3R when 2R cannot reach phi_c
  static constexpr int kMaxCandidatesPerRound = 16, kMaxBudget = 1000;
  static constexpr double kMaxToleranceDeg = 10.0, kMaxToleranceNu0 = 0.5, kMaxToleranceE0 = 1.0;
  /// What each search range may span.
  static constexpr Range kAngularityLimits{0.0, 10.0}, kStiffnessRatioLimits{1e-6, 10.0},
      kContactModulusLimits{1e3, 1e13}, kFrictionLimits{0.0, 89.0};
  /// Throws InputError naming the field as the wire does ("settings.budget", "settings.angularity.min"),
  /// the value and the allowed range.
  void validate() const;
};

/// One evaluated candidate, as recorded by the driver.
struct Evaluation {
  Step step = Step::Angularity;
  Parameters params;
  bool ok = false;              ///< false: the job failed (no macro)
  MacroParameters macro;
};

enum class StepStatus { Running, Converged, Resolution, OutOfRange, Exhausted, Budget, Fixed };
/// "running", "converged", "resolution", "out of range", "no new candidate", "budget spent", "fixed"
const char* step_status_name(StepStatus status);

struct StepOutcome {
  Step step = Step::Angularity;
  StepStatus status = StepStatus::Running;
  Parameters best;             ///< the parameters after this step
  int best_index = -1;         ///< index in the history of the best candidate, -1: none evaluated
  double target = 0.0;         ///< the experiment's value (phi_c [deg], nu0, E0 [Pa], phi_peak [deg])
  double reached = 0.0;        ///< the best candidate's value
  std::string note;            ///< e.g. "2R cannot reach phi_c = 35 deg at ang = 1.4: switched to 3R"
};

struct Plan {
  bool done = false;
  std::vector<Parameters> candidates;  ///< the next round (not done)
  Step step = Step::Angularity;        ///< the running step (done: the last one)
  Parameters best;                     ///< current best (done: the calibrated parameters)
  int best_index = -1;                 ///< history index of the candidate with `best`, -1: none yet
  std::vector<StepOutcome> steps;      ///< the steps finished or running, in order
  int evaluated = 0;                   ///< history size
  /// >= 0: the candidates must use the porosity bounds of this history entry's job instead of
  /// finding their own (step (c): E_c does not change n_min, n_max; paper Table 1).
  int bounds_from = -1;
  bool failed = false;                 ///< done without a result: every candidate of a step failed
  std::string message;                 ///< done: why (e.g. "calibrated in 14 jobs", "budget of 24 jobs spent")
};

/// The next round or the result (see the file comment). `start` holds the starting values and the
/// starting model (2 or 3 spheres). Throws std::invalid_argument for bad settings, targets or start,
/// or a history that this planner did not propose.
Plan plan(const Settings& settings, const Targets& targets, const Parameters& start,
          const std::vector<Evaluation>& history);

/// The targets of a campaign from the experiment's macro parameters.
Targets targets_from(const MacroParameters& experiment);

/// The triaxial job of a candidate: `base` (the campaign's sample, REFD, isotropic and triaxial
/// settings at the experiment's RD and sigma3) with the candidate's model, ang, alpha, E_c and phi_mu.
JobSpec candidate_spec(const JobSpec& base, const Parameters& params);

/// The parameters `spec` was set up with (inverse of candidate_spec on its five fields).
Parameters parameters_of(const JobSpec& spec);

}  // namespace dem::calibration
