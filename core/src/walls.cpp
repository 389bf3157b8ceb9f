#include "dem/walls.hpp"

#include <algorithm>
#include <cmath>

#include "validate.hpp"

namespace dem {

WallBox::WallBox(const Vec3& lo, const Vec3& hi) {
  for (int a = 0; a < 3; ++a) {
    detail::require(std::isfinite(lo[a]) && std::isfinite(hi[a]) && hi[a] > lo[a], "wall box hi - lo on axis " +
                        std::to_string(a) + " [m]", hi[a] - lo[a], "> 0 and finite");
    for (int s = 0; s < 2; ++s) {
      Wall& w = walls_[2 * a + s];
      w.axis = a;
      w.side = s;
      w.position = s == 0 ? lo[a] : hi[a];
    }
  }
}

void WallBox::set_fixed(int axis) {
  for (int s = 0; s < 2; ++s) {
    Wall& w = wall(axis, s);
    w.mode = WallMode::Fixed;
    w.velocity = 0.0;
  }
}

void WallBox::set_velocity(int axis, double closing_speed) {
  detail::require(std::isfinite(closing_speed), "wall closing_speed [m/s]", closing_speed, "finite");
  for (int s = 0; s < 2; ++s) {
    Wall& w = wall(axis, s);
    w.mode = WallMode::Velocity;
    w.velocity = s == 0 ? closing_speed : -closing_speed;
  }
}

void WallBox::set_stress(int axis, double stress, double max_speed, double gain, double integral_gain) {
  detail::require_non_negative("wall target stress [Pa]", stress);
  detail::require_positive("wall max_speed [m/s]", max_speed);
  detail::require(std::isfinite(gain) && gain > 0.0 && gain <= 1.0, "wall servo gain", gain, "(0, 1]");
  detail::require(std::isfinite(integral_gain) && integral_gain >= 0.0 && integral_gain <= 1.0,
                  "wall servo integral_gain", integral_gain, "[0, 1]");
  for (int s = 0; s < 2; ++s) {
    Wall& w = wall(axis, s);
    w.mode = WallMode::Stress;
    w.target_stress = stress;
    w.max_speed = max_speed;
    w.gain = gain;
    w.integral_gain = integral_gain;
    w.integral_speed = 0.0;
  }
}

double WallBox::axis_stress(int axis) const { return 0.5 * (wall(axis, 0).stress + wall(axis, 1).stress); }

double WallBox::mean_stress() const {
  double sum = 0.0;
  for (const Wall& w : walls_) sum += w.stress;
  return sum / 6.0;
}

void WallBox::update_stresses() {
  for (Wall& w : walls_) w.stress = w.force / face_area(w.axis);
}

void WallBox::advance(double dt) {
  for (Wall& w : walls_) {
    if (w.mode == WallMode::Stress) {
      // Stiffness-based servo: the outward displacement that would cancel the stress error if the
      // spheres stood still is error * area / stiffness; take a fraction `gain` of it this step.
      // With no contact yet, close in at the cap. The cap bounds the final velocity (YADE issue 217).
      // The integral part is kept as a speed, each step adding `integral_gain` of that correction
      // made at the stiffness of that step: summing errors and scaling the sum by today's stiffness
      // instead made every contact gained or lost on the wall jolt the whole integral speed by
      // 1/contacts (issue 20). It grows only while the output is not at the cap (no wind-up).
      const double error = w.stress - w.target_stress;  // > 0: too much stress, move out
      double outward_speed;
      if (w.stiffness > 0.0) {
        // Written so that without an integral part the speed is, bit for bit, what it always was
        // (gain * error) * to_speed: the preparation's servos and their samples do not change.
        const double to_speed = face_area(w.axis) / (w.stiffness * dt);  // [m/s per Pa]
        const double integral = w.integral_speed + w.integral_gain * error * to_speed;
        outward_speed = w.gain * error * to_speed + integral;
        if (std::abs(outward_speed) < w.max_speed) w.integral_speed = integral;
      } else {
        outward_speed = error > 0.0 ? 0.0 : -w.max_speed;
      }
      outward_speed = std::clamp(outward_speed, -w.max_speed, w.max_speed);
      w.velocity = w.side == 0 ? -outward_speed : outward_speed;
    }
    w.position += w.velocity * dt;
  }
}

}  // namespace dem
