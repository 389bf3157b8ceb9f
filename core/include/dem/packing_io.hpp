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
};

struct Packing {
  std::vector<PackingSphere> spheres;
  Vec3 box_lo = Vec3::Zero();  ///< [m]
  Vec3 box_hi = Vec3::Ones();  ///< [m]
  std::vector<std::string> comments;
};

/// Reads a packing file. Throws std::runtime_error naming the file and line of any malformed input.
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
