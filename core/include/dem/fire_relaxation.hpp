#pragma once
// FIRE, the fast inertial relaxation engine (Bitzek, Koskinen, Gähler, Moseler & Gumbsch, Phys. Rev.
// Lett. 97, 170201, 2006), as a relaxation of a Simulation towards a static state, for rigid
// elements (translations and rotations). The REFD preparation uses it at phi_mu = 0, where the
// contacts are conservative (normal springs, frictionless walls) and the static state is a minimum
// of the elastic energy: local damping alone then creeps, since the soft collective modes of a
// frictionless packing of clumps each lose only a fraction of their energy per period.
//
// After each step: the power P = sum F.v + T.omega over elements decides.
//   P > 0: the velocities are turned towards the forces, v <- (1 - alpha) v + alpha |v| F / |F| (and
//          omega with the torques, the norms over all elements, each kind on its own); after
//          kDelay such steps in a row, alpha shrinks by kAlphaShrink and the time-step factor grows
//          by kGrow up to max_factor.
//   P <= 0: every velocity is set to 0, alpha back to kAlphaStart, the factor halved (not below
//          kMinFactor).
// The time step is factor * stable_time_step(). Local damping is kept (Simulation's material): with
// none, the radius control of REFD keeps the packing rattling (unbalanced ratio ~1, measured).
#include <cstdint>

#include "dem/vec.hpp"

namespace dem {

class Simulation;
class BinaryWriter;
class BinaryReader;

class FireRelaxation {
 public:
  /// max_factor: the largest time step, as a multiple of Simulation::stable_time_step() (>= 1).
  explicit FireRelaxation(double max_factor = 2.0);

  /// Back to the start values (alpha, factor 1, no positive step): at the entry of a stage.
  void reset();
  /// The velocity update of one FIRE step: v <- keep v + force_gain F and omega <- keep omega +
  /// torque_gain T, or every element at rest (stop).
  struct Mix {
    bool stop = false;
    double keep = 1.0, force_gain = 0.0, torque_gain = 0.0;
    /// Element e's new motion, from its force and torque in `sim` (the last step's).
    void operator()(const Simulation& sim, int e, Vec3& v, Vec3& w) const;
  };
  /// One FIRE update after sim.step(): steer or stop the velocities, then set the time step.
  void after_step(Simulation& sim);
  /// after_step without the velocities: alpha, the factor and the time step move on, and the
  /// returned mix is for the caller to apply before the next step (apply(), or with the radii in
  /// Simulation::scale_element_radii). Forces and velocities must not change in between.
  Mix next_mix(Simulation& sim);
  /// Every element's motion set by `mix`, on the simulation's threads.
  static void apply(Simulation& sim, const Mix& mix);
  /// Every element at rest (FIRE's stop, also used where a protocol ends a FIRE stage mid-motion).
  static void stop(Simulation& sim);
  /// The current time step as a multiple of stable_time_step().
  double time_step_factor() const { return factor_; }

  void save(BinaryWriter& w) const;
  void load(BinaryReader& r);

 private:
  double max_factor_;
  double alpha_;
  double factor_;
  std::int64_t positive_steps_;
};

}  // namespace dem
