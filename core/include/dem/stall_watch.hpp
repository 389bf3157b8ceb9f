#pragma once
// A protocol stage that waits for a state (REFD's stable states, the sample at its target, the
// isotropic compression to sigma_3) ends when that state is reached; a stage that has stopped
// getting nearer to it would otherwise run to its step budget (20 million steps: hours at 8,000
// elements, long after anything changed). StallWatch fails such a stage early.
//
// Each check gives the stage's distance to its end condition (<= 1 once met, e.g. the largest of
// |sigma - sigma0| / tolerance and unbalanced / unbalanced_max) and the porosity. The stage makes
// progress when the distance falls below kProgressFactor times its value at the last progress, or
// the porosity below that porosity minus kPorosityProgress (a compaction that is still going on).
// It has stalled when it made no progress in window(steps) = max(min_window, steps_in_stage / 2)
// steps: a stage still converging, however slowly, improves by 10 % each time it runs half as long
// again, while a stuck one (an oscillating controller, a gas that never forms a network) fails after
// at most min_window steps of nothing beyond the half of what it did before. The window default
// comes from measurement (README section 6: the longest plateau of successful stages).
//
// The watch reads the state only: a run is the same with or without it. It is not checkpointed; a
// resumed stage starts a fresh window at its resume point (a stall is then found at most one window
// later).
namespace dem {

class StallWatch {
 public:
  static constexpr double kProgressFactor = 0.9;
  static constexpr double kPorosityProgress = 1e-4;
  /// Steps; see the file comment. The longest stretch without progress measured in successful stages:
  /// 7,750 steps at 8,000 3R elements (the n_min phase), 3,650 at 1,000 (README section 2).
  static constexpr long kDefaultMinWindow = 200'000;

  /// A watch on a stage that starts at `step` (steps counted by the caller, any origin).
  explicit StallWatch(long min_window = kDefaultMinWindow, long step = 0) : min_window_(min_window) { start(step); }

  /// A new stage starts at `step`.
  void start(long step);
  /// One check at `step`: true when the stage has stalled (see the file comment).
  bool stalled(long step, double distance, double porosity);

  long steps_in_stage(long step) const { return step - stage_start_; }
  long steps_since_progress(long step) const { return step - mark_step_; }
  /// The window at `step`: max(min_window, steps_in_stage / 2).
  long window(long step) const;
  /// The longest stretch without progress seen in this stage so far [steps].
  long longest_plateau() const { return longest_; }

 private:
  long min_window_;
  long stage_start_ = 0;
  long mark_step_ = 0;
  double mark_distance_ = 0.0;
  double mark_porosity_ = 0.0;
  bool marked_ = false;
  long longest_ = 0;
};

}  // namespace dem
