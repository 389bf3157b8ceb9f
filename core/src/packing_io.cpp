#include "dem/packing_io.hpp"

#include <Eigen/SVD>
#include <cmath>
#include <fstream>
#include <map>
#include <sstream>
#include <stdexcept>

namespace dem {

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
    pk.spheres.push_back(sp);
  }
  if (pk.spheres.empty()) throw std::runtime_error("packing file " + path + ": no spheres");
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
