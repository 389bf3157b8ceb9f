#pragma once
// A box of six frictionless planar walls, normal to x, y, z (DESIGN.md 3, paper 2.1). Each wall has a
// position, a velocity and the force the spheres exert on it; it is fixed, driven at a velocity, or
// servo-controlled to a target normal stress.
#include <array>

#include "dem/vec.hpp"

namespace dem {

enum class WallMode { Fixed, Velocity, Stress };

/// Wall k = 2*axis + side: side 0 is the low wall (inward normal +e_axis), side 1 the high wall.
struct Wall {
  int axis = 0;
  int side = 0;
  double position = 0.0;   ///< plane coordinate along its axis [m]
  double velocity = 0.0;   ///< along +e_axis [m/s]
  WallMode mode = WallMode::Fixed;
  double target_stress = 0.0;  ///< servo target [Pa], compression positive
  double max_speed = 0.0;      ///< servo velocity cap [m/s]: |velocity| never exceeds it
  double gain = 0.3;           ///< servo gain [-]: fraction of the stiffness-estimated correction per step
  double integral_gain = 0.0;  ///< servo integral gain [-]: fraction of it added to integral_speed per step
  double integral_speed = 0.0; ///< servo state: the integral part of the outward speed [m/s]
  // Measured at the last force evaluation:
  double force = 0.0;      ///< total normal force pushed onto the wall by the spheres [N], >= 0
  double stiffness = 0.0;  ///< sum of the contact stiffnesses on this wall [N/m]
  int contacts = 0;        ///< number of sphere-wall contacts
  double stress = 0.0;     ///< force / current face area [Pa]
};

class WallBox {
 public:
  /// Walls at lo and hi [m] on every axis, all fixed.
  WallBox(const Vec3& lo, const Vec3& hi);

  Wall& wall(int axis, int side) { return walls_[2 * axis + side]; }
  const Wall& wall(int axis, int side) const { return walls_[2 * axis + side]; }
  std::array<Wall, 6>& walls() { return walls_; }
  const std::array<Wall, 6>& walls() const { return walls_; }

  double length(int axis) const { return walls_[2 * axis + 1].position - walls_[2 * axis].position; }
  double volume() const { return length(0) * length(1) * length(2); }
  double face_area(int axis) const { return length((axis + 1) % 3) * length((axis + 2) % 3); }

  /// Both walls of an axis fixed.
  void set_fixed(int axis);
  /// Both walls of an axis move toward each other at `closing_speed` [m/s] each (negative separates).
  void set_velocity(int axis, double closing_speed);
  /// Both walls of an axis servo-controlled to `stress` [Pa] with the velocity cap `max_speed` [m/s].
  /// The integral term removes the steady error of a proportional servo when the sample keeps
  /// pushing (e.g. dilating under shear). Throws std::invalid_argument for stress < 0,
  /// max_speed <= 0, gain outside (0, 1] or integral_gain outside [0, 1].
  void set_stress(int axis, double stress, double max_speed, double gain = 0.3, double integral_gain = 0.0);

  /// Mean of the six wall stresses [Pa]; mean of the two walls of an axis [Pa].
  double mean_stress() const;
  double axis_stress(int axis) const;

  /// Turn measured forces into stresses (after the force pass).
  void update_stresses();
  /// Servo: choose each stress-controlled wall's velocity from its stress error, then move every
  /// wall by velocity * dt [s].
  void advance(double dt);

 private:
  std::array<Wall, 6> walls_;
};

}  // namespace dem
