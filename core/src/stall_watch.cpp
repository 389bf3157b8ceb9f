#include "dem/stall_watch.hpp"

#include <algorithm>

namespace dem {

void StallWatch::start(long step) {
  stage_start_ = step;
  mark_step_ = step;
  marked_ = false;
  longest_ = 0;
}

long StallWatch::window(long step) const { return std::max(min_window_, steps_in_stage(step) / 2); }

bool StallWatch::stalled(long step, double distance, double porosity) {
  if (!marked_ || distance < kProgressFactor * mark_distance_ || porosity < mark_porosity_ - kPorosityProgress) {
    marked_ = true;
    mark_step_ = step;
    mark_distance_ = distance;
    mark_porosity_ = porosity;
    return false;
  }
  longest_ = std::max(longest_, steps_since_progress(step));
  return steps_since_progress(step) > window(step);
}

}  // namespace dem
