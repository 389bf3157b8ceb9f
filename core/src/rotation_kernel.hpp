#pragma once
// The free rotation of asymmetric elements over one step, for a tile of elements at a time:
// compiled once per instruction-set target like the pair loop (pair_kernel.hpp, core/CMakeLists.txt),
// so that the five dependent sub-rotations of many elements run side by side in vector lanes.
// Each lane computes exactly what Simulation's scalar code computed for one element, in the same
// order (no FMA contraction), so every target agrees bit for bit.

namespace dem::kernel {

/// Elements per tile: one chunk of the element pass.
constexpr int kRotationLanes = 64;

/// Lane i: orientation q (x, y, z, w), angular momentum l in the body frame [kg m^2/s] and inverse
/// principal moments inv_i [1/(kg m^2)] of one element; lanes [0, n) are used.
struct RotationTile {
  alignas(64) double q[4][kRotationLanes];
  alignas(64) double l[3][kRotationLanes];
  alignas(64) double inv_i[3][kRotationLanes];
  int n = 0;
};

/// Turns each lane's q over dt [s] with its world-frame angular momentum held fixed (the splitting
/// of Dullweber, Leimkuhler & McLachlan 1997: x(dt/2) y(dt/2) z(dt) y(dt/2) x(dt/2)); l ends in
/// the new body frame. q is not renormalised.
using FreeRotationsFn = void (*)(RotationTile& t, double dt);

/// Lane i: orientation q (x, y, z, w) and angular velocity w [rad/s] of one element with equal
/// principal moments (a sphere, a regular tetrahedron of spheres), which turns about w at |w|; lanes
/// [0, n) are used.
struct SpinTile {
  alignas(64) double q[4][kRotationLanes];
  alignas(64) double w[3][kRotationLanes];
  int n = 0;
};

/// Turns each lane's q by |w| dt about w and renormalises it: what Simulation's scalar code did per
/// element (the rotation as a quaternion, Eigen's product in its operation order, one Newton step
/// of 1/|q|), one lane each.
using SpinRotationsFn = void (*)(SpinTile& t, double dt);

#define DEM_DECLARE_FREE_ROTATIONS(target) \
  namespace target {                       \
  void free_rotations(RotationTile& t, double dt); \
  void spin_rotations(SpinTile& t, double dt); \
  }
DEM_DECLARE_FREE_ROTATIONS(scalar)
#if defined(__x86_64__)
DEM_DECLARE_FREE_ROTATIONS(sse2)
DEM_DECLARE_FREE_ROTATIONS(sse4)
DEM_DECLARE_FREE_ROTATIONS(avx2)
DEM_DECLARE_FREE_ROTATIONS(avx512)
#endif
#undef DEM_DECLARE_FREE_ROTATIONS

/// The free rotations of the active target (dem/simd_target.hpp).
FreeRotationsFn active_free_rotations();
/// The spin rotations of the active target.
SpinRotationsFn active_spin_rotations();

}  // namespace dem::kernel
