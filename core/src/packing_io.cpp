#include "dem/packing_io.hpp"

#include <Eigen/SVD>
#include <algorithm>
#include <array>
#include <cmath>
#include <fstream>
#include <map>
#include <sstream>
#include <stdexcept>
#include <vector>

#include "validate.hpp"

namespace dem {

namespace {

/// Union-find over sphere indices (the clumps' connected parts).
struct Parts {
  std::vector<std::size_t> parent;
  explicit Parts(std::size_t n) : parent(n) {
    for (std::size_t i = 0; i < n; ++i) parent[i] = i;
  }
  std::size_t root(std::size_t i) {
    while (parent[i] != i) i = parent[i] = parent[parent[i]];
    return i;
  }
  void join(std::size_t a, std::size_t b) { parent[root(a)] = root(b); }
};

// The physical checks of read_packing's contract, on a grid of cells of the largest diameter (each
// sphere meets only the 27 cells around its own): O(N) for any size the server accepts.
void check_placement(const Packing& pk, const std::string& path) {
  const auto at = [&](const PackingSphere& s) { return "packing file " + path + " line " + std::to_string(s.line) + ": "; };
  double rmax = 0.0;
  for (const PackingSphere& s : pk.spheres) {
    for (int a = 0; a < 3; ++a) {
      const double out = std::max(pk.box_lo[a] - (s.center[a] - s.radius), (s.center[a] + s.radius) - pk.box_hi[a]);
      if (out > kMaxPackingOverlap * s.radius)
        throw std::runtime_error(at(s) + "sphere at (" + shown_number(s.center[0]) + ", " + shown_number(s.center[1]) + ", " +
                                 shown_number(s.center[2]) + ") of radius " + shown_number(s.radius) + " reaches " + shown_number(out) +
                                 " m outside the box [" + shown_number(pk.box_lo[a]) + ", " + shown_number(pk.box_hi[a]) + "] in " +
                                 "xyz"[a] + ": allowed " + shown_number(100 * kMaxPackingOverlap) + " % of its radius");
    }
    rmax = std::max(rmax, s.radius);
  }
  // Cell indices as doubles: inside the box they are finite, and however large (an absurd box over
  // a tiny radius) converting them cannot overflow; beyond 2^53 neighbours may share a cell.
  const double cell = 2.0 * rmax;
  const auto key = [&](const Vec3& c, int a) { return std::floor((c[a] - pk.box_lo[a]) / cell); };
  std::map<std::array<double, 3>, std::vector<std::size_t>> grid;
  for (std::size_t i = 0; i < pk.spheres.size(); ++i) {
    const Vec3& c = pk.spheres[i].center;
    grid[{key(c, 0), key(c, 1), key(c, 2)}].push_back(i);
  }
  Parts parts(pk.spheres.size());
  for (std::size_t i = 0; i < pk.spheres.size(); ++i) {
    const PackingSphere& s = pk.spheres[i];
    const std::array<double, 3> k{key(s.center, 0), key(s.center, 1), key(s.center, 2)};
    for (double dx = -1; dx <= 1; ++dx)
      for (double dy = -1; dy <= 1; ++dy)
        for (double dz = -1; dz <= 1; ++dz) {
          const auto it = grid.find({k[0] + dx, k[1] + dy, k[2] + dz});
          if (it == grid.end()) continue;
          for (std::size_t j : it->second) {
            if (j <= i) continue;
            const PackingSphere& t = pk.spheres[j];
            const double gap = (s.center - t.center).norm() - s.radius - t.radius;
            const bool same_clump = s.clump >= 0 && s.clump == t.clump;
            if (same_clump) {
              if (gap <= kClumpTouchTolerance * (s.radius + t.radius)) parts.join(i, j);
            } else if (-gap > kMaxPackingOverlap * std::min(s.radius, t.radius)) {
              throw std::runtime_error("packing file " + path + " lines " + std::to_string(s.line) + " and " +
                                       std::to_string(t.line) + ": spheres of two elements " +
                                       "overlap by " + shown_number(-gap) + " m, " +
                                       shown_number(100 * -gap / std::min(s.radius, t.radius)) +
                                       " % of the smaller radius: allowed " + shown_number(100 * kMaxPackingOverlap) + " %");
            }
          }
        }
  }
  // Each clump one body: every sphere in the part of the clump's first sphere.
  std::map<long, std::size_t> first;
  for (std::size_t i = 0; i < pk.spheres.size(); ++i) {
    const PackingSphere& s = pk.spheres[i];
    if (s.clump < 0) continue;
    const auto [it, added] = first.emplace(s.clump, i);
    if (!added && parts.root(i) != parts.root(it->second))
      throw std::runtime_error(at(s) + "sphere of clump " + std::to_string(s.clump) + " is apart from the clump's " +
                               "sphere on line " + std::to_string(pk.spheres[it->second].line) +
                               ": allowed clumps whose spheres touch or overlap as one body");
  }
}

}  // namespace

Packing read_packing(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("packing file " + path + ": cannot open");
  return parse_packing(in, path);
}

Packing parse_packing_text(const std::string& text, const std::string& name) {
  std::istringstream in(text);
  return parse_packing(in, name);
}

Packing parse_packing(std::istream& in, const std::string& path) {
  Packing pk;
  std::string line;
  long lineno = 0;
  while (std::getline(in, line)) {
    ++lineno;
    if (line.empty() || line.find_first_not_of(" \t\r") == std::string::npos) continue;
    const auto where = [&] { return "packing file " + path + " line " + std::to_string(lineno) + ": "; };
    if (line[0] == '#') {
      pk.comments.push_back(line);
      std::istringstream s(line.substr(1));
      std::string word;
      if (s >> word && word == "box") {
        Vec3 lo, hi;
        if (!(s >> lo[0] >> lo[1] >> lo[2] >> hi[0] >> hi[1] >> hi[2]) || !(hi.array() > lo.array()).all())
          throw std::runtime_error(where() + "expected '# box x0 y0 z0 x1 y1 z1' with x1 > x0, ...");
        // Finite corners can still span an infinite box (-1e308 .. 1e308): its volume is then inf.
        if (!lo.allFinite() || !hi.allFinite() || !(hi - lo).allFinite() ||
            !std::isfinite((hi - lo).prod()))
          throw std::runtime_error(where() + "box: allowed finite corners with a finite volume");
        pk.box_lo = lo;
        pk.box_hi = hi;
      }
      continue;
    }
    std::istringstream s(line);
    PackingSphere sp;
    if (!(s >> sp.center[0] >> sp.center[1] >> sp.center[2] >> sp.radius >> sp.clump))
      throw std::runtime_error(where() + "expected 'x y z r clumpId'");
    std::string extra;
    if (s >> extra)  // at most 40 characters of it: the line may be megabytes long
      throw std::runtime_error(where() + "unexpected extra field '" + extra.substr(0, 40) +
                               (extra.size() > 40 ? "...'" : "'"));
    if (!sp.center.allFinite()) throw std::runtime_error(where() + "sphere centre not finite");
    if (!(sp.radius > 0.0) || !std::isfinite(sp.radius))
      throw std::runtime_error(where() + "radius = " + std::to_string(sp.radius) + ": allowed > 0 and finite");
    if (sp.clump < -1) throw std::runtime_error(where() + "clumpId = " + std::to_string(sp.clump) + ": allowed >= -1");
    sp.line = lineno;
    pk.spheres.push_back(sp);
  }
  if (pk.spheres.empty()) throw std::runtime_error("packing file " + path + ": no spheres");
  check_placement(pk, path);
  return pk;
}

namespace {

// A clump shape seen before: the template, its spheres as first given (centred), and the distance
// matrix that identifies congruent clumps listed in the same sphere order.
struct KnownShape {
  int tmpl;
  Vec3 mean;                  // mean of the input offsets (relative to the first sphere)
  std::vector<Vec3> centred;  // input offsets minus mean, in units of the scale radius
  std::vector<double> distances;
  std::vector<double> radii;
};

std::vector<double> distance_matrix(const std::vector<Vec3>& pts) {
  std::vector<double> d;
  for (std::size_t a = 0; a < pts.size(); ++a)
    for (std::size_t b = a + 1; b < pts.size(); ++b) d.push_back((pts[a] - pts[b]).norm());
  return d;
}

bool same_values(const std::vector<double>& a, const std::vector<double>& b, double tol) {
  if (a.size() != b.size()) return false;
  for (std::size_t k = 0; k < a.size(); ++k)
    if (std::abs(a[k] - b[k]) > tol) return false;
  return true;
}

// Proper rotation R minimising sum |R a_k - b_k|^2 (Kabsch), and the residual.
Mat3 best_rotation(const std::vector<Vec3>& a, const std::vector<Vec3>& b, double& residual) {
  Mat3 h = Mat3::Zero();
  for (std::size_t k = 0; k < a.size(); ++k) h += a[k] * b[k].transpose();
  Eigen::JacobiSVD<Mat3> svd(h, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Mat3 d = Mat3::Identity();
  d(2, 2) = (svd.matrixV() * svd.matrixU().transpose()).determinant() < 0 ? -1.0 : 1.0;
  const Mat3 r = svd.matrixV() * d * svd.matrixU().transpose();
  residual = 0.0;
  for (std::size_t k = 0; k < a.size(); ++k) residual = std::max(residual, (r * a[k] - b[k]).norm());
  return r;
}

}  // namespace

int add_packing(Simulation& sim, const Packing& pk) {
  sim.set_walls(WallBox(pk.box_lo, pk.box_hi));
  std::map<long, std::vector<const PackingSphere*>> clumps;
  int added = 0;
  int sphere_tmpl = -1;
  for (const PackingSphere& sp : pk.spheres) {
    if (sp.clump >= 0) {
      clumps[sp.clump].push_back(&sp);
      continue;
    }
    if (sphere_tmpl < 0) sphere_tmpl = sim.add_template(ElementTemplate::standard(1, 0.0));
    sim.add_element(sphere_tmpl, sp.radius, sp.center);
    ++added;
  }
  constexpr double kTol = 1e-9;  // relative to the clump's scale radius
  std::vector<KnownShape> shapes;
  for (const auto& [id, members] : clumps) {
    double scale = 0.0;
    for (const PackingSphere* sp : members) scale = std::max(scale, sp->radius);
    std::vector<SphereSpec> specs;
    std::vector<Vec3> pts;
    std::vector<double> radii;
    for (const PackingSphere* sp : members) {
      pts.push_back((sp->center - members[0]->center) / scale);
      radii.push_back(sp->radius / scale);
      specs.push_back(SphereSpec{pts.back(), radii.back()});
    }
    Vec3 mean = Vec3::Zero();
    for (const Vec3& p : pts) mean += p;
    mean /= static_cast<double>(pts.size());
    std::vector<Vec3> centred;
    for (const Vec3& p : pts) centred.push_back(p - mean);
    const std::vector<double> dist = distance_matrix(pts);

    const KnownShape* match = nullptr;
    Mat3 rot = Mat3::Identity();
    for (const KnownShape& ks : shapes) {
      if (!same_values(ks.radii, radii, kTol) || !same_values(ks.distances, dist, kTol)) continue;
      double residual = 0.0;
      rot = best_rotation(ks.centred, centred, residual);
      if (residual <= 10 * kTol) {  // congruent by a proper rotation, not a mirror image
        match = &ks;
        break;
      }
    }
    int tmpl;
    if (match == nullptr) {
      tmpl = sim.add_template(ElementTemplate::custom("clump", specs));
      shapes.push_back(KnownShape{tmpl, mean, centred, dist, radii});
      rot = Mat3::Identity();
      match = &shapes.back();
    } else {
      tmpl = match->tmpl;
    }
    // The template's body frame is its principal frame in the coordinates of the first clump of this
    // shape; `rot` carries that clump's (centred) spheres onto this one's.
    const ElementTemplate& t = sim.element_template(tmpl);
    const Mat3 body_to_world = rot * t.principal_axes();
    const Vec3 com = members[0]->center + scale * (mean + rot * (t.input_centroid() - match->mean));
    sim.add_element(tmpl, scale, com, Quat(body_to_world));
    ++added;
  }
  return added;
}

}  // namespace dem
