#pragma once
// The element pass of a chunk of free clumps (rigid elements of 2 to kClumpMaxSpheres spheres with
// unequal principal moments, not prescribed: the paper's 2R and 3R), one element per vector lane:
// compiled once per instruction-set target like the pair loop (pair_kernel.hpp, core/CMakeLists.txt).
// Done one element at a time, its resultants, leapfrog, rotation matrix and sphere updates are short
// dependent chains over 3-vectors; side by side they fill whole registers. Each lane computes
// exactly what Simulation's per-element code computes (Eigen's operation order, no FMA contraction),
// so every target agrees bit for bit with it and with the others.
#include "rotation_kernel.hpp"

namespace dem::kernel {

constexpr int kClumpMaxSpheres = 4;
constexpr int kClumpLanes = kRotationLanes;

/// Lanes [0, n), one element each, every element of `spheres` spheres. Per sphere k of the
/// element:
///   fs: its force (pair and wall) [N], read; then its velocity [m/s], written;
///   ts: its pair torque about its centre [N m], read;
///   arm: its centre minus the element's before the step [m], read; then its centre [m], written;
///   body: its offset in the body frame [m]; ref: its centre at the list build [m].
/// Per element: mg (m g [N]), dt_inv_mass (dt / m [s/kg]), velocity [m/s], ang_mom (world frame
/// [kg m^2/s]), omega [rad/s] (read for the damping, then replaced), position [m]; rot.q the
/// orientation (x, y, z, w) and rot.inv_i the inverse principal moments [1/(kg m^2)]; force and
/// torque written (the resultants about the centre of mass).
struct ClumpTile {
  int n = 0, spheres = 0;
  alignas(64) double fs[kClumpMaxSpheres][3][kClumpLanes];
  alignas(64) double ts[kClumpMaxSpheres][3][kClumpLanes];
  alignas(64) double arm[kClumpMaxSpheres][3][kClumpLanes];
  alignas(64) double body[kClumpMaxSpheres][3][kClumpLanes];
  alignas(64) double ref[kClumpMaxSpheres][3][kClumpLanes];
  alignas(64) double mg[3][kClumpLanes], dt_inv_mass[kClumpLanes];
  alignas(64) double velocity[3][kClumpLanes], ang_mom[3][kClumpLanes], omega[3][kClumpLanes],
      position[3][kClumpLanes];
  alignas(64) double force[3][kClumpLanes], torque[3][kClumpLanes];
  RotationTile rot;
};

/// Advances the tile by dt [s] with Cundall's local damping lambda (the free rotation as
/// free_rotations, then one Newton renormalisation); returns the largest squared displacement of a
/// sphere since the list build [m^2].
using AdvanceClumpsFn = double (*)(ClumpTile& t, double dt, double lambda);

#define DEM_DECLARE_ADVANCE_CLUMPS(target) \
  namespace target {                       \
  double advance_clumps(ClumpTile& t, double dt, double lambda); \
  }
DEM_DECLARE_ADVANCE_CLUMPS(scalar)
#if defined(__x86_64__)
DEM_DECLARE_ADVANCE_CLUMPS(sse2)
DEM_DECLARE_ADVANCE_CLUMPS(sse4)
DEM_DECLARE_ADVANCE_CLUMPS(avx2)
DEM_DECLARE_ADVANCE_CLUMPS(avx512)
#endif
#undef DEM_DECLARE_ADVANCE_CLUMPS

/// The clump pass of the active target (dem/simd_target.hpp).
AdvanceClumpsFn active_advance_clumps();

}  // namespace dem::kernel
