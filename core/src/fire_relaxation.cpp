// FIRE relaxation (dem/fire_relaxation.hpp). The sums run over elements in index order, and each
// element's new motion depends on its own state only, so the update does not depend on the thread
// count.
#include "dem/fire_relaxation.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "dem/checkpoint.hpp"
#include "dem/simulation.hpp"

namespace dem {

namespace {
// Bitzek et al.'s published parameters, except the largest time step (max_factor): theirs is 10
// times an MD step, while the DEM step is already the stiffness limit with a safety factor of 0.3.
constexpr double kAlphaStart = 0.1;
constexpr double kAlphaShrink = 0.99;
constexpr double kGrow = 1.1;
constexpr double kShrink = 0.5;
constexpr double kMinFactor = 0.25;
constexpr int kDelay = 5;
constexpr std::uint32_t kFireTag = 0x46495245;  // "FIRE"
}  // namespace

FireRelaxation::FireRelaxation(double max_factor) : max_factor_(max_factor) {
  if (!(max_factor >= 1.0 && max_factor <= 10.0))
    throw std::invalid_argument("FireRelaxation: max_factor must be in [1, 10]");
  reset();
}

void FireRelaxation::reset() {
  alpha_ = kAlphaStart;
  factor_ = 1.0;
  positive_steps_ = 0;
}

void FireRelaxation::after_step(Simulation& sim) { apply(sim, next_mix(sim)); }

FireRelaxation::Mix FireRelaxation::next_mix(Simulation& sim) {
  const int ne = sim.element_count();
  const auto& f = sim.forces();
  const auto& t = sim.torques();
  const auto& v = sim.velocities();
  const auto& w = sim.angular_velocities();
  double power = 0.0, v2 = 0.0, f2 = 0.0, w2 = 0.0, t2 = 0.0;
  for (int e = 0; e < ne; ++e) {
    power += f[e].dot(v[e]) + t[e].dot(w[e]);
    v2 += v[e].squaredNorm();
    f2 += f[e].squaredNorm();
    w2 += w[e].squaredNorm();
    t2 += t[e].squaredNorm();
  }
  Mix mix;
  if (power > 0.0) {
    mix.force_gain = f2 > 0.0 ? alpha_ * std::sqrt(v2 / f2) : 0.0;
    mix.torque_gain = t2 > 0.0 ? alpha_ * std::sqrt(w2 / t2) : 0.0;
    mix.keep = 1.0 - alpha_;
    if (++positive_steps_ > kDelay) {
      alpha_ *= kAlphaShrink;
      factor_ = std::min(factor_ * kGrow, max_factor_);
    }
  } else {
    mix.stop = true;
    positive_steps_ = 0;
    alpha_ = kAlphaStart;
    factor_ = std::max(kShrink * factor_, kMinFactor);
  }
  sim.set_time_step(factor_ * sim.stable_time_step());
  return mix;
}

void FireRelaxation::Mix::operator()(const Simulation& sim, int e, Vec3& v, Vec3& w) const {
  if (stop) {
    v = Vec3::Zero();
    w = Vec3::Zero();
    return;
  }
  v = keep * v + force_gain * sim.forces()[e];
  w = keep * w + torque_gain * sim.torques()[e];
}

void FireRelaxation::apply(Simulation& sim, const Mix& mix) {
  sim.for_element_ranges([&](int begin, int end) {
    for (int e = begin; e < end; ++e) {
      Vec3 v = sim.velocities()[e], w = sim.angular_velocities()[e];
      mix(sim, e, v, w);
      sim.set_motion(e, v, w);
    }
  });
}

void FireRelaxation::stop(Simulation& sim) { apply(sim, Mix{.stop = true}); }

void FireRelaxation::save(BinaryWriter& w) const {
  w.u32(kFireTag);
  w.f64(max_factor_);
  w.f64(alpha_);
  w.f64(factor_);
  w.i64(positive_steps_);
}

void FireRelaxation::load(BinaryReader& r) {
  BinaryReader::check(r.u32("FIRE tag") == kFireTag, "FIRE relaxation section missing");
  const double max_factor = r.f64("FIRE max factor");
  const double alpha = r.f64("FIRE alpha");
  const double factor = r.f64("FIRE time-step factor");
  const std::int64_t positive = r.i64("FIRE positive steps");
  BinaryReader::check(max_factor >= 1.0 && max_factor <= 10.0 && alpha > 0.0 && alpha <= kAlphaStart &&
                          factor >= kMinFactor && factor <= max_factor && positive >= 0,
                      "FIRE relaxation state out of range");
  max_factor_ = max_factor;
  alpha_ = alpha;
  factor_ = factor;
  positive_steps_ = positive;
}

}  // namespace dem
