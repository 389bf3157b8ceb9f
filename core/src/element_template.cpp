// Element templates (paper 2.2, DESIGN.md 3).
//
// Three jobs, in this order in the file:
//  1. union_mass_properties: volume, centroid and inertia of a union of spheres, exact up to a 1-D
//     quadrature, by the divergence theorem over the exposed part of every sphere surface.
//  2. ElementTemplate: the standard 1R..4R models and user templates, re-centred and rotated to their
//     principal axes.
//  3. check_not_crossable: the "elements can never cross each other" rule, decided topologically
//     (nerve theorem on the balls dilated by the probe radius).
//
// All lengths are in units of the element radius R (sections 1, 2) or of R_min (section 3).
#include "dem/element_template.hpp"

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <numeric>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace dem {
namespace {

constexpr double kPi = 3.141592653589793238462643383279502884;

// Short decimal form of a number for error messages ("2", "1.5", "-1", "nan").
std::string num(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}

// A bound printed rounded *down* to 6 decimals, so that a user who types the printed value is accepted.
std::string num_floor(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.7g", std::floor(v * 1e6) / 1e6);
  return buf;
}

// ---------------------------------------------------------------------------------------------------
// Cleaning a sphere list
// ---------------------------------------------------------------------------------------------------

// Spheres closer than this [R] with radii equal to this [R] are the same sphere. Far below any
// meaningful geometry, far above round-off of offsets typed by a user or built from ang.
constexpr double kSameSphereTol = 1e-12;

bool same_sphere(const SphereSpec& a, const SphereSpec& b) {
  return (a.offset - b.offset).norm() < kSameSphereTol && std::abs(a.radius - b.radius) < kSameSphereTol;
}

// True if `inner` lies inside `outer` (closed): it adds nothing to the union, and as a contact sphere
// it would only double the forces of `outer`.
bool contained_in(const SphereSpec& inner, const SphereSpec& outer) {
  const double d = (inner.offset - outer.offset).norm();
  return d + inner.radius <= outer.radius + kSameSphereTol * outer.radius;
}

std::vector<SphereSpec> without_duplicates(const std::vector<SphereSpec>& in) {
  std::vector<SphereSpec> out;
  for (const SphereSpec& s : in) {
    const bool seen = std::any_of(out.begin(), out.end(), [&](const SphereSpec& o) { return same_sphere(s, o); });
    if (!seen) out.push_back(s);
  }
  return out;
}

// Drops every sphere contained in another one. Duplicates must already be gone, so that containment
// is never mutual and exactly one of a nested pair survives.
std::vector<SphereSpec> without_hidden(const std::vector<SphereSpec>& in) {
  std::vector<bool> dropped(in.size(), false);
  for (std::size_t i = 0; i < in.size(); ++i) {
    for (std::size_t j = 0; j < in.size() && !dropped[i]; ++j) {
      if (j != i && !dropped[j] && contained_in(in[i], in[j])) dropped[i] = true;
    }
  }
  std::vector<SphereSpec> out;
  for (std::size_t i = 0; i < in.size(); ++i) {
    if (!dropped[i]) out.push_back(in[i]);
  }
  return out;
}

// The spheres that actually shape the union, each once.
std::vector<SphereSpec> distinct_spheres(const std::vector<SphereSpec>& in) {
  return without_hidden(without_duplicates(in));
}

void validate_spheres(const std::string& who, const std::vector<SphereSpec>& spheres) {
  if (spheres.empty()) throw std::invalid_argument(who + ": spheres is empty: allowed at least 1 sphere");
  for (std::size_t i = 0; i < spheres.size(); ++i) {
    const std::string field = who + ": spheres[" + std::to_string(i) + "]";
    const double r = spheres[i].radius;
    if (!std::isfinite(r) || r <= 0.0) {
      throw std::invalid_argument(field + ".radius = " + num(r) + ": allowed > 0 and finite");
    }
    if (!spheres[i].offset.allFinite()) {
      const Eigen::Vector3d& o = spheres[i].offset;
      throw std::invalid_argument(field + ".offset = (" + num(o.x()) + ", " + num(o.y()) + ", " + num(o.z()) +
                                  "): allowed finite coordinates");
    }
  }
}

// ---------------------------------------------------------------------------------------------------
// Exposed-surface moments of one sphere
//
// On the unit sphere u (|u| = 1) of sphere i we need M[p,q,r] = ∫ u1^p u2^q u3^r dΩ over the exposed
// part, p+q+r <= 3, in a local frame (e1, e2, e3). With u = (s cosφ, s sinφ, μ), s = sqrt(1-μ²) and
// dΩ = dμ dφ, the φ-integral over the kept φ-intervals is closed form; the μ-integral is adaptive
// Gauss–Kronrod on pieces split where the interval structure changes.
// ---------------------------------------------------------------------------------------------------

// Index of the monomial u1^p u2^q u3^r (p+q+r <= 3) in a flat array of 20.
constexpr int kMonomials = 20;
using Moments = std::array<double, kMonomials>;

constexpr int monomial_index(int p, int q, int r) {
  int idx = 0;
  for (int pp = 0; pp <= 3; ++pp)
    for (int qq = 0; qq + pp <= 3; ++qq)
      for (int rr = 0; rr + qq + pp <= 3; ++rr) {
        if (pp == p && qq == q && rr == r) return idx;
        ++idx;
      }
  return -1;
}

// A cap of the unit sphere hidden by a neighbour: {u : u·axis > cos_half}, cos_half in (-1, 1).
struct Cap {
  Eigen::Vector3d axis;
  double cos_half = 1.0;
};

// The cap of sphere `self` inside sphere `other`, from their intersection circle. Returns false when
// the spheres do not cut each other (disjoint or tangent: nothing hidden).
bool hidden_cap(const SphereSpec& self, const SphereSpec& other, Cap& cap) {
  const Eigen::Vector3d delta = other.offset - self.offset;
  const double d = delta.norm();
  if (d <= 0.0) return false;  // concentric: one contains the other, already removed
  // Plane of the intersection circle at distance h from self's centre along delta. r_s² - r_o² is
  // factored so that d² is not lost against it when the spheres nearly coincide.
  const double dr2 = (self.radius - other.radius) * (self.radius + other.radius);
  const double h = (d * d + dr2) / (2.0 * d);
  const double c = h / self.radius;
  if (c >= 1.0) return false;
  cap.axis = delta / d;
  cap.cos_half = std::max(c, -1.0);
  return true;
}

// The same cap seen in the sphere's local frame, as a function of latitude μ: at μ the cap hides
// φ with rho·s·cos(φ - phi0) > cos_half - μ·a3.
struct LocalCap {
  Eigen::Vector3d axis;  // local coordinates
  double rho = 0.0;      // |axis projected on the (e1, e2) plane|
  double phi0 = 0.0;     // azimuth of the axis
  double cos_half = 1.0;
};

LocalCap to_local(const Cap& cap, const Eigen::Matrix3d& frame) {
  LocalCap lc;
  lc.axis = frame.transpose() * cap.axis;
  lc.rho = std::hypot(lc.axis.x(), lc.axis.y());
  lc.phi0 = std::atan2(lc.axis.y(), lc.axis.x());
  lc.cos_half = cap.cos_half;
  return lc;
}

// K[p][q] = ∫ cos^p φ sin^q φ dφ over a set of φ-intervals, p+q <= 3.
struct TrigMoments {
  double k[4][4] = {};
};

// Adds sign·F_pq(φ), the antiderivatives of cos^p φ sin^q φ.
void add_trig_antiderivatives(double phi, double sign, TrigMoments& m) {
  const double c = std::cos(phi), s = std::sin(phi);
  m.k[0][0] += sign * phi;
  m.k[1][0] += sign * s;
  m.k[0][1] += sign * -c;
  m.k[2][0] += sign * (0.5 * phi + 0.5 * s * c);
  m.k[1][1] += sign * (0.5 * s * s);
  m.k[0][2] += sign * (0.5 * phi - 0.5 * s * c);
  m.k[3][0] += sign * (s - s * s * s / 3.0);
  m.k[2][1] += sign * (-c * c * c / 3.0);
  m.k[1][2] += sign * (s * s * s / 3.0);
  m.k[0][3] += sign * (-c + c * c * c / 3.0);
}

using Interval = std::pair<double, double>;

// φ-intervals in [0, 2π) hidden by the caps at latitude μ. Returns false if the whole circle is hidden.
bool hidden_intervals(const std::vector<LocalCap>& caps, double mu, std::vector<Interval>& out) {
  out.clear();
  const double s = std::sqrt(std::max(0.0, 1.0 - mu * mu));
  for (const LocalCap& cap : caps) {
    const double rhs = cap.cos_half - mu * cap.axis.z();
    const double amp = cap.rho * s;
    // Hidden where amp·cos(φ - phi0) > rhs.
    if (rhs >= amp) continue;                 // cap misses this latitude
    if (rhs <= -amp) return false;            // cap covers the whole latitude circle
    const double half = std::acos(rhs / amp);  // amp > 0 here
    double start = cap.phi0 - half;           // in (-2π, π)
    if (start < 0.0) start += 2.0 * kPi;
    const double end = start + 2.0 * half;
    if (end <= 2.0 * kPi) {
      out.emplace_back(start, end);
    } else {  // wraps through φ = 0
      out.emplace_back(start, 2.0 * kPi);
      out.emplace_back(0.0, end - 2.0 * kPi);
    }
  }
  return true;
}

// ∫ cos^p sin^q dφ over the φ-circle minus the hidden intervals.
TrigMoments kept_trig_moments(std::vector<Interval>& hidden) {
  std::sort(hidden.begin(), hidden.end());
  TrigMoments m;
  double kept_from = 0.0;  // start of the current kept stretch
  for (const Interval& h : hidden) {
    if (h.first > kept_from) {
      add_trig_antiderivatives(h.first, +1.0, m);
      add_trig_antiderivatives(kept_from, -1.0, m);
    }
    kept_from = std::max(kept_from, h.second);
  }
  if (kept_from < 2.0 * kPi) {
    add_trig_antiderivatives(2.0 * kPi, +1.0, m);
    add_trig_antiderivatives(kept_from, -1.0, m);
  }
  return m;
}

// The μ-integrand: for every monomial, ∫ u1^p u2^q u3^r dφ over the kept part of latitude μ.
Moments latitude_moments(const std::vector<LocalCap>& caps, double mu, std::vector<Interval>& scratch) {
  Moments out{};
  if (!hidden_intervals(caps, mu, scratch)) return out;
  const TrigMoments k = kept_trig_moments(scratch);
  const double s = std::sqrt(std::max(0.0, 1.0 - mu * mu));
  const double s_pow[4] = {1.0, s, s * s, s * s * s};
  const double mu_pow[4] = {1.0, mu, mu * mu, mu * mu * mu};
  for (int p = 0; p <= 3; ++p)
    for (int q = 0; p + q <= 3; ++q)
      for (int r = 0; p + q + r <= 3; ++r) out[monomial_index(p, q, r)] = s_pow[p + q] * mu_pow[r] * k.k[p][q];
  return out;
}

// 15-point Gauss–Kronrod rule with its embedded 7-point Gauss rule (abscissae on [-1, 1]).
constexpr std::array<double, 8> kKronrodX = {
    0.991455371120812639206854697526329, 0.949107912342758524526189684047851,
    0.864864423359769072789712788640926, 0.741531185599394439863864773280788,
    0.586087235467691130294144845693013, 0.405845151377397166906606412076961,
    0.207784955007898467600689403773245, 0.000000000000000000000000000000000};
constexpr std::array<double, 8> kKronrodW = {
    0.022935322010529224963732008058970, 0.063092092629978553290700663189204,
    0.104790010322250183839876322541518, 0.140653259715525918745189590510238,
    0.169004726639267902826583426598550, 0.190350578064785409913256402421014,
    0.204432940075298892414161999234649, 0.209482141084727828012999174891714};
// Gauss weights for kKronrodX[1], [3], [5], [7].
constexpr std::array<double, 4> kGaussW = {0.129484966168869693270611432679082, 0.279705391489276667901467771423780,
                                           0.381830050505118944950369775488975, 0.417959183673469387755102040816327};

// Absolute error allowed per unit of the substituted variable τ ∈ [0, 1] of one piece. The integrand
// is O(1..10); Kronrod's error estimate overstates the true error of smooth pieces by orders of
// magnitude, so the result is good to ~1e-15.
constexpr double kQuadTol = 1e-13;
constexpr int kMaxDepth = 50;
// Intervals one integral may split into. Where the integrand jumps densely (rounding near a
// tangency), no interval meets kQuadTol and the bisection would run for minutes (the fuzzer found a
// 2R template at ang 0.137 taking 86 s); past this budget the remaining intervals take their
// Kronrod estimate, which costs ~1e-10 relative in the volume and bounds the time to about a second.
constexpr int kMaxIntervals = 20000;

void axpy(double a, const Moments& x, Moments& y) {
  for (int i = 0; i < kMonomials; ++i) y[i] += a * x[i];
}

// ∫_0^1 f(τ) dτ, adaptive bisection with GK15 on each sub-interval.
template <class F>
Moments integrate_adaptive(const F& f) {
  struct Task {
    double a, b;
    int depth;
  };
  Moments total{};
  std::vector<Task> todo{{0.0, 1.0, 0}};
  int intervals = 1;
  while (!todo.empty()) {
    const Task t = todo.back();
    todo.pop_back();
    const double mid = 0.5 * (t.a + t.b), half = 0.5 * (t.b - t.a);
    Moments kronrod{}, gauss{};
    for (int n = 0; n < 8; ++n) {
      const int nodes = (n == 7) ? 1 : 2;  // the centre node is not mirrored
      for (int side = 0; side < nodes; ++side) {
        const double x = mid + (side == 0 ? half : -half) * kKronrodX[n];
        const Moments v = f(x);
        axpy(kKronrodW[n] * half, v, kronrod);
        if (n % 2 == 1) axpy(kGaussW[n / 2] * half, v, gauss);
      }
    }
    double err = 0.0;
    for (int i = 0; i < kMonomials; ++i) err = std::max(err, std::abs(kronrod[i] - gauss[i]));
    if (err <= kQuadTol * (t.b - t.a) || t.depth >= kMaxDepth || intervals >= kMaxIntervals) {
      axpy(1.0, kronrod, total);
    } else {
      ++intervals;
      todo.push_back({t.a, mid, t.depth + 1});
      todo.push_back({mid, t.b, t.depth + 1});
    }
  }
  return total;
}

// ∫_a^b latitude_moments dμ. The substitution μ = a + (b-a)(1 - cos πτ)/2 turns the square-root
// behaviour at the ends of a piece (a cap tangent to a latitude, the poles) into an analytic one.
Moments integrate_piece(const std::vector<LocalCap>& caps, double a, double b) {
  std::vector<Interval> scratch;
  const auto f = [&](double tau) {
    const double mu = a + (b - a) * 0.5 * (1.0 - std::cos(kPi * tau));
    const double jac = (b - a) * 0.5 * kPi * std::sin(kPi * tau);
    Moments v = latitude_moments(caps, mu, scratch);
    for (double& x : v) x *= jac;
    return v;
  };
  return integrate_adaptive(f);
}

// Latitudes where the kept φ-intervals change their structure: poles, latitudes where a cap boundary
// is tangent to a latitude circle, and latitudes of crossings of two cap boundaries.
std::vector<double> latitude_breakpoints(const std::vector<LocalCap>& caps) {
  std::vector<double> mu = {-1.0, 1.0};
  for (const LocalCap& c : caps) {
    const double theta = std::acos(std::clamp(c.axis.z(), -1.0, 1.0));
    const double beta = std::acos(c.cos_half);
    mu.push_back(std::cos(theta + beta));
    mu.push_back(std::cos(theta - beta));
  }
  for (std::size_t j = 0; j < caps.size(); ++j) {
    for (std::size_t k = j + 1; k < caps.size(); ++k) {
      // u = x·a_j + y·a_k + z·(a_j × a_k) with u·a_j = c_j, u·a_k = c_k, |u| = 1.
      const Eigen::Vector3d& aj = caps[j].axis;
      const Eigen::Vector3d& ak = caps[k].axis;
      const double g = aj.dot(ak), det = 1.0 - g * g;
      if (det < 1e-14) continue;  // coaxial boundaries: nested or equal circles, no isolated crossing
      const double cj = caps[j].cos_half, ck = caps[k].cos_half;
      const double x = (cj - ck * g) / det, y = (ck - cj * g) / det;
      const double z2 = (1.0 - x * x - y * y - 2.0 * x * y * g) / det;
      if (z2 < 0.0) continue;
      const Eigen::Vector3d n = aj.cross(ak);
      const double base = x * aj.z() + y * ak.z(), off = std::sqrt(z2) * n.z();
      mu.push_back(std::clamp(base + off, -1.0, 1.0));
      mu.push_back(std::clamp(base - off, -1.0, 1.0));
    }
  }
  std::sort(mu.begin(), mu.end());
  mu.erase(std::unique(mu.begin(), mu.end()), mu.end());
  return mu;
}

// A right-handed frame whose third axis (the parametrisation pole) is as far as possible from every
// cap axis, so no cap is ever centred on a pole (which would make φ0 undefined).
Eigen::Matrix3d parametrisation_frame(const std::vector<Cap>& caps) {
  static const std::array<Eigen::Vector3d, 6> candidates = {
      Eigen::Vector3d(0.2963, 0.5821, 0.7572),  Eigen::Vector3d(-0.6180, 0.3090, 0.7227),
      Eigen::Vector3d(0.8312, -0.4123, 0.3729), Eigen::Vector3d(0.1372, -0.8651, 0.4825),
      Eigen::Vector3d(-0.4410, -0.5217, 0.7302), Eigen::Vector3d(0.9123, 0.3311, -0.2410)};
  Eigen::Vector3d best = candidates[0].normalized();
  double best_score = -1.0;
  for (const Eigen::Vector3d& cand : candidates) {
    const Eigen::Vector3d e3 = cand.normalized();
    double score = 1.0;
    for (const Cap& c : caps) score = std::min(score, 1.0 - std::abs(c.axis.dot(e3)));
    if (score > best_score) {
      best_score = score;
      best = e3;
    }
  }
  const Eigen::Vector3d e1 = best.unitOrthogonal();
  Eigen::Matrix3d frame;
  frame.col(0) = e1;
  frame.col(1) = best.cross(e1);
  frame.col(2) = best;
  return frame;
}

// ∫ u dΩ tensors (ranks 0..3) over the exposed part of a unit sphere, in global axes.
struct SurfaceTensors {
  double t0 = 0.0;
  Eigen::Vector3d t1 = Eigen::Vector3d::Zero();
  Eigen::Matrix3d t2 = Eigen::Matrix3d::Zero();
  std::array<Eigen::Matrix3d, 3> t3 = {Eigen::Matrix3d::Zero(), Eigen::Matrix3d::Zero(), Eigen::Matrix3d::Zero()};
};

SurfaceTensors full_sphere_tensors() {
  SurfaceTensors t;
  t.t0 = 4.0 * kPi;
  t.t2 = (4.0 * kPi / 3.0) * Eigen::Matrix3d::Identity();
  return t;
}

// Builds the rank-0..3 tensors from local monomial moments and rotates them to global axes:
// T_global = frame ⊗ ... ⊗ frame · T_local.
SurfaceTensors tensors_from_moments(const Moments& m, const Eigen::Matrix3d& frame) {
  const auto unit = [](int a) { return std::array<int, 3>{a == 0, a == 1, a == 2}; };
  const auto at = [&](std::array<int, 3> e) { return m[monomial_index(e[0], e[1], e[2])]; };
  const auto sum = [](std::array<int, 3> x, std::array<int, 3> y) {
    return std::array<int, 3>{x[0] + y[0], x[1] + y[1], x[2] + y[2]};
  };
  Eigen::Vector3d l1;
  Eigen::Matrix3d l2;
  std::array<Eigen::Matrix3d, 3> l3;
  for (int a = 0; a < 3; ++a) {
    l1(a) = at(unit(a));
    for (int b = 0; b < 3; ++b) {
      l2(a, b) = at(sum(unit(a), unit(b)));
      for (int c = 0; c < 3; ++c) l3[a](b, c) = at(sum(sum(unit(a), unit(b)), unit(c)));
    }
  }
  SurfaceTensors g;
  g.t0 = m[monomial_index(0, 0, 0)];
  g.t1 = frame * l1;
  g.t2 = frame * l2 * frame.transpose();
  for (int a = 0; a < 3; ++a) {
    Eigen::Matrix3d acc = Eigen::Matrix3d::Zero();
    for (int i = 0; i < 3; ++i) acc += frame(a, i) * (frame * l3[i] * frame.transpose());
    g.t3[a] = acc;
  }
  return g;
}

// Exposed-surface tensors of sphere `self`, hidden by the caps its neighbours cut out of it.
SurfaceTensors exposed_tensors(const SphereSpec& self, const std::vector<SphereSpec>& others) {
  std::vector<Cap> caps;
  for (const SphereSpec& o : others) {
    Cap cap;
    if (hidden_cap(self, o, cap)) caps.push_back(cap);
  }
  if (caps.empty()) return full_sphere_tensors();  // exact, and the common case of 1R / disjoint spheres
  const Eigen::Matrix3d frame = parametrisation_frame(caps);
  std::vector<LocalCap> local;
  for (const Cap& c : caps) local.push_back(to_local(c, frame));
  const std::vector<double> mu = latitude_breakpoints(local);
  Moments total{};
  for (std::size_t p = 0; p + 1 < mu.size(); ++p) axpy(1.0, integrate_piece(local, mu[p], mu[p + 1]), total);
  return tensors_from_moments(total, frame);
}

// Contribution of one sphere (centre c relative to the origin of the sums, radius r) to
// ∫dV, ∫x dV and ∫x xᵀ dV, from the divergence theorem with x = c + r·u and n = u, dA = r² dΩ:
// V = 1/3 ∮ x·n, ∫x_a = 1/4 ∮ x_a (x·n), ∫x_a x_b = 1/5 ∮ x_a x_b (x·n).
struct VolumeSums {
  double v = 0.0;
  Eigen::Vector3d first = Eigen::Vector3d::Zero();
  Eigen::Matrix3d second = Eigen::Matrix3d::Zero();
};

VolumeSums sphere_contribution(const Eigen::Vector3d& c, double r, const SurfaceTensors& t) {
  const double cu = c.dot(t.t1);                      // ∮ c·u dΩ
  const Eigen::Vector3d t2c = t.t2 * c;                // ∮ u (c·u) dΩ
  Eigen::Matrix3d t3c;                                 // ∮ u uᵀ (c·u) dΩ
  for (int a = 0; a < 3; ++a) t3c.row(a) = (t.t3[a] * c).transpose();
  VolumeSums s;
  const double r2 = r * r;
  s.v = r2 / 3.0 * (cu + r * t.t0);
  s.first = r2 / 4.0 * (c * (cu + r * t.t0) + r * t2c + r2 * t.t1);
  const Eigen::Matrix3d cross_terms = c * (r * t2c + r2 * t.t1).transpose();
  s.second = r2 / 5.0 * (c * c.transpose() * (cu + r * t.t0) + cross_terms + cross_terms.transpose() +
                         r2 * (t3c + r * t.t2));
  return s;
}

}  // namespace

// ---------------------------------------------------------------------------------------------------
// 1. Union mass properties
// ---------------------------------------------------------------------------------------------------

UnionMassProperties union_mass_properties(const std::vector<SphereSpec>& input) {
  UnionMassProperties out;
  if (input.empty()) return out;
  validate_spheres("union_mass_properties", input);
  const std::vector<SphereSpec> spheres = distinct_spheres(input);

  // Sums are taken about the mean centre, which keeps the moments well scaled for far-off templates.
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  for (const SphereSpec& s : spheres) origin += s.offset;
  origin /= static_cast<double>(spheres.size());

  VolumeSums sums;
  for (std::size_t i = 0; i < spheres.size(); ++i) {
    std::vector<SphereSpec> others;
    for (std::size_t j = 0; j < spheres.size(); ++j) {
      if (j != i) others.push_back(spheres[j]);
    }
    const SurfaceTensors t = exposed_tensors(spheres[i], others);
    const VolumeSums s = sphere_contribution(spheres[i].offset - origin, spheres[i].radius, t);
    sums.v += s.v;
    sums.first += s.first;
    sums.second += s.second;
  }

  const Eigen::Vector3d mean = sums.first / sums.v;  // centroid relative to origin
  const Eigen::Matrix3d central = sums.second - sums.v * mean * mean.transpose();  // parallel axis
  out.volume = sums.v;
  out.centroid = origin + mean;
  out.inertia = central.trace() * Eigen::Matrix3d::Identity() - central;
  out.inertia = 0.5 * (out.inertia + out.inertia.transpose());  // exact symmetry for the eigen-solver
  return out;
}

// ---------------------------------------------------------------------------------------------------
// 2. Element templates
// ---------------------------------------------------------------------------------------------------

namespace {

// Offsets of the paper's models (eq. 7: neighbouring centres 2·ang apart), centroid at the origin.
std::vector<SphereSpec> standard_spheres(int n, double ang) {
  std::vector<Eigen::Vector3d> c;
  switch (n) {
    case 1:
      c = {Eigen::Vector3d::Zero()};
      break;
    case 2:
      c = {Eigen::Vector3d(ang, 0, 0), Eigen::Vector3d(-ang, 0, 0)};
      break;
    case 3: {  // circumradius of a triangle of side 2·ang
      const double rc = 2.0 * ang / std::sqrt(3.0);
      for (int k = 0; k < 3; ++k) {
        const double a = kPi / 2.0 + 2.0 * kPi * k / 3.0;
        c.emplace_back(rc * std::cos(a), rc * std::sin(a), 0.0);
      }
      break;
    }
    default: {  // alternate cube corners: edge 2·sqrt(2), scaled to 2·ang
      const double h = ang / std::sqrt(2.0);
      c = {Eigen::Vector3d(h, h, h), Eigen::Vector3d(h, -h, -h), Eigen::Vector3d(-h, h, -h),
           Eigen::Vector3d(-h, -h, h)};
      break;
    }
  }
  std::vector<SphereSpec> out;
  for (const Eigen::Vector3d& o : c) out.push_back({o, 1.0});
  return out;
}

// Principal axes (columns, right-handed) and moments (ascending) of a symmetric inertia tensor.
Eigen::Matrix3d principal_frame(const Eigen::Matrix3d& inertia, Eigen::Vector3d& moments) {
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver(inertia);
  Eigen::Matrix3d axes = solver.eigenvectors();
  if (axes.determinant() < 0.0) axes.col(2) = -axes.col(2);  // a rotation, not a reflection
  moments = solver.eigenvalues();
  return axes;
}

}  // namespace

ElementTemplate ElementTemplate::standard(int n_spheres, double ang) {
  if (n_spheres < 1 || n_spheres > 4) {
    throw std::invalid_argument("n_spheres = " + std::to_string(n_spheres) + ": allowed 1..4");
  }
  if (!std::isfinite(ang) || ang < 0.0) throw std::invalid_argument("ang = " + num(ang) + ": allowed >= 0 and finite");
  return ElementTemplate(std::to_string(n_spheres) + "R", ang, standard_spheres(n_spheres, ang));
}

ElementTemplate ElementTemplate::custom(const std::string& name, const std::vector<SphereSpec>& spheres) {
  validate_spheres("template " + name, spheres);
  return ElementTemplate(name, 0.0, spheres);
}

ElementTemplate::ElementTemplate(std::string name, double ang, const std::vector<SphereSpec>& spheres)
    : name_(std::move(name)), ang_(ang) {
  const std::vector<SphereSpec> distinct = distinct_spheres(spheres);
  const UnionMassProperties mp = union_mass_properties(distinct);
  const Eigen::Matrix3d axes = principal_frame(mp.inertia, inertia_);
  input_centroid_ = mp.centroid;  // input = input_centroid_ + principal_axes_ * body
  principal_axes_ = axes;
  volume_ = mp.volume;
  bounding_radius_ = 0.0;
  for (const SphereSpec& s : distinct) {
    const SphereSpec body{axes.transpose() * (s.offset - mp.centroid), s.radius};
    spheres_.push_back(body);
    bounding_radius_ = std::max(bounding_radius_, body.offset.norm() + body.radius);
  }
}

// ---------------------------------------------------------------------------------------------------
// 3. Crossing check
//
// A probe sphere of radius 1 (= R_min) can sit where its centre is outside every ball dilated by 1.
// It can pass through the element iff that free space is not simply "outside": iff the union U of the
// dilated balls is disconnected (b0 > 1: a gap between groups) or has a tunnel (b1 > 0: a hole). By
// the nerve theorem U has the homology of its Čech complex, and b0, b1 need only its 2-skeleton.
// Enclosed cavities (b2) are harmless: a probe cannot get in or out.
// ---------------------------------------------------------------------------------------------------

namespace {

struct Ball {
  Eigen::Vector3d c;
  double r;
};

// Balls the probe centre cannot enter, for the element of radius R_max = k (probe radius 1).
// A passage counts as open only if the probe of radius R_min clears it by more than this fraction of
// R_min. The paper's limit values are quoted to two digits: its 3R ang = 1.3 at R_max/R_min = 2 is 0.07%
// over the exact hole limit 1.29904 and lets a probe through with 0.22% R_min to spare, and only for
// elements within 0.22% of R_max meeting probes within 0.22% of R_min: a threading event of negligible
// likelihood in a packing whose radii are uniform in [R_min, R_max]. 0.5% accepts it and nothing wider.
constexpr double kProbeClearance = 0.005;

std::vector<Ball> dilated_balls(const ElementTemplate& tmpl, double k) {
  std::vector<Ball> out;
  for (const SphereSpec& s : tmpl.spheres()) out.push_back({k * s.offset, k * s.radius + 1.0 + kProbeClearance});
  return out;
}

// Distance from p to the lens B_i ∩ B_j (assumed non-empty). `slack` absorbs round-off, always in
// the direction of "inside" (touching blocks the probe).
double distance_to_lens(const Eigen::Vector3d& p, const Ball& bi, const Ball& bj, double slack) {
  const double di = (p - bi.c).norm(), dj = (p - bj.c).norm();
  if (di <= bi.r + slack && dj <= bj.r + slack) return 0.0;
  // Closest point of the larger set B_i: if it lies in B_j it is the closest point of the lens.
  if (di > bi.r) {
    const Eigen::Vector3d q = bi.c + bi.r * (p - bi.c) / di;
    if ((q - bj.c).norm() <= bj.r + slack) return di - bi.r;
  }
  if (dj > bj.r) {
    const Eigen::Vector3d q = bj.c + bj.r * (p - bj.c) / dj;
    if ((q - bi.c).norm() <= bi.r + slack) return dj - bj.r;
  }
  // Otherwise both surfaces are active: the closest point is on the intersection circle.
  const Eigen::Vector3d axis = bj.c - bi.c;
  const double d = axis.norm();
  if (d <= 0.0) return std::max(0.0, std::min(di - bi.r, dj - bj.r));  // concentric: the smaller ball
  const Eigen::Vector3d n = axis / d;
  const double h = (d * d + (bi.r - bj.r) * (bi.r + bj.r)) / (2.0 * d);
  const double circle_r = std::sqrt(std::max(0.0, bi.r * bi.r - h * h));
  const Eigen::Vector3d v = p - (bi.c + h * n);
  const double axial = v.dot(n);
  const double radial = (v - axial * n).norm();
  return std::hypot(axial, radial - circle_r);
}

bool balls_meet(const Ball& a, const Ball& b, double slack) { return (a.c - b.c).norm() <= a.r + b.r + slack; }

bool three_balls_meet(const Ball& a, const Ball& b, const Ball& c, double slack) {
  return distance_to_lens(c.c, a, b, slack) <= c.r + slack;
}

int find_root(std::vector<int>& parent, int i) {
  while (parent[i] != i) i = parent[i] = parent[parent[i]];
  return i;
}

// Rank over GF(2) of the columns (each a bitset over the edges), by elimination on the highest bit.
int gf2_rank(std::vector<std::vector<std::uint64_t>> columns, int rows) {
  std::vector<int> basis_of_row(rows, -1);
  std::vector<std::vector<std::uint64_t>> basis;
  for (std::vector<std::uint64_t>& col : columns) {
    for (;;) {
      int top = -1;
      for (int w = static_cast<int>(col.size()) - 1; w >= 0 && top < 0; --w) {
        if (col[w] != 0) top = 64 * w + static_cast<int>(std::bit_width(col[w])) - 1;
      }
      if (top < 0) break;  // dependent on earlier columns
      if (basis_of_row[top] < 0) {
        basis_of_row[top] = static_cast<int>(basis.size());
        basis.push_back(col);
        break;
      }
      const std::vector<std::uint64_t>& b = basis[basis_of_row[top]];
      for (std::size_t w = 0; w < col.size(); ++w) col[w] ^= b[w];
    }
  }
  return static_cast<int>(basis.size());
}

struct Topology {
  int components = 0;  // b0
  int holes = 0;       // b1
  double group_gap = 0.0;  // smallest surface gap between two components [R_min]
};

Topology union_topology(const std::vector<Ball>& balls, double k, const ElementTemplate& tmpl, double slack) {
  const int n = static_cast<int>(balls.size());
  std::vector<int> parent(n);
  std::iota(parent.begin(), parent.end(), 0);
  std::vector<std::vector<int>> edge_id(n, std::vector<int>(n, -1));
  int edges = 0;
  for (int i = 0; i < n; ++i)
    for (int j = i + 1; j < n; ++j)
      if (balls_meet(balls[i], balls[j], slack)) {
        edge_id[i][j] = edge_id[j][i] = edges++;
        parent[find_root(parent, i)] = find_root(parent, j);
      }
  Topology t;
  for (int i = 0; i < n; ++i) t.components += (find_root(parent, i) == i);

  std::vector<std::vector<std::uint64_t>> boundary;  // ∂2 of every triangle, a column over the edges
  const std::size_t words = static_cast<std::size_t>(edges + 63) / 64;
  for (int i = 0; i < n; ++i)
    for (int j = i + 1; j < n; ++j)
      for (int l = j + 1; l < n; ++l) {
        if (edge_id[i][j] < 0 || edge_id[i][l] < 0 || edge_id[j][l] < 0) continue;
        if (!three_balls_meet(balls[i], balls[j], balls[l], slack)) continue;
        std::vector<std::uint64_t> col(words, 0);
        for (int e : {edge_id[i][j], edge_id[i][l], edge_id[j][l]}) col[e / 64] |= std::uint64_t{1} << (e % 64);
        boundary.push_back(std::move(col));
      }
  const int cycles = edges - n + t.components;  // dim ker ∂1
  t.holes = cycles - gf2_rank(std::move(boundary), edges);

  if (t.components > 1) {  // the gap a probe of diameter 2 R_min passes through
    t.group_gap = 1e300;
    for (int i = 0; i < n; ++i)
      for (int j = i + 1; j < n; ++j)
        if (find_root(parent, i) != find_root(parent, j)) {
          const SphereSpec& a = tmpl.spheres()[i];
          const SphereSpec& b = tmpl.spheres()[j];
          t.group_gap = std::min(t.group_gap, k * ((a.offset - b.offset).norm() - a.radius - b.radius));
        }
  }
  return t;
}

// The closed-form limit on ang for the standard models, or "" for the others.
// 2R: the two dilated balls (centres 2k·ang apart, radii k+1) must meet. 3R: the edges must meet and
// the three balls must share the triangle's circumcentre (circumradius 2k·ang/√3 <= k+1), the stricter
// one. 4R: edges and faces (the face condition is the 3R one; the tetrahedron's own centre may stay
// open: that is an enclosed cavity, not a passage).
std::string standard_bound(const ElementTemplate& tmpl, double k) {
  if (tmpl.angularity() <= 0.0) return "";
  const std::string& n = tmpl.name();
  if (n == "2R") return "allowed for 2R: ang <= 1 + 1.005/(R_max/R_min) = " + num_floor(max_uncrossable_angularity(2, k));
  if (n == "3R" || n == "4R") {
    return "allowed for " + n + ": ang <= (sqrt(3)/2)(1 + 1.005/(R_max/R_min)) = " +
           num_floor(max_uncrossable_angularity(n == "3R" ? 3 : 4, k));
  }
  return "";
}

std::string describe(const ElementTemplate& tmpl, double k) {
  if (tmpl.angularity() > 0.0 || tmpl.name() == "1R") {
    return "template " + tmpl.name() + " with ang = " + num(tmpl.angularity()) + " and R_max/R_min = " + num(k);
  }
  return "template " + tmpl.name() + " (custom, no ang) with R_max/R_min = " + num(k);
}

}  // namespace

double max_uncrossable_angularity(int n_spheres, double rmax_over_rmin) {
  const double k = rmax_over_rmin;
  if (!std::isfinite(k) || k < 1.0) {
    throw std::invalid_argument("R_max/R_min = " + num(k) + ": allowed >= 1 and finite");
  }
  const double p = 1.0 + kProbeClearance;  // probe radius with the clearance, in R_min
  switch (n_spheres) {
    case 1: return std::numeric_limits<double>::infinity();
    case 2: return 1.0 + p / k;
    case 3:
    case 4: return std::sqrt(3.0) / 2.0 * (1.0 + p / k);
    default: throw std::invalid_argument("n_spheres = " + std::to_string(n_spheres) + ": allowed 1..4 (1R..4R)");
  }
}

void check_not_crossable(const ElementTemplate& tmpl, double rmax_over_rmin) {
  const double k = rmax_over_rmin;
  if (!std::isfinite(k) || k < 1.0) {
    throw std::invalid_argument("R_max/R_min = " + num(k) + ": allowed >= 1 and finite");
  }
  const std::vector<Ball> balls = dilated_balls(tmpl, k);
  double scale = 1.0;
  for (const Ball& b : balls) scale = std::max(scale, b.c.norm() + b.r);
  const double slack = 1e-9 * scale;  // relative round-off margin; touching counts as blocked

  const Topology t = union_topology(balls, k, tmpl, slack);
  std::string reason;
  if (t.components > 1) {
    reason = "a sphere of radius R_min can pass between its spheres (they form " + std::to_string(t.components) +
             " groups; smallest gap between groups " + num(t.group_gap) + " R_min > 2 R_min)";
  } else if (t.holes > 0) {
    reason = "a sphere of radius R_min can pass through a hole enclosed by its spheres (" +
             std::to_string(t.holes) + (t.holes == 1 ? " hole)" : " holes)");
  } else {
    return;
  }
  const std::string bound = standard_bound(tmpl, k);
  throw std::invalid_argument(describe(tmpl, k) + ": " + reason + (bound.empty() ? "" : "; " + bound));
}

}  // namespace dem
