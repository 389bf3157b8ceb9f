#pragma once
// Seeded random numbers that are the same on every platform: doubles from raw std::mt19937_64 bits
// (the std distributions are implementation-defined), so a seed always gives the same sample.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <random>

#include "dem/vec.hpp"

namespace dem {

class PortableRng {
 public:
  explicit PortableRng(std::uint64_t seed) : g_(seed) {}
  /// Uniform in [0, 1).
  double uniform() { return static_cast<double>(g_() >> 11) * 0x1.0p-53; }
  /// Uniform in [a, b).
  double uniform(double a, double b) { return a + (b - a) * uniform(); }
  /// Uniform integer in [0, n).
  int index(int n) { return std::min(n - 1, static_cast<int>(uniform() * n)); }
  /// Uniformly distributed rotation (Shoemake 1992).
  Quat rotation() {
    const double u1 = uniform(), u2 = uniform(), u3 = uniform();
    const double a = std::sqrt(1.0 - u1), b = std::sqrt(u1);
    const double t2 = 2.0 * std::numbers::pi * u2, t3 = 2.0 * std::numbers::pi * u3;
    return Quat(b * std::cos(t3), a * std::sin(t2), a * std::cos(t2), b * std::sin(t3)).normalized();
  }

 private:
  std::mt19937_64 g_;
};

}  // namespace dem
