#pragma once
// Packings exchanged with other DEM codes (../shared/bench/README.md): one sphere per line,
// `x y z r clumpId` in SI units, clumpId -1 for a free sphere, spheres sharing a clumpId form one rigid
// element. Lines starting with '#' are comments; an optional `# box x0 y0 z0 x1 y1 z1` line gives the
// wall box (default [0,1]^3).
#include <istream>
#include <string>
#include <vector>

#include "dem/simulation.hpp"
#include "dem/vec.hpp"

namespace dem {

struct PackingSphere {
  Vec3 center = Vec3::Zero();  ///< [m]
  double radius = 0.0;         ///< [m]
  long clump = -1;             ///< -1: a free sphere
  long line = 0;               ///< in the file (1-based), for messages
};

struct Packing {
  std::vector<PackingSphere> spheres;
  Vec3 box_lo = Vec3::Zero();  ///< [m]
  Vec3 box_hi = Vec3::Ones();  ///< [m]
  std::vector<std::string> comments;
};

/// How far a packing's spheres may reach into each other (spheres of different elements) or into the
/// walls, as a fraction of the smaller radius. A packing at 100 kPa overlaps by ~1 % (../shared/bench:
/// 0.7 % spheres, 1.1 % clumps; walls 0.8 %, 1.5 %); 10 % would be a stress of the order of E_c / 10.
inline constexpr double kMaxPackingOverlap = 0.10;
/// How far apart two spheres of one clump may be and still count as touching, as a fraction of their
/// radius sum: tangent spheres written with 10 digits (YADE's clumps in ../shared/bench/clu24k.txt)
/// come back up to ~3e-9 apart, and a clump apart by 0.1 % of its spheres' size is not one body.
inline constexpr double kClumpTouchTolerance = 1e-3;

/// Reads a packing file. Throws std::runtime_error naming the file and line of any malformed input,
/// and of any sphere that is not physically placed: one reaching outside the box (or larger than
/// it) by more than kMaxPackingOverlap of its radius, two spheres of different elements overlapping
/// by more than kMaxPackingOverlap of the smaller radius, a clump whose spheres do not form one
/// connected body (each touching, within kClumpTouchTolerance, or overlapping another of the clump).
Packing read_packing(const std::string& path);
/// Reads a packing from a stream; `name` stands for the file in messages.
Packing parse_packing(std::istream& in, const std::string& name);
/// Reads a packing from its text (e.g. a packing sent with a job).
Packing parse_packing_text(const std::string& text, const std::string& name);

/// Adds the packing's elements (at rest) to `sim`: free spheres as 1R elements, each clump as a rigid
/// element of its own spheres (clumps of the same shape share one template). Sets the wall box.
/// Returns the number of elements added.
int add_packing(Simulation& sim, const Packing& packing);

}  // namespace dem
