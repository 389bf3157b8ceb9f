#pragma once
// The paper's four-step micro-macro calibration (section 4.4, Fig. 18) as a pure planner.
//
// Steps, each a 1-D search of one micro parameter against one macro target of the experiment:
//   (a) ang -> phi_c (switching 2R -> 3R when 2R cannot reach phi_c), (b) alpha -> nu0,
//   (c) E_c -> E0, (d) phi_mu -> phi_peak; then the closing check on psi (below), which may switch the
//   element model and run the four steps again.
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
//
// Replicates (issue 21, uncertainty): each candidate may be run on R replicate samples
// (Settings::replicates; the same parameters, seeds seed, seed + 1, ..., seed + R - 1: replicate r of
// every candidate has the same seed, so candidates still share common random numbers). A candidate's
// macro parameters are the mean over its replicates that succeeded, with their sample standard
// deviation (summarize()); the search above runs on the means. A candidate whose replicates all
// failed is a failed candidate. Every replicate is a job: the budget counts R jobs per candidate.
//
// Each step's result carries an interval for its parameter (StepOutcome::interval): a 95 %
// two-sided interval by the delta method for the parameter u* at which the mean macro meets the
// target, from
//  - the local slope b of the macro against u: least squares over the step's candidates within 2h of
//    the best one in u (h the first round's spacing; at least its nearest evaluated neighbour, two
//    points: their secant), each mean weighted by its replicate count, and se(b) = s / sqrt(Sxx);
//  - the replicate spread: the pooled sample variance s^2 of the step's candidates that have two or
//    more replicates (one noise level for the step, with sum(n_i - 1) degrees of freedom);
//  - the estimate u^ = ubar + (target - ybar) / b, the root of that fitted line (ubar, ybar its
//    weighted means), and its standard error by the delta method for inverse regression:
//      se(u^)^2 = s^2 / b^2 * (1 / m + 1 / N + (u^ - ubar)^2 / Sxx),
//    N the replicates of the points fitted and Sxx = sum n_i (u_i - ubar)^2; the half-width is
//    t(0.975, dof) * se(u^) (Student t: s is estimated). 1 / m is the experiment's own noise
//    (revision 3, m = 1): the experiment is one sample of the material, whose macro parameters
//    scatter from sample to sample as a replicate's do, so the target is as uncertain as one
//    replicate (the classical calibration interval's term for the m observations of the unknown;
//    revisions before 3 left it out, as if the target were exact, and at 2,000 elements such
//    intervals missed the truth of a synthetic experiment: README, "Calibration figures"). With
//    several experiments the combined target, a mean of K samples, has the variance s^2 / K, the
//    same 1 / m at the spread s / sqrt(K) used below. 1 / (1/m + 1/N + ...) is the number of
//    replicates the interval is worth at u^ (StepInterval::effective_replicates): se(u^) = s / |b| /
//    sqrt(it), the standard error of a mean of that many replicates over the slope.
//    Known limit, measured (tests CalibrationReplicates.IntervalCovers...): a step stops at the first
//    candidate whose mean lands within the tolerance, which favours candidates whose noise helped;
//    with a tolerance above the noise of a mean the interval covers less often than 95 % (about 91 %
//    for tolerance 0.5 deg against a mean's noise of 0.2 deg; 94 % at 0.1 deg).
// The closing check (paper 4.4, last paragraph; issue 21 part 2): once step (d) has ended, the best
// candidate's dilatancy angle psi (its replicates' mean, MacroParameters::psi_deg as analyse_triaxial
// computes it) is compared with the experiment's (Targets::psi_deg). Outside Settings::tolerance_psi_deg,
// and with model switches allowed (switch_to_3r), the campaign takes the next element model (2R -> 3R
// -> 4R) and calibrates all four parameters again, starting from the best parameters so far (ang
// clamped into the new model's range), in either direction of the mismatch: in the paper's own case
// (section 5.2) 2R dilated much more than the sand and 3R, recalibrated, less. The switch is the note
// of the step (d) outcome that triggered it; the steps of the new model follow in Plan::steps. At 4R
// (or with no switch allowed, or when the next model's ang range is empty) the campaign ends with
// the mismatch stated in the note and the message, not as a failure; its result is then the model
// whose calibration came nearest the experiment's psi (the first of equals: fewer spheres). When the
// budget ends (or a step's candidates all fail) during a later model, the result is the best
// calibration of the models before it.
// The crossing limit: 3R and 4R elements can be crossed by the sample's smallest sphere above
// ang = (sqrt(3)/2)(1 + 1.005 / (R_max/R_min)), 2R above 1 + 1.005 / (R_max/R_min)
// (max_uncrossable_angularity, element_template.hpp). With Settings::rmax_over_rmin given, every
// model's ang range is clamped a relative 1e-4 below its limit (angularity_range), so that no candidate
// is a crossable template, after the step (a) switch as after the closing check's.
// The second pass (issue 21 part 3, revision 2): phi_c depends on phi_mu too (weakly, Table 1; in
// DEM at 6-10 % strain the coupling is seen), so step (d) can move phi_c off the target step (a) met.
// After step (d) of a pass, the best candidate's phi_c (its replicates' mean) is compared with the
// target; outside Settings::tolerance_phi_c_deg the four steps run again from the best parameters
// (pass 2, 3, ...; the step (d) note says why), until
//  - phi_c is within the tolerance after step (d), or
//  - the pass stopped moving: no parameter changed by its step's resolution or more over the pass
//    (ang 0.01, alpha 0.005, ln E_c 0.01, phi_mu 0.1 deg) and the model did not change: the searches
//    have settled where the tolerance cannot be met (noise, a range end), and a pass from the same
//    values would find the same, or
//  - Settings::max_passes passes of this model have run (default 4: each pass multiplies phi_c's miss
//    by the coupling's loop gain, (dphi_c/dphi_mu)(dphi_peak/dang) / ((dphi_c/dang)(dphi_peak/dphi_mu)),
//    well below 1 by Table 1; 4 passes bring a 3 deg miss within 0.5 deg for a gain up to 0.55, and a
//    campaign that has not settled by then is chasing sample noise), or
//  - ang is fixed by its range (nothing can move phi_c back), or step (a) ended out of range and
//    phi_c still lies beyond that end (its next search would end there at once), or the budget ends;
// then the closing check on psi as above (its model switch starts that model's pass 1).
// What a later pass reuses: each step's first point is the previous step's best (pass k's step (a)
// the best of pass k - 1's step (d): no new job); a candidate whose parameters are identical to one
// already in the history (any step, any pass) is not run again, its result (or failure) joins the
// search; and each step's walk from that one point uses the slope its own search measured in the
// model's latest pass that measured one (the secant of its best and nearest neighbour; none after a
// model switch) instead of a blind step h or the prior. The previous pass's candidates of a step are
// not points of the new search: they were run at other values of the later steps' parameters, which
// is the coupling the pass corrects.
// When the budget ends (or a step's candidates all fail) during pass 2 or later, the result is the
// calibration of the model's last completed pass (the last state in which every step had run, in
// order, from the ones before), as for a model switch: with a psi target, the completed calibration
// nearest the experiment's psi among the models' (each model's last completed pass).
// Settings::revision 0 is the planner before the closing check and the limit (campaigns stored before
// them replay as they ran); 1 has both, one pass per model; 2 adds the second pass; 3 counts the
// experiment's own sample noise in every interval (the 1/m term below), and changes nothing else: the
// same candidates, the same values, wider intervals; 4 gives a later pass's step that ends on one
// candidate an interval from the earlier pass's line (below), and again changes no candidate;
// 5 pools each interval's replicate spread over the whole model's candidates and couples a completed
// pass's intervals (below); kRevision (6) adds the slope probe (below), the first revision since 2
// that changes candidates.
// Early stop (issue 21 part 5; dem/early_stop.hpp has the rule): the driver may stop a step (d)
// candidate whose streamed curve already puts phi_peak above target + tolerance and record only that
// bound (Evaluation::early_stop_bound). The planner takes such a candidate as a point whose e is known
// only by its sign: never the step's best while a point with a value exists (the next steps and the
// closing check need a full curve), not fitted for the interval, a bracket with a stopped end split
// evenly into k + 1 parts instead of by the secant, and no secant or prior slope from a stopped edge
// (the blind step h). When every point of the step was stopped, the best is the smallest bound and psi
// is not checked. A setting (Settings::early_stop), not a revision: a history without early-stopped
// candidates plans exactly as before, and one with them is refused when the setting is off.
//
// Several experiments at once (issue 21 part 6): plan() may take K experiments (e.g. two sigma3 at one
// RD), each with its own targets (Targets, in the campaign's order). Every candidate is run at each
// experiment's RD, sigma3 and final strain, every replicate too: K x R jobs per candidate, and the
// budget counts them. A history entry holds each experiment's result (Evaluation: the first in its
// own fields, the others in Evaluation::other_experiments). How a step combines them:
//  - each experiment k gives its own error e_k = direction * (measure_k - target_k), with the step's
//    measure as above (ln E0 for E_c: E0 rises with sigma3, and each experiment's own E0 target absorbs
//    that; a relative tolerance is the same band in ln E0 at every sigma3);
//  - the search runs on their mean, e = (1/K) sum e_k, i.e. on the combined measure mean_k measure_k
//    against the combined target mean_k target_k (for E0: geometric means). The mean is the
//    least-squares compromise: with a common slope (one parameter shifts every e_k alike, the
//    differences e_k - e_j stay fixed) the zero of the mean error minimises sum e_k^2; and a mean of
//    increasing errors is increasing, so the bracket/secant search above applies unchanged;
//  - a candidate meets the step ("converged") only when every |measure_k - target_k| is within the
//    tolerance (met on all of them); the step's best is a candidate that meets all (the smallest |e|
//    among those), else the one with the smallest |e| (the compromise). When the bracket narrows
//    below the resolution (or the search runs out) without a candidate meeting all, the step ends there
//    at the compromise, and its note names each experiment's value, target and residual;
//  - a candidate is failed when at any experiment every replicate failed (no value there, so no
//    combined error);
//  - the interval: of the combined measure. The pooled replicate variance s^2 over every
//    (candidate, experiment) with two or more replicates (sum (n - 1) degrees of freedom); the
//    combined measure of a candidate, a mean over K experiments' means of n replicates, has the
//    variance s^2 / (K n): it enters the method above as a mean of n replicates (n: the fewest that
//    succeeded at any experiment) with spread s / sqrt(K); the slope is that of the mean error;
//  - early stop (step (d)): a candidate is stopped only when at every experiment its bound (the mean
//    of its replicates' bounds there) exceeds that experiment's target + tolerance. Then each e_k >
//    tolerance: it cannot meet all, and its combined e is known to be positive, the sign the search
//    needs. A rule on the combined bound alone (mean of bound_k - target_k above the tolerance) would
//    be valid too and stop more, but it would stop a candidate still inside the tolerance at one
//    experiment on the strength of another, and a bound says nothing of that experiment's value:
//    the per-experiment residuals the notes report would then be unknown where they matter;
//  - the closing check: psi of the calibrated candidate at every experiment against that experiment's
//    psi; within the tolerance only when every |psi_k - psi_target_k| is (met on all, as the steps);
//    the model nearest the experiments (the result when the last model misses) is the one with the
//    smallest largest miss;
//  - the second pass's trigger asks step (a)'s question again, as step (a) answered it: when step (a)
//    converged (a candidate met phi_c at every experiment), the calibrated candidate's phi_c must
//    still be within the tolerance at every experiment, else the four steps run again (step (d)'s
//    phi_mu moved phi_c off at one experiment: the coupling the pass corrects); when step (a) ended
//    at a compromise (no candidate met every experiment: the experiments disagree on phi_c by more
//    than the tolerance allows), met-on-all is out of reach for any pass, and the test is on the
//    combined error, |mean_k (phi_c_k - phi_c_target_k)| within the tolerance, the quantity step
//    (a)'s search zeroed; a pass that cannot be met at every experiment is not chased (a pass per
//    test would only spend K x R jobs per candidate on the same compromise). "phi_c still beyond the
//    ang range" compares the combined error's sign with step (a)'s combined reach, as step (a)'s
//    out-of-range decision did. One experiment: both tests are |phi_c - target| <= tolerance, as before;
//  - the second pass's reuse: a candidate identical to an earlier one reuses its results at every
//    experiment (they were run at each); one stopped early joins without a value (its bound was on
//    phi_peak in the round it was stopped in), as in one experiment;
//  - step (c)'s porosity bounds: bounds_from names step (b)'s best candidate, and the driver takes
//    for experiment k and replicate r the bounds of that candidate's job at the same experiment and
//    replicate (bounds do not depend on sigma3, but the prepared sample's RD may differ).
// A single experiment is the case K = 1, computed with the same operations: its history plans bit
// for bit as before (test CalibrationExperiments.OneExperimentPlansAsBefore).
//
// A later pass's step (revision 4): it starts from the previous step's best and often ends there at
// once (that candidate already meets the tolerance), with one point and so no slope of its own, or
// after a second point so near the first that the slope is not resolved (the two differ by less than
// the noise). Its interval then takes the line of the same step in the model's latest earlier pass
// that fitted one: that line's slope b' and Sxx', through this step's best point (u_b, its mean y_b of
// n_b replicates), with the spread pooled over both steps' replicates (each history entry counted once):
//   u^ = u_b + (target - y_b) / b',  se(u^)^2 = s^2 / b'^2 * (1 / m + 1 / n_b + (u^ - u_b)^2 / Sxx'),
// the delta method with Var(y_b) = s^2 / n_b, Var(target) = s^2 / m and Var(b') = s^2 / Sxx'. The
// earlier slope was measured at the earlier pass's values of the other parameters; the coupling the
// pass corrects moves the macro's level (the target's root) much more than its slope in the step's own
// parameter (Table 1), and the interval names the pass its slope came from. A model switch starts with
// no earlier line, as with the walk's slopes. Revisions before 4 give such a step no interval.
// The spread (revision 5): the pooled replicate variance s^2 of the step's measure over every
// candidate of the running element model in the campaign's history (every step and pass, each
// history entry once, early-stopped ones left out), not only over the step's own candidates. The
// sample-to-sample scatter of a macro parameter is a property of the material and the sample size,
// which every candidate of the model shares (each replicate pair measures phi_c, nu0, E0 and phi_peak
// at once), so the step's measure has that many more degrees of freedom: with R = 2 a step of three
// candidates has 3 dof (t = 3.18) alone and a campaign of 15 candidates 15 (t = 2.13), and the
// interval is narrower by that ratio where the noise is the same. Another model's candidates are not
// pooled (its elements scatter differently). The slope stays the step's own (or its earlier pass's);
// the pooled spread also decides whether that slope is resolved. An earlier step's interval therefore
// sharpens as later steps add replicates. Revisions before 5 pool over the step's own candidates
// (and, revision 4, the earlier pass's line's). Like revisions 3 and 4 it changes no candidate.
// Coupled intervals (revision 5): each step's interval above is conditional, taking the other
// parameters as exact, but they are coupled (phi_peak rises with ang as phi_c does, E0 with alpha,
// phi_c a little with phi_mu), so one parameter's error moves the others' roots. Once a pass has run
// its four steps, their intervals are replaced by the joint delta method's for the four equations
// measure_k(u) = target_k at once, around the calibrated candidate F (step (d)'s best, whose
// replicates measured all four):
//   J_kj = d measure_k / d u_j, column j the slope pooled over step j's lines (groups of the model's
//        candidates that differ only in u_j, each with its own level: they ran at other values of the
//        other parameters), each mean weighted by its replicates;
//   u^ = u_F + J^-1 (T - y_F),  Cov(u^) = J^-1 Sigma J^-T,  Sigma = S (1/m + 1/n_F) + diag(S_kk du_k^2 / Sxx_k),
// S the within-candidate covariance of the four measures pooled over the model's candidates (the
// correlation of phi_c and phi_peak within one sample counts), du = J^-1 (T - y_F), the diagonal term
// each slope's own uncertainty; the half-width is t(0.975, dof) sqrt(Cov_kk). A step joins the system
// when its slope is resolved (sign and |b| > t se(b)); one without (its first candidate already
// within the tolerance) keeps its conditional outcome (no interval) and its uncertainty reaches no
// other interval: the method names the steps joined. Measured: test
// CalibrationReplicates.RevisionFiveIntervalsCarryTheCouplingBetweenTheSteps.
// The slope probe (revision 6): with replicates (R >= 2), a step whose first candidate already meets
// its tolerance would end with one point and no slope, hence no interval of its own and no place in
// the coupled system (above), and its parameter's uncertainty would reach no other interval (alpha's
// step often so: nu0's tolerance 0.02 is several times a mean's noise). Such a step gets one more
// candidate, h (the first round's spacing) from its best toward the target's side, unless the
// model's lines already resolve its slope (a later pass's step: the earlier pass's line) or the
// budget has no candidate left; then it ends as before, on the best of its points. Whether the slope
// is known is judged on the history before the step's decision (what the live planner knew), so a
// replay proposes the same probes. It costs R jobs per such step and model.
// No interval when there is no spread (every candidate had one replicate: "no interval (1
// replicate)"), no slope (one evaluated candidate in the step), or the slope is not resolved: |b| <=
// t * se(b) (the Fieller condition under which the ratio's interval is unbounded). For E_c the
// coordinate is ln E_c and the measure ln E0: the interval is [e^lo, e^hi] Pa.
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
  int spheres_per_element = 2;  ///< 2 (2R), 3 (3R) or 4 (4R)
  double angularity = 1.0;      ///< ang
  double stiffness_ratio = 0.1; ///< alpha
  double contact_modulus = 800e6;  ///< E_c [Pa]
  double friction_deg = 25.0;   ///< phi_mu [deg]
  bool operator==(const Parameters&) const = default;
};

/// The experiment's macro parameters the steps aim at.
struct Targets {
  std::string name;  ///< the experiment's name, for notes ("" : "experiment k")
  double phi_c_deg = 0.0;
  double nu0 = 0.0;
  double E0 = 0.0;  ///< [Pa]
  double phi_peak_deg = 0.0;
  /// The closing check's target [deg]; none: no check (the campaign ends after step (d)).
  std::optional<double> psi_deg;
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
  /// Model switches: step (a) 3R when 2R cannot reach phi_c; the closing check 2R -> 3R -> 4R when psi
  /// misses the experiment's (revision >= 1). false: the starting model throughout (--no-model-switch).
  bool switch_to_3r = true;
  /// The closing check's tolerance on psi [deg], (0, kMaxToleranceDeg]. 2 deg: psi is the largest
  /// dilation rate over a 1 % strain window, so it scatters between samples far more than phi_peak
  /// (e.g. 15.2 deg at 300 elements, 17.8 at 1,000, same case, README validation); a tighter check would
  /// switch models on noise. The paper's mismatch (2R "much greater" dilatancy, section 5.2) is larger.
  double tolerance_psi_deg = 2.0;
  /// The sample's R_max/R_min, for the models' crossing limits on ang (angularity_range); 0: no limit.
  double rmax_over_rmin = 0.0;
  /// Passes of the four steps per model (the second pass, file comment), 1..kMaxPasses; 1: one pass,
  /// as revision 1. Revisions before 2 run one pass whatever this says.
  int max_passes = 4;
  /// The planner's behaviour (file comment): 0 as before the closing check and the crossing limit
  /// (campaigns stored without it replay unchanged); 1 with both; 2 with the second pass; kRevision
  /// 3 with the experiment's own noise in the intervals; 4 also gives a later pass's step with one
  /// candidate the interval of its earlier pass's line; 5 pools the replicate spread over every
  /// candidate of the running model and couples a completed pass's intervals; kRevision (6) gives a
  /// step that would end on one candidate without a known slope one more (file comment).
  int revision = kRevision;
  /// Replicate samples per candidate (seeds seed .. seed + R - 1), 1..kMaxReplicates. 1: one job per
  /// candidate, no spread and no interval (the behaviour before replicates).
  int replicates = 1;
  /// Early stop (dem/early_stop.hpp): the driver cancels a candidate whose streamed curve already lies
  /// outside the step's tolerance and records it with its bound (Evaluation::early_stop_bound). A
  /// setting, not a revision: the planner only reads what the history holds, and a campaign stored
  /// before it (off) never has an early-stopped candidate. On for new campaigns.
  bool early_stop = true;
  static constexpr int kRevision = 6;
  static constexpr int kMaxCandidatesPerRound = 16, kMaxBudget = 1000, kMaxReplicates = 10, kMaxPasses = 10;
  static constexpr int kLastModel = 4;  ///< the closing check's last model (4R)
  static constexpr double kMaxToleranceDeg = 10.0, kMaxToleranceNu0 = 0.5, kMaxToleranceE0 = 1.0;
  /// What each search range may span.
  static constexpr Range kAngularityLimits{0.0, 10.0}, kStiffnessRatioLimits{1e-6, 10.0},
      kContactModulusLimits{1e3, 1e13}, kFrictionLimits{0.0, 89.0};
  /// Throws InputError naming the field as the wire does ("settings.budget", "settings.angularity.min"),
  /// the value and the allowed range.
  void validate() const;
};

/// The ang range `model` may use: the settings' range, its top clamped a relative 1e-4 below the
/// model's crossing limit (max_uncrossable_angularity) when the revision has the limit and
/// rmax_over_rmin is given. nullopt: the whole range lies above the limit (the model cannot be used).
std::optional<Range> angularity_range(const Settings& settings, int model);

/// A candidate's result at one experiment, as recorded by the driver.
struct ExperimentResult {
  bool ok = false;              ///< false: the job failed (every replicate: no macro)
  MacroParameters macro;        ///< one replicate: its macro parameters (used when `replicates` is empty)
  /// The macro parameters of each replicate that succeeded, in replicate order; when not empty the
  /// candidate's macro is their mean (summarize) and `macro` is not used.
  std::vector<MacroParameters> replicates;
  /// Set: the candidate was stopped early (dem/early_stop.hpp; step (d) only) and its step's macro,
  /// the mean over its replicates, is only known to be at least this (phi_peak [deg]); ok, macro and
  /// replicates are not used (whether a replicate ended before the stop depends on timing).
  std::optional<double> early_stop_bound;
};

/// One evaluated candidate, as recorded by the driver: its result at the campaign's first experiment
/// (the only one of a single-experiment campaign) and, with K > 1 experiments, at the others.
struct Evaluation : ExperimentResult {
  Step step = Step::Angularity;
  Parameters params;
  /// Experiments 2..K, in the campaign's order (file comment); empty for a single experiment.
  std::vector<ExperimentResult> other_experiments;
};
/// The result of `evaluation` at experiment k (0: its own fields).
const ExperimentResult& at_experiment(const Evaluation& evaluation, std::size_t k);

/// A candidate's replicates: how many succeeded, their mean and their sample standard deviation
/// (n - 1 in the denominator; 0 with fewer than two).
struct ReplicateSummary {
  int n = 0;
  MacroParameters mean;
  MacroParameters sd;
};
/// Mean and spread of `macros`, summed in order (deterministic). Empty: n = 0, zeros.
ReplicateSummary summarize(const std::vector<MacroParameters>& macros);
/// The candidate's summary at one experiment: summarize(replicates), or `macro` as one replicate;
/// n = 0 when !ok or early-stopped (no value).
ReplicateSummary summary_of(const ExperimentResult& result);

/// A step's interval for its parameter (file comment). Values in the parameter's units: ang, alpha,
/// E_c [Pa], phi_mu [deg].
struct StepInterval {
  bool available = false;
  double estimate = 0.0;     ///< u^: where the mean macro meets the target
  double low = 0.0, high = 0.0;
  double half_width = 0.0;   ///< in the search coordinate (ln E_c for E_c: a relative half-width)
  double confidence = 0.95;
  int replicates = 0;        ///< of the best candidate
  int dof = 0;               ///< degrees of freedom of the pooled spread
  double spread = 0.0;       ///< pooled replicate standard deviation of the measure (ln E0 for E0)
  double slope = 0.0;        ///< d measure / d u
  double effective_replicates = 0.0;  ///< the line's worth at the estimate: se(u^) = spread / |slope| / sqrt(this)
  std::string method;        ///< how it was computed, or why there is none ("no interval (1 replicate)")
};

/// Two-sided 95 % quantile of Student's t with `dof` degrees of freedom (>= 1): t(0.975, dof).
double student_t_975(int dof);

enum class StepStatus { Running, Converged, Resolution, OutOfRange, Exhausted, Budget, Fixed };
/// "running", "converged", "resolution", "out of range", "no new candidate", "budget spent", "fixed"
const char* step_status_name(StepStatus status);

/// A step's best candidate at one experiment (StepOutcome::experiments).
struct ExperimentReach {
  double target = 0.0;         ///< this experiment's value (units as StepOutcome::target)
  double reached = 0.0;        ///< the best candidate's mean over its replicates here
  double reached_sd = 0.0;
  int reached_replicates = 0;
};

struct StepOutcome {
  Step step = Step::Angularity;
  int pass = 1;                ///< the pass of the four steps it belongs to (1, 2, ...; per model)
  StepStatus status = StepStatus::Running;
  Parameters best;             ///< the parameters after this step
  int best_index = -1;         ///< index in the history of the best candidate, -1: none evaluated
  /// The experiment's value (phi_c [deg], nu0, E0 [Pa], phi_peak [deg]); K > 1: the combined target
  /// (the mean; E0: the geometric mean), and `reached` the combined measure likewise.
  double target = 0.0;
  double reached = 0.0;        ///< the best candidate's value (the mean over its replicates)
  double reached_sd = 0.0;     ///< their sample standard deviation (0: one replicate; K > 1: pooled)
  int reached_replicates = 0;  ///< how many replicates of the best candidate succeeded (K > 1: fewest)
  /// K > 1: per experiment, in the campaign's order; empty for a single experiment.
  std::vector<ExperimentReach> experiments;
  StepInterval interval;       ///< the parameter's interval (file comment)
  std::string note;            ///< e.g. "2R cannot reach phi_c = 35 deg at ang = 1.4: switched to 3R"
};

struct Plan {
  bool done = false;
  std::vector<Parameters> candidates;  ///< the next round (not done)
  Step step = Step::Angularity;        ///< the running step (done: the last one)
  Parameters best;                     ///< current best (done: the calibrated parameters)
  int best_index = -1;                 ///< history index of the candidate with `best`, -1: none yet
  std::vector<StepOutcome> steps;      ///< the steps finished or running, in order
  int evaluated = 0;                   ///< history size (candidates)
  int runs = 0;                        ///< jobs they took: evaluated * settings.replicates * experiments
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
/// Several experiments at once (file comment), 1..kMaxExperiments of them, in the campaign's order;
/// every history entry holds a result for each.
Plan plan(const Settings& settings, const std::vector<Targets>& experiments, const Parameters& start,
          const std::vector<Evaluation>& history);
constexpr int kMaxExperiments = 8;

/// The targets of a campaign from the experiment's macro parameters.
Targets targets_from(const MacroParameters& experiment);

/// The triaxial job of a candidate: `base` (the campaign's sample, REFD, isotropic and triaxial
/// settings at the experiment's RD and sigma3) with the candidate's model, ang, alpha, E_c and phi_mu;
/// replicate r (0 .. Settings::replicates - 1) has the seed base.sample.seed + r.
JobSpec candidate_spec(const JobSpec& base, const Parameters& params, int replicate = 0);

/// The parameters `spec` was set up with (inverse of candidate_spec on its five fields).
Parameters parameters_of(const JobSpec& spec);

}  // namespace dem::calibration
