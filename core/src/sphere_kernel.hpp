#pragma once
// The leapfrog of a chunk of free spheres (elements of one sphere at their centre of mass, equal
// principal moments, not prescribed): the element pass's arithmetic for the commonest element,
// compiled once per instruction-set target like the pair loop (pair_kernel.hpp, core/CMakeLists.txt).
// Each such element's state is one 3-vector per array, and the chunk's elements are consecutive, so
// every array is a flat run of 3 n doubles and each of its components is one independent lane: no
// copy into columns, and a vector loop over whole registers. Each lane computes exactly what
// Simulation's per-element code computes for one component, in the same order (no FMA
// contraction), so every target agrees bit for bit with it and with the others.

namespace dem::kernel {

/// One chunk's n spheres (n <= kSphereChunkMax). Per element, 3 doubles each, component d of
/// element i at [3 i + d]: read row_force (the sphere's summed pair forces [N]), row_torque [N m],
/// inv_inertia (1 / I [1/(kg m^2)], the same in the three components), ref (centres at the list
/// build [m]); updated velocity [m/s], ang_mom (angular momentum [kg m^2/s]), omega (angular
/// velocity [rad/s]: read for the damping before it is replaced), position [m]; written force,
/// torque (the resultants [N], [N m]), sph_pos, sph_vel, sph_omega (the sphere's copies of the
/// element's). orientation: per element a unit quaternion (x, y, z, w), turned by |omega| dt about
/// the new omega (the spin rotation, rotation_kernel.hpp). Per element, one double: mass [kg],
/// inv_mass [1/kg]; gravity one 3-vector [m/s^2].
/// The walls' forces, sparse: wall_count elements wall_element[w] (0 .. n - 1) get
/// wall_force[3 w ..] [N] added to their row_force.
constexpr int kSphereChunkMax = 64;
struct SphereChunk {
  int n;
  const double *row_force, *row_torque, *inv_inertia, *ref, *mass, *inv_mass, *gravity;
  int wall_count;
  const int* wall_element;
  const double* wall_force;
  double *velocity, *ang_mom, *omega, *position, *orientation;
  double *force, *torque, *sph_pos, *sph_vel, *sph_omega;
};

/// Advances the chunk by dt [s] with Cundall's local damping lambda; returns the largest squared
/// displacement since the list build [m^2] (|disp|^2 summed as Eigen's squaredNorm() sums it).
using AdvanceSpheresFn = double (*)(const SphereChunk& c, double dt, double lambda);

#define DEM_DECLARE_ADVANCE_SPHERES(target) \
  namespace target {                        \
  double advance_spheres(const SphereChunk& c, double dt, double lambda); \
  }
DEM_DECLARE_ADVANCE_SPHERES(scalar)
#if defined(__x86_64__)
DEM_DECLARE_ADVANCE_SPHERES(sse2)
DEM_DECLARE_ADVANCE_SPHERES(sse4)
DEM_DECLARE_ADVANCE_SPHERES(avx2)
DEM_DECLARE_ADVANCE_SPHERES(avx512)
#endif
#undef DEM_DECLARE_ADVANCE_SPHERES

/// The sphere leapfrog of the active target (dem/simd_target.hpp).
AdvanceSpheresFn active_advance_spheres();

}  // namespace dem::kernel
