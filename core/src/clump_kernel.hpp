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

/// One chunk of n free clumps of `spheres` spheres each, its spheres one run in element order
/// (sphere k of element i is record spheres i + k). Every record is 3 consecutive doubles (4 for
/// orientation: x, y, z, w), in the Simulation's own arrays, so the kernel reads and writes them in
/// place: it moves them between records and lanes with whole-register permutes, which the scalar
/// copies it replaces (about as much time as the arithmetic itself) could not use.
/// Per sphere, read: row_force (its summed pair forces [N]), row_torque (its pair torque about its
/// centre [N m]), sph_pos (its centre before the step [m], then written), body (its offset in the
/// body frame [m]), ref (its centre at the list build [m]); written: sph_vel [m/s], sph_omega
/// (the element's [rad/s]).
/// The walls' forces, sparse: wall_count spheres wall_sphere[w] (0 .. spheres n - 1) get
/// wall_force[3 w ..] [N] added to their row_force.
/// Per element, read: mass [kg], inv_mass [1/kg], inv_inertia (inverse principal moments
/// [1/(kg m^2)]), and gravity (one 3-vector [m/s^2]); updated: velocity [m/s], ang_mom (world frame
/// [kg m^2/s]), omega [rad/s] (read for the damping, then replaced), position [m], orientation;
/// written: force, torque (the resultants about the centre of mass [N], [N m]).
struct ClumpChunk {
  int n = 0, spheres = 0;
  const double *row_force, *row_torque, *body, *ref;
  double *sph_pos, *sph_vel, *sph_omega;
  int wall_count;
  const int* wall_sphere;
  const double* wall_force;
  const double *mass, *inv_mass, *inv_inertia, *gravity;
  double *velocity, *ang_mom, *omega, *position, *orientation, *force, *torque;
};

/// Advances the chunk by dt [s] with Cundall's local damping lambda (the free rotation as
/// free_rotations, then one Newton renormalisation); returns the largest squared displacement of a
/// sphere since the list build [m^2].
using AdvanceClumpsFn = double (*)(const ClumpChunk& c, double dt, double lambda);

#define DEM_DECLARE_ADVANCE_CLUMPS(target) \
  namespace target {                       \
  double advance_clumps(const ClumpChunk& c, double dt, double lambda); \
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
