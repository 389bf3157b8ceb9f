#pragma once
// cos and sin of the small angles a rigid element turns by in one step, shared by the element pass
// (simulation.cpp) and the free-rotation kernel (rotation_kernel.cpp), which must agree bit for bit.
#include <cmath>

namespace dem::small_angle {

// Below kSeriesLimit rad by Taylor series, exact to double precision there (next terms < 3e-21),
// since quasi-static runs turn elements by ~1e-5 rad per step and libm's sincos is the costlier path.
// The series' coefficients are multiplications by constant reciprocals: a division costs as much as
// the rest of the series (the free rotation of a clump takes five of these per step).
constexpr double kSeriesLimit = 1e-2;
constexpr double kInv6 = 1.0 / 6.0, kInv12 = 1.0 / 12.0, kInv20 = 1.0 / 20.0, kInv30 = 1.0 / 30.0,
                 kInv42 = 1.0 / 42.0;
inline double cos_series(double a2) { return 1.0 - 0.5 * a2 * (1.0 - a2 * kInv12 * (1.0 - a2 * kInv30)); }
inline double sin_over_angle_series(double a2) { return 1.0 - a2 * kInv6 * (1.0 - a2 * kInv20 * (1.0 - a2 * kInv42)); }

inline void cos_sin(double a, double& c, double& s) {
  if (std::abs(a) < kSeriesLimit) {
    const double a2 = a * a;
    c = cos_series(a2);
    s = a * sin_over_angle_series(a2);
  } else {
    c = std::cos(a);
    s = std::sin(a);
  }
}

}  // namespace dem::small_angle
