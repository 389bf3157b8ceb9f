#pragma once
// Early stop of calibration candidates (issue 21 part 5): from the samples a candidate's triaxial job
// has streamed so far, whether its final macro parameter is already known to lie outside the step's
// tolerance, so that the driver can cancel the rest of the run (at paper size, hours).
//
// The rule must be conservative: it never stops a candidate that could still land within the
// tolerance, whatever the rest of its curve. Per step, against analyse_triaxial's definitions
// (dem/triaxial_analysis.hpp):
//  - (d) phi_peak is the largest smoothed stress ratio over the whole curve; the smoothed ratio at
//    sample k depends only on samples k - w/2 .. k + w/2 (w = smoothing_window), so once a prefix holds
//    them it is final, and the largest such value is a lower bound of the final phi_peak. The rule
//    fires at the first k whose value exceeds target + tolerance: that candidate's phi_peak can only
//    be higher. (No rule for a candidate still below: phi_peak may rise until the end.)
//  - (a) phi_c is the mean mobilised angle over the last 20 % of the strain range, which only the end
//    of the curve holds: no rule.
//  - (b), (c) nu0 and E0 are fitted over the samples up to the first where q reaches 10 % of its PEAK,
//    the peak of the whole curve. A curve whose q still rises (loose samples: up to the end) moves that
//    window on, by any amount a later peak asks, so no prefix decides them: no rule. (A definition of
//    the window by strain, or by sigma3, would decide them within the first percent; that would change
//    E0 and nu0 of every stored campaign, i.e. a planner revision, not this rule.)
//
// Deterministic: the verdict is the earliest prefix at which the rule fires, so it is the same for
// every longer prefix and for the complete curve, whenever the driver looks. The driver applies it to
// candidates whose jobs ended before it looked too, so the planner's history does not depend on when
// it polled.
#include <cstddef>
#include <optional>
#include <string>
#include <vector>

#include "dem/calibration.hpp"
#include "dem/triaxial_analysis.hpp"

namespace dem::calibration {

/// Why a candidate's run was stopped: its step's macro is at least `bound` on the final curve.
struct EarlyStop {
  Step step = Step::Friction;
  double bound = 0.0;      ///< lower bound of the step's macro (phi_peak [deg]); a mean over replicates
  double limit = 0.0;      ///< target + tolerance it exceeds (same units)
  double eps1 = 0.0;       ///< axial strain at the last sample the verdict needed [-] (replicates: the largest)
  std::size_t samples = 0; ///< samples from the first that it needed (replicates: the most)
  int replicates = 1;      ///< over how many replicates `bound` is the mean
};

/// "phi_peak >= 38.21 deg by eps1 = 3.1 %: above target + tolerance 36.5 deg" (the mean of R replicates'
/// bounds named as such).
std::string describe(const EarlyStop& stop);

/// Whether `step` has a rule at all (the driver reads no samples for the others).
bool can_stop_early(Step step);

/// The rule (file comment) on a prefix `partial` of a candidate's curve (any length, even empty):
/// nullopt while the candidate could still land within the tolerance, or for a step without a rule.
/// Throws std::invalid_argument when the curve's columns differ in length.
std::optional<EarlyStop> early_stop(Step step, const Targets& targets, const Settings& settings,
                                    const TriaxialCurve& partial, const AnalysisOptions& options = {});

/// One replicate of a candidate as the driver sees it: the rule's verdict on its samples so far, and
/// whether its job ended without success (failed or cancelled: no macro, not in the mean).
struct ReplicateProgress {
  std::optional<EarlyStop> verdict;
  bool ended_without_result = false;
};

/// The candidate's early stop: every replicate fired or ended without a result, and at least one
/// fired; the bound is the mean of theirs (a lower bound of the mean the planner would take). nullopt
/// while any replicate runs (or ran) without firing: its value could pull the mean back.
std::optional<EarlyStop> candidate_early_stop(const std::vector<ReplicateProgress>& replicates);

}  // namespace dem::calibration
