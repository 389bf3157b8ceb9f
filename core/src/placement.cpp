#include "dem/placement.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "validate.hpp"

namespace dem {

namespace {

// An element already placed: its bounding sphere and its spheres.
struct Placed {
  Vec3 x;
  double bound;
  std::vector<Vec3> centre;
  std::vector<double> radius;
};

}  // namespace

void place_random_elements(Simulation& sim, const PlacementSpec& spec, PortableRng& rng) {
  detail::require(!spec.templates.empty(), "placement templates (count)", 0.0, ">= 1 template id");
  for (int t : spec.templates)
    detail::require(t >= 0 && t < sim.template_count(), "placement template id", t,
                    "0.." + std::to_string(sim.template_count() - 1));
  detail::require(spec.count >= 0, "placement count", spec.count, ">= 0");
  detail::require_positive("placement rmin [m]", spec.rmin);
  detail::require(std::isfinite(spec.rmax) && spec.rmax >= spec.rmin, "placement rmax [m]", spec.rmax, ">= rmin");
  detail::require_non_negative("placement clearance [m]", spec.clearance);

  double reach_max = 0.0;
  for (int t : spec.templates) reach_max = std::max(reach_max, sim.element_template(t).bounding_radius() * spec.rmax);
  for (int a = 0; a < 3; ++a)
    detail::require(spec.hi[a] - spec.lo[a] > 2.0 * reach_max, "placement box size on axis " + std::to_string(a) + " [m]",
                    spec.hi[a] - spec.lo[a], "> the largest element diameter " + shown_number(2.0 * reach_max));

  // Cells of at least the largest interaction reach, so overlapping candidates are in neighbouring
  // cells; at most ~8 count cells in all.
  const double max_cells = 8.0 * spec.count + 27.0;
  double cell = 2.0 * reach_max + spec.clearance;
  long dims[3];
  for (;;) {
    double total = 1.0;
    for (int a = 0; a < 3; ++a) {
      dims[a] = std::max(1L, static_cast<long>((spec.hi[a] - spec.lo[a]) / cell));
      total *= static_cast<double>(dims[a]);
    }
    if (total <= max_cells) break;
    cell *= 1.25;
  }
  double size[3];
  for (int a = 0; a < 3; ++a) size[a] = (spec.hi[a] - spec.lo[a]) / dims[a];
  std::vector<int> head(static_cast<std::size_t>(dims[0] * dims[1] * dims[2]), -1), next;
  std::vector<Placed> placed;
  placed.reserve(spec.count);
  next.reserve(spec.count);
  const auto cell_of = [&](const Vec3& x, int a) {
    return std::clamp(static_cast<long>((x[a] - spec.lo[a]) / size[a]), 0L, dims[a] - 1);
  };

  const long max_attempts = spec.max_attempts > 0 ? spec.max_attempts : 1000L * spec.count + 1'000'000L;
  long attempts = 0;
  const bool several = spec.templates.size() > 1;
  while (static_cast<int>(placed.size()) < spec.count) {
    if (++attempts > max_attempts)
      throw std::runtime_error("place_random_elements: placed " + std::to_string(placed.size()) + " of " +
                               std::to_string(spec.count) + " elements in " + std::to_string(max_attempts) +
                               " attempts: the box is too full");
    const int tid = several ? spec.templates[rng.index(static_cast<int>(spec.templates.size()))] : spec.templates[0];
    const ElementTemplate& t = sim.element_template(tid);
    const double R = rng.uniform(spec.rmin, spec.rmax);
    const Quat q = rng.rotation();
    const double bound = t.bounding_radius() * R;
    Vec3 x;
    for (int a = 0; a < 3; ++a) x[a] = rng.uniform(spec.lo[a] + bound, spec.hi[a] - bound);
    Placed p{x, bound, {}, {}};
    for (const SphereSpec& s : t.spheres()) {
      p.centre.push_back(x + q * (R * s.offset));
      p.radius.push_back(R * s.radius);
    }
    const long c[3] = {cell_of(x, 0), cell_of(x, 1), cell_of(x, 2)};
    bool ok = true;
    for (long iz = std::max(0L, c[2] - 1); ok && iz <= std::min(dims[2] - 1, c[2] + 1); ++iz)
      for (long iy = std::max(0L, c[1] - 1); ok && iy <= std::min(dims[1] - 1, c[1] + 1); ++iy)
        for (long ix = std::max(0L, c[0] - 1); ok && ix <= std::min(dims[0] - 1, c[0] + 1); ++ix)
          for (int o = head[(iz * dims[1] + iy) * dims[0] + ix]; ok && o >= 0; o = next[o]) {
            const Placed& other = placed[o];
            const double reach = bound + other.bound + spec.clearance;
            if ((other.x - x).squaredNorm() >= reach * reach) continue;
            for (std::size_t i = 0; i < p.centre.size() && ok; ++i)
              for (std::size_t j = 0; j < other.centre.size() && ok; ++j) {
                const double rr = p.radius[i] + other.radius[j] + spec.clearance;
                if ((p.centre[i] - other.centre[j]).squaredNorm() < rr * rr) ok = false;
              }
          }
    if (!ok) continue;
    sim.add_element(tid, R, x, q);
    const long cell_index = (c[2] * dims[1] + c[1]) * dims[0] + c[0];
    next.push_back(head[cell_index]);
    head[cell_index] = static_cast<int>(placed.size());
    placed.push_back(std::move(p));
  }
}

}  // namespace dem
