#pragma once
// Random placement of elements without contact, for generating samples (and test gases).
#include <vector>

#include "dem/random.hpp"
#include "dem/simulation.hpp"
#include "dem/vec.hpp"

namespace dem {

struct PlacementSpec {
  std::vector<int> templates;    ///< template ids of the simulation, drawn uniformly (one: always it)
  int count = 0;                 ///< elements to add
  double rmin = 0.0, rmax = 0.0; ///< element radius R uniform in [rmin, rmax] [m]
  Vec3 lo = Vec3::Zero();        ///< every sphere lies inside the box [lo, hi] [m]
  Vec3 hi = Vec3::Ones();
  double clearance = 0.0;        ///< extra gap [m] required between spheres of different elements
  long max_attempts = 0;         ///< give up beyond this many draws; 0: 1000 count + 10^6
};

/// Adds spec.count elements at random positions and uniformly random orientations, drawn from `rng`
/// in a fixed order (template when there are several, R, orientation, position), rejecting any that
/// would overlap an element already placed (or a sphere poking out of the box). The overlap test runs
/// on a cell grid against the neighbouring cells only, so placement is O(N) at low solid fractions.
/// Throws std::invalid_argument for a bad spec (message names the field) and std::runtime_error when
/// the box is too full to place them.
void place_random_elements(Simulation& sim, const PlacementSpec& spec, PortableRng& rng);

}  // namespace dem
