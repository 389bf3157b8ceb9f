#pragma once
// Snapshots of a simulation for ParaView: VTK XML PolyData (.vtp) text for the spheres and for the
// wall box, and the .pvd collection that makes a time series of them (axial strain in % as time).
//
// The files are self-contained text: every DataArray is format="binary" (inline base64 of a UInt32
// byte count followed by the little-endian values, header_type="UInt32"), the encoding VTK's own
// XML writers use without compression. The same state gives the same bytes on any machine, so a
// snapshot made by a worker equals the one `demctl run` writes for the same job.
//
// Particles file: one point per sphere (Points = sphere centre [m], Float64) with a Verts cell each,
// so ParaView shows points at once and a Glyph filter (Sphere, Scale Array "radius", scale factor 1)
// draws the spheres. PointData:
//   radius        [m]   Float64, the sphere's radius;
//   element_id    [-]   Int32,   Simulation::element_id of the sphere's element (index at add time);
//   velocity      [m/s] Float64 x3, v + omega x (x_s - x_c) of the element (leapfrog: v and omega
//                        are the half-step values the integrator holds);
//   contact_force [N]   Float64, the sum of the magnitudes |F| of the contact forces on the sphere:
//                        sphere-sphere contacts with spheres of other elements as computed at the
//                        last step (Simulation::pair_forces, normal plus tangential), plus its
//                        sphere-wall contacts (frictionless, normal only) from the contact law at
//                        the current sphere and wall positions.
// FieldData (one tuple each): eps1 [-], step [-] (Int64), time_s [s] when the caller gives them.
//
// Walls file: the 8 corners of the box at the walls' current positions and its 6 faces as quads
// (Polys), cell k = wall 2*axis + side (dem/walls.hpp). CellData: wall (Int32, that index) and
// stress [Pa] (Float64, the wall's measured normal stress, compression positive).
#include <string>
#include <string_view>
#include <vector>

#include "dem/simulation.hpp"
#include "dem/vec.hpp"
#include "dem/walls.hpp"

namespace dem {

/// Where and when a snapshot was taken, written as FieldData.
struct SnapshotStamp {
  double eps1 = 0.0;  ///< axial strain [-]
  long step = 0;      ///< time steps since the start of the shear
  double time_s = 0.0;  ///< [s] since the start of the shear
};

/// Per-sphere velocity [m/s]: v + omega x (x_s - x_c) of its element.
std::vector<Vec3> sphere_velocities(const Simulation& sim);
/// Per-sphere sum of contact force magnitudes [N], as documented above.
std::vector<double> sphere_contact_force_sums(const Simulation& sim);

/// The particles file (.vtp text) of the simulation's current state.
std::string particles_vtp(const Simulation& sim, const SnapshotStamp& stamp = {});
/// The wall box file (.vtp text).
std::string walls_vtp(const WallBox& box);

/// One time step of the collection: both files (names relative to the .pvd) at one strain.
struct PvdEntry {
  double strain_percent = 0.0;  ///< ParaView's time value: the requested axial strain [%]
  std::string particles_file;   ///< part 0
  std::string walls_file;       ///< part 1
};
/// The .pvd collection text; entries in ascending strain.
std::string snapshots_pvd(const std::vector<PvdEntry>& entries);

/// "particles_0003.vtp", "walls_0003.vtp": file names of snapshot `index` (0-based, < 10000).
std::string particles_file_name(int index);
std::string walls_file_name(int index);
/// The .pvd's file name in a snapshot directory.
inline constexpr const char* kSnapshotsPvdName = "snapshots.pvd";

/// Standard base64 (RFC 4648, with padding), as in VTK's inline binary data.
std::string base64_encode(std::string_view bytes);

}  // namespace dem
