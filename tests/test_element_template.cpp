// Element templates: union mass properties, principal frame, crossing check (paper 2.2, DESIGN.md 3).
//
// The reference for 3R/4R and unequal-radius clusters is an independent integration written here:
// a midpoint grid over (x, y) with the z-extent of every column integrated exactly (union of the
// spheres' z-intervals). It shares no code or method with the surface integral under test.
#include "dem/element_template.hpp"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace {

using dem::ElementTemplate;
using dem::SphereSpec;
using dem::UnionMassProperties;
using Eigen::Matrix3d;
using Eigen::Vector3d;

constexpr double kPi = 3.141592653589793238462643383279502884;
constexpr double kSphereVolume = 4.0 * kPi / 3.0;
constexpr double kSphereInertia = 8.0 * kPi / 15.0;  // unit ball, unit density, about a diameter

double rel_err(double got, double want) { return std::abs(got - want) / std::abs(want); }

// ----- independent reference: column (x, y) midpoint grid, exact in z -------------------------------

struct GridResult {
  double volume = 0.0;
  Vector3d centroid = Vector3d::Zero();
  Vector3d principal = Vector3d::Zero();  // ascending
};

GridResult grid_integration(const std::vector<SphereSpec>& spheres, int n) {
  double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
  for (const SphereSpec& s : spheres) {
    x0 = std::min(x0, s.offset.x() - s.radius);
    x1 = std::max(x1, s.offset.x() + s.radius);
    y0 = std::min(y0, s.offset.y() - s.radius);
    y1 = std::max(y1, s.offset.y() + s.radius);
  }
  const double hx = (x1 - x0) / n, hy = (y1 - y0) / n, da = hx * hy;
  double v = 0.0;
  Vector3d m1 = Vector3d::Zero();
  Matrix3d m2 = Matrix3d::Zero();
  std::vector<std::pair<double, double>> iv;
  for (int i = 0; i < n; ++i) {
    const double x = x0 + (i + 0.5) * hx;
    for (int j = 0; j < n; ++j) {
      const double y = y0 + (j + 0.5) * hy;
      iv.clear();
      for (const SphereSpec& s : spheres) {
        const double q = s.radius * s.radius - (x - s.offset.x()) * (x - s.offset.x()) -
                         (y - s.offset.y()) * (y - s.offset.y());
        if (q > 0.0) iv.emplace_back(s.offset.z() - std::sqrt(q), s.offset.z() + std::sqrt(q));
      }
      if (iv.empty()) continue;
      std::sort(iv.begin(), iv.end());
      // ∫dz, ∫z dz, ∫z² dz over the union of the z-intervals.
      double len = 0.0, z1 = 0.0, z2 = 0.0, lo = iv[0].first, hi = iv[0].second;
      auto flush = [&] {
        len += hi - lo;
        z1 += (hi * hi - lo * lo) / 2.0;
        z2 += (hi * hi * hi - lo * lo * lo) / 3.0;
      };
      for (std::size_t k = 1; k < iv.size(); ++k) {
        if (iv[k].first > hi) {
          flush();
          lo = iv[k].first;
          hi = iv[k].second;
        } else {
          hi = std::max(hi, iv[k].second);
        }
      }
      flush();
      v += len * da;
      m1 += Vector3d(x * len, y * len, z1) * da;
      m2(0, 0) += x * x * len * da;
      m2(1, 1) += y * y * len * da;
      m2(2, 2) += z2 * da;
      m2(0, 1) += x * y * len * da;
      m2(0, 2) += x * z1 * da;
      m2(1, 2) += y * z1 * da;
    }
  }
  m2(1, 0) = m2(0, 1);
  m2(2, 0) = m2(0, 2);
  m2(2, 1) = m2(1, 2);
  GridResult r;
  r.volume = v;
  r.centroid = m1 / v;
  const Matrix3d central = m2 - v * r.centroid * r.centroid.transpose();
  const Matrix3d inertia = central.trace() * Matrix3d::Identity() - central;
  r.principal = Eigen::SelfAdjointEigenSolver<Matrix3d>(inertia).eigenvalues();
  return r;
}

// The sphere list of a standard model, in its own (unrotated) construction frame.
std::vector<SphereSpec> standard_layout(int n, double ang) {
  std::vector<SphereSpec> s;
  if (n == 3) {
    const double rc = 2.0 * ang / std::sqrt(3.0);
    for (int k = 0; k < 3; ++k) {
      const double a = 2.0 * kPi * k / 3.0;
      s.push_back({Vector3d(rc * std::cos(a), rc * std::sin(a), 0.0), 1.0});
    }
  } else {  // 4: regular tetrahedron of edge 2·ang, built independently of the library (one vertex up)
    const double rc = 2.0 * ang * std::sqrt(3.0 / 8.0);  // circumradius
    s.push_back({Vector3d(0, 0, rc), 1.0});
    const double z = -rc / 3.0, rho = std::sqrt(rc * rc - z * z);
    for (int k = 0; k < 3; ++k) {
      const double a = 2.0 * kPi * k / 3.0;
      s.push_back({Vector3d(rho * std::cos(a), rho * std::sin(a), z), 1.0});
    }
  }
  return s;
}

std::string message_of(const ElementTemplate& t, double k) {
  try {
    dem::check_not_crossable(t, k);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

template <class F>
std::string thrown_message(F&& f) {
  try {
    f();
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

// ----- 2R against closed forms ----------------------------------------------------------------------

// Two unit spheres at ±a on x. Union = 2 balls - lens; lens of two unit balls at distance d:
// π(4 + d)(2 - d)²/12. As a solid of revolution about x, with y = x - a on the x >= 0 half:
// I_xx = 2 ∫ (π/2)(1-y²)² dy = π(8/15 + a - 2a³/3 + a⁵/5) and ∫x² dV = 2π ∫ (y+a)²(1-y²) dy,
// y from -a to 1 (overlapping case).
struct TwoSphereExact {
  double volume, ixx, iyy;
};

TwoSphereExact two_sphere_exact(double a) {
  if (a >= 1.0) {  // disjoint or tangent: two balls, parallel axis for I_yy
    return {2.0 * kSphereVolume, 2.0 * kSphereInertia, 2.0 * (kSphereInertia + kSphereVolume * a * a)};
  }
  const double d = 2.0 * a;
  const double lens = kPi * (4.0 + d) * (2.0 - d) * (2.0 - d) / 12.0;
  const double ixx = kPi * (8.0 / 15.0 + a - 2.0 * a * a * a / 3.0 + std::pow(a, 5) / 5.0);
  const auto prim = [a](double y) {  // antiderivative of (y+a)²(1-y²)
    return y * y * y / 3.0 - std::pow(y, 5) / 5.0 + a * y * y - a * std::pow(y, 4) / 2.0 + a * a * y -
           a * a * y * y * y / 3.0;
  };
  const double x2 = 2.0 * kPi * (prim(1.0) - prim(-a));
  return {2.0 * kSphereVolume - lens, ixx, x2 + 0.5 * ixx};  // ∫z² dV = I_xx/2 by symmetry
}

TEST(UnionMassProperties, TwoSpheresMatchLensFormula) {
  double worst = 0.0;
  for (double a : {1e-9, 1e-6, 0.05, 0.2, 0.35, 0.5, 0.7, 0.9, 0.99, 1.0 - 1e-9, 1.0, 1.2, 1.4, 3.0}) {
    const UnionMassProperties mp = dem::union_mass_properties({{Vector3d(a, 0, 0), 1.0}, {Vector3d(-a, 0, 0), 1.0}});
    const TwoSphereExact ex = two_sphere_exact(a);
    // Tolerance 1e-6 relative (the brief); the method is exact up to quadrature, so expect ~1e-14.
    EXPECT_LT(rel_err(mp.volume, ex.volume), 1e-6) << "a = " << a;
    EXPECT_LT(rel_err(mp.inertia(0, 0), ex.ixx), 1e-6) << "a = " << a;
    EXPECT_LT(rel_err(mp.inertia(1, 1), ex.iyy), 1e-6) << "a = " << a;
    EXPECT_LT(rel_err(mp.inertia(2, 2), ex.iyy), 1e-6) << "a = " << a;
    // Centroid at the origin, off-diagonal inertia zero: 1e-12 absolute (symmetry, round-off only).
    EXPECT_LT(mp.centroid.norm(), 1e-12) << "a = " << a;
    EXPECT_LT(std::abs(mp.inertia(0, 1)) + std::abs(mp.inertia(0, 2)) + std::abs(mp.inertia(1, 2)), 1e-12);
    worst = std::max({worst, rel_err(mp.volume, ex.volume), rel_err(mp.inertia(0, 0), ex.ixx),
                      rel_err(mp.inertia(1, 1), ex.iyy)});
  }
  std::printf("[2R] worst relative error vs closed form (volume, I_xx, I_yy): %.2e\n", worst);
}

// Arrangements the fuzzer found (tests/fuzz/known): the adaptive quadrature bisected for minutes
// where the integrand jumps densely; the interval budget keeps them to about a second. Their volume
// is still the lens formula's within 1e-9 (the budget costs ~1e-10).
TEST(UnionMassProperties, FuzzerFoundSlowCasesStayExact) {
  // Unequal spheres R = 0.1, r = 0.08, centres 0.05 apart: V = V_R + V_r - lens, lens =
  // π (R + r - d)² (d² + 2dr - 3r² + 2dR + 6rR - 3R²) / (12 d).
  const double R = 0.1, r = 0.08, d = 0.05;
  const UnionMassProperties mp =
      dem::union_mass_properties({{Vector3d(0.6, 0.5, 0.5), R}, {Vector3d(0.65, 0.5, 0.5), r}});
  const double lens = kPi * std::pow(R + r - d, 2) * (d * d + 2 * d * r - 3 * r * r + 2 * d * R + 6 * r * R - 3 * R * R) /
                      (12.0 * d);
  const double exact = 4.0 / 3.0 * kPi * (R * R * R + r * r * r) - lens;
  EXPECT_LT(rel_err(mp.volume, exact), 1e-9);
  // The standard 2R template at ang 0.137: two unit spheres, the same closed form as above.
  const ElementTemplate t = ElementTemplate::standard(2, 0.137);
  ASSERT_EQ(t.sphere_count(), 2);
  const double a = 0.5 * (t.spheres()[0].offset - t.spheres()[1].offset).norm() / t.spheres()[0].radius;
  const double unit = std::pow(t.spheres()[0].radius, 3);
  EXPECT_LT(rel_err(t.volume() / unit, two_sphere_exact(a).volume), 1e-9) << "a = " << a;
}

TEST(UnionMassProperties, GridReferenceAgreesWithClosedForm) {
  // Calibrates the reference used below: on 2R it must be well inside 0.1% (tolerance 2e-4 relative).
  for (double a : {0.3, 0.8}) {
    const std::vector<SphereSpec> s = {{Vector3d(a, 0, 0), 1.0}, {Vector3d(-a, 0, 0), 1.0}};
    const GridResult g = grid_integration(s, 1200);
    const TwoSphereExact ex = two_sphere_exact(a);
    EXPECT_LT(rel_err(g.volume, ex.volume), 2e-4);
    EXPECT_LT(rel_err(g.principal(0), ex.ixx), 2e-4);
    EXPECT_LT(rel_err(g.principal(2), ex.iyy), 2e-4);
    std::printf("[grid calibration] 2R a=%.1f grid error: V %.2e, Ixx %.2e, Iyy %.2e\n", a,
                rel_err(g.volume, ex.volume), rel_err(g.principal(0), ex.ixx), rel_err(g.principal(2), ex.iyy));
  }
}

// ----- 3R, 4R and irregular clusters against the independent grid -----------------------------------

void expect_matches_grid(const ElementTemplate& t, const std::vector<SphereSpec>& layout, const std::string& label) {
  const GridResult g = grid_integration(layout, 1600);
  const double ev = rel_err(t.volume(), g.volume);
  double ei = 0.0;
  for (int a = 0; a < 3; ++a) ei = std::max(ei, std::abs(t.principal_inertia()(a) - g.principal(a)) / g.principal(2));
  // Tolerance 0.1% relative (the brief); the grid alone is good to ~1e-5 (calibration above).
  EXPECT_LT(ev, 1e-3) << label;
  EXPECT_LT(ei, 1e-3) << label;
  std::printf("[%s] vs grid: volume %.2e, principal inertia %.2e (relative)\n", label.c_str(), ev, ei);
}

TEST(UnionMassProperties, ThreeAndFourSpheresMatchGrid) {
  for (int n : {3, 4}) {
    for (double ang : {0.3, 0.6, 1.0, 1.3}) {
      char label[32];
      std::snprintf(label, sizeof label, "%dR ang=%.1f", n, ang);
      expect_matches_grid(ElementTemplate::standard(n, ang), standard_layout(n, ang), label);
    }
  }
}

TEST(UnionMassProperties, UnequalRadiiClusterMatchesGrid) {
  // Five overlapping spheres of different radii, no symmetry: many caps and cap-boundary crossings.
  const std::vector<SphereSpec> s = {{Vector3d(0.0, 0.0, 0.0), 1.0},
                                     {Vector3d(0.9, 0.3, -0.2), 0.7},
                                     {Vector3d(-0.5, 0.8, 0.4), 0.8},
                                     {Vector3d(0.2, -0.6, 0.9), 0.6},
                                     {Vector3d(0.5, 0.6, 0.5), 0.5}};
  expect_matches_grid(ElementTemplate::custom("cluster", s), s, "cluster5");
}

TEST(UnionMassProperties, DegenerateArrangements) {
  // (a) A sphere hidden by the union of six others but by none alone: adds exactly nothing (1e-12).
  std::vector<SphereSpec> shell;
  for (int a = 0; a < 3; ++a)
    for (double sgn : {-1.0, 1.0}) shell.push_back({sgn * 0.6 * Vector3d::Unit(a), 1.0});
  std::vector<SphereSpec> with_core = shell;
  with_core.push_back({Vector3d::Zero(), 0.5});
  EXPECT_NEAR(dem::union_mass_properties(with_core).volume, dem::union_mass_properties(shell).volume, 1e-12);
  expect_matches_grid(ElementTemplate::custom("shell6", shell), shell, "shell6");
  // (b) Two neighbours cutting the same circle out of the first sphere (a pencil of spheres), plus a
  // sphere just poking out of another one (by 1e-6 R): still within 0.1% of the grid.
  const std::vector<SphereSpec> pencil = {{Vector3d(0, 0, 0), 1.0},
                                          {Vector3d(1, 0, 0), 1.0},
                                          {Vector3d(2, 0, 0), std::sqrt(3.0)},
                                          {Vector3d(0, 0.5 + 1e-6, 0), 0.5}};
  expect_matches_grid(ElementTemplate::custom("pencil", pencil), pencil, "pencil");
}

TEST(UnionMassProperties, InvariantUnderRigidMotion) {
  // Moving the cluster changes every cap's position relative to the parametrisation poles and so the
  // whole breakpoint structure; agreement to 1e-11 relative shows the result is exact, not fitted.
  const std::vector<SphereSpec> s = {{Vector3d(0.0, 0.0, 0.0), 1.0},
                                     {Vector3d(0.9, 0.3, -0.2), 0.7},
                                     {Vector3d(-0.5, 0.8, 0.4), 0.8},
                                     {Vector3d(0.2, -0.6, 0.9), 0.6}};
  const UnionMassProperties ref = dem::union_mass_properties(s);
  const Vector3d ref_eig = Eigen::SelfAdjointEigenSolver<Matrix3d>(ref.inertia).eigenvalues();
  const Matrix3d rot = (Eigen::AngleAxisd(0.7, Vector3d(1, 2, 3).normalized()) *
                        Eigen::AngleAxisd(2.1, Vector3d(-1, 0.5, 0.2).normalized()))
                           .toRotationMatrix();
  const Vector3d shift(3.0, -1.5, 0.25);
  std::vector<SphereSpec> moved;
  for (const SphereSpec& x : s) moved.push_back({rot * x.offset + shift, x.radius});
  const UnionMassProperties mp = dem::union_mass_properties(moved);
  const Vector3d eig = Eigen::SelfAdjointEigenSolver<Matrix3d>(mp.inertia).eigenvalues();
  EXPECT_LT(rel_err(mp.volume, ref.volume), 1e-11);
  EXPECT_LT((mp.centroid - (rot * ref.centroid + shift)).norm(), 1e-11);
  EXPECT_LT((eig - ref_eig).norm() / ref_eig.norm(), 1e-11);
  std::printf("[rigid motion] volume %.2e, inertia %.2e (relative change)\n", rel_err(mp.volume, ref.volume),
              (eig - ref_eig).norm() / ref_eig.norm());
}

// ----- degenerate inputs ------------------------------------------------------------------------------

TEST(ElementTemplate, ZeroAngularityIsOneSphere) {
  for (int n : {1, 2, 3, 4}) {
    const ElementTemplate t = ElementTemplate::standard(n, 0.0);
    EXPECT_EQ(t.sphere_count(), 1) << n;
    // 1e-12 relative: the exact full-sphere moments, no quadrature involved.
    EXPECT_NEAR(t.volume(), kSphereVolume, 1e-12 * kSphereVolume) << n;
    for (int a = 0; a < 3; ++a) EXPECT_NEAR(t.principal_inertia()(a), kSphereInertia, 1e-12 * kSphereInertia) << n;
    EXPECT_NEAR(t.bounding_radius(), 1.0, 1e-12);
    EXPECT_EQ(t.name(), std::to_string(n) + "R");
  }
}

TEST(ElementTemplate, ContainedAndDuplicateSpheresCountOnce) {
  const std::vector<SphereSpec> s = {{Vector3d(0, 0, 0), 1.0},
                                     {Vector3d(0.2, 0.1, 0), 0.5},  // inside the first
                                     {Vector3d(0, 0, 0), 1.0}};     // duplicate of the first
  const ElementTemplate t = ElementTemplate::custom("nested", s);
  EXPECT_EQ(t.sphere_count(), 1);
  // 1e-12 relative: a single sphere is exact.
  EXPECT_NEAR(t.volume(), kSphereVolume, 1e-12 * kSphereVolume);
  EXPECT_NEAR(dem::union_mass_properties(s).volume, kSphereVolume, 1e-12 * kSphereVolume);
  EXPECT_NEAR(t.principal_inertia()(0), kSphereInertia, 1e-12 * kSphereInertia);
}

TEST(ElementTemplate, MassAndInertiaScaleWithRadiusAndDensity) {
  const ElementTemplate t = ElementTemplate::standard(3, 0.8);
  const double R = 2.5e-3, rho = 2650.0;  // [m], [kg/m^3]
  // Exact scaling laws up to round-off: 1e-14 relative.
  EXPECT_NEAR(t.mass(R, rho), rho * t.volume() * R * R * R, 1e-14 * t.mass(R, rho));
  EXPECT_NEAR(t.mass(2 * R, rho) / t.mass(R, rho), 8.0, 1e-13);
  EXPECT_NEAR(t.mass(R, 2 * rho) / t.mass(R, rho), 2.0, 1e-13);
  for (int a = 0; a < 3; ++a) {
    EXPECT_NEAR(t.inertia(2 * R, rho)(a) / t.inertia(R, rho)(a), 32.0, 1e-12);
    EXPECT_NEAR(t.inertia(R, rho)(a), rho * std::pow(R, 5) * t.principal_inertia()(a), 1e-14 * t.inertia(R, rho)(a));
  }
  // A single sphere of radius R: m = ρ 4/3 π R³, I = 2/5 m R² (1e-12 relative).
  const ElementTemplate one = ElementTemplate::standard(1, 0.0);
  const double m = rho * kSphereVolume * R * R * R;
  EXPECT_NEAR(one.mass(R, rho), m, 1e-12 * m);
  EXPECT_NEAR(one.inertia(R, rho)(0), 0.4 * m * R * R, 1e-12 * 0.4 * m * R * R);
}

// ----- principal frame ----------------------------------------------------------------------------------

TEST(ElementTemplate, SpheresAreInTheirPrincipalFrame) {
  const std::vector<SphereSpec> s = {{Vector3d(1.0, 2.0, 3.0), 1.0},
                                     {Vector3d(1.9, 2.3, 2.8), 0.7},
                                     {Vector3d(0.5, 2.8, 3.4), 0.8},
                                     {Vector3d(1.2, 1.4, 3.9), 0.6}};
  const ElementTemplate t = ElementTemplate::custom("skew", s);
  const UnionMassProperties mp = dem::union_mass_properties(t.spheres());
  // Centre of mass at the origin and diagonal inertia, 1e-12 (absolute, in R and R^5; values are O(1)).
  EXPECT_LT(mp.centroid.norm(), 1e-12);
  EXPECT_LT(std::abs(mp.inertia(0, 1)) + std::abs(mp.inertia(0, 2)) + std::abs(mp.inertia(1, 2)), 1e-12);
  for (int a = 0; a < 3; ++a) EXPECT_NEAR(mp.inertia(a, a), t.principal_inertia()(a), 1e-12);
  EXPECT_LE(t.principal_inertia()(0), t.principal_inertia()(1));
  EXPECT_LE(t.principal_inertia()(1), t.principal_inertia()(2));
  // Volume and pairwise distances are preserved (1e-12), and so is handedness: a rotation, not a
  // mirror image (the signed volume of the 4 centres keeps its sign and value).
  EXPECT_NEAR(t.volume(), dem::union_mass_properties(s).volume, 1e-12);
  const auto signed_volume = [](const std::vector<SphereSpec>& v) {
    return (v[1].offset - v[0].offset).cross(v[2].offset - v[0].offset).dot(v[3].offset - v[0].offset);
  };
  ASSERT_EQ(t.sphere_count(), 4);
  EXPECT_NEAR(signed_volume(t.spheres()), signed_volume(s), 1e-12);
  // The way back to the input frame (used to place clumps read from a packing):
  // input = input_centroid + principal_axes * body, with principal_axes a proper rotation (1e-12).
  const Matrix3d& axes = t.principal_axes();
  EXPECT_LT((axes.transpose() * axes - Matrix3d::Identity()).norm(), 1e-12);
  EXPECT_NEAR(axes.determinant(), 1.0, 1e-12);
  EXPECT_LT((t.input_centroid() - dem::union_mass_properties(s).centroid).norm(), 1e-12);
  for (std::size_t i = 0; i < s.size(); ++i) {
    const Vector3d back = t.input_centroid() + axes * t.spheres()[i].offset;
    EXPECT_LT((back - s[i].offset).norm(), 1e-12) << i;
    EXPECT_EQ(t.spheres()[i].radius, s[i].radius);
  }
  double bound = 0.0;
  for (const SphereSpec& x : t.spheres()) bound = std::max(bound, x.offset.norm() + x.radius);
  EXPECT_DOUBLE_EQ(t.bounding_radius(), bound);
}

TEST(ElementTemplate, StandardModelsGeometry) {
  // Neighbouring centres 2·ang apart (eq. 7), 1e-12 absolute in R.
  const double ang = 0.7;
  for (int n : {2, 3, 4}) {
    const ElementTemplate t = ElementTemplate::standard(n, ang);
    ASSERT_EQ(t.sphere_count(), n);
    for (int i = 0; i < n; ++i)
      for (int j = i + 1; j < n; ++j)
        EXPECT_NEAR((t.spheres()[i].offset - t.spheres()[j].offset).norm(), 2.0 * ang, 1e-12) << n;
    EXPECT_DOUBLE_EQ(t.angularity(), ang);
  }
  // 2R: the long axis is the axis of least inertia.
  const ElementTemplate t2 = ElementTemplate::standard(2, ang);
  EXPECT_NEAR(std::abs(t2.spheres()[0].offset.x()), ang, 1e-12);
  EXPECT_NEAR(t2.bounding_radius(), 1.0 + ang, 1e-12);
}

// ----- crossing check ---------------------------------------------------------------------------------------

// Closed-form limits at k = R_max/R_min (touching blocks), with the check's probe clearance of 0.5% of
// R_min: 2R ang <= 1 + 1.005/k; 3R and 4R ang <= (√3/2)(1 + 1.005/k) (the three dilated balls must
// share the triangle's centre).
double bound_2r(double k) { return 1.0 + 1.005 / k; }
double bound_3r(double k) { return std::sqrt(3.0) / 2.0 * (1.0 + 1.005 / k); }

TEST(CrossingCheck, RejectsWideTwoSphereElement) {
  const std::string msg = message_of(ElementTemplate::standard(2, 2.0), 2.0);
  ASSERT_FALSE(msg.empty());
  EXPECT_NE(msg.find("2R"), std::string::npos) << msg;
  EXPECT_NE(msg.find("ang"), std::string::npos) << msg;
  EXPECT_NE(msg.find("R_max/R_min"), std::string::npos) << msg;
  EXPECT_NE(msg.find("1.5"), std::string::npos) << msg;  // the stated bound
  std::printf("[crossing] %s\n", msg.c_str());
}

TEST(CrossingCheck, AcceptsPaperTwoSphereModel) {
  EXPECT_NO_THROW(dem::check_not_crossable(ElementTemplate::standard(2, 1.4), 2.0));  // paper, Table (2R)
}

// The paper's 3R ang = 1.3 with R_max/R_min = 2 (Table 2, Ticino sand). Its three spheres of radius
// R_max = 2 are 2·1.3·2 = 5.2 R_min apart, so the triangle's centre is 5.2/√3 = 3.0022 R_min from each
// centre, just over R_max + R_min = 3: an exact probe of radius R_min would pass with 0.0022 R_min to
// spare. The check demands a clearance of 0.5% R_min (see kProbeClearance), so the paper's model is
// accepted while anything with a real hole (1.31 here) is rejected.
TEST(CrossingCheck, AcceptsPaperThreeSphereModel) {
  EXPECT_NO_THROW(dem::check_not_crossable(ElementTemplate::standard(3, 1.3), 2.0));
  const std::string msg = message_of(ElementTemplate::standard(3, 1.31), 2.0);
  EXPECT_NE(msg.find("hole"), std::string::npos) << msg;
  EXPECT_NE(msg.find("1.301203"), std::string::npos) << msg;  // (√3/2)(1 + 1.005/2) = 1.301203
  std::printf("[crossing] %s\n", msg.c_str());
}

TEST(CrossingCheck, BoundsAreSharp) {
  // Just below (1 - 1e-6) accepted, just above (1 + 1e-6) rejected; the check's own slack is 1e-9.
  for (double k : {1.0, 1.5, 2.0, 3.0}) {
    EXPECT_NO_THROW(dem::check_not_crossable(ElementTemplate::standard(2, bound_2r(k) * (1 - 1e-6)), k)) << k;
    EXPECT_THROW(dem::check_not_crossable(ElementTemplate::standard(2, bound_2r(k) * (1 + 1e-6)), k),
                 std::invalid_argument)
        << k;
    for (int n : {3, 4}) {
      EXPECT_NO_THROW(dem::check_not_crossable(ElementTemplate::standard(n, bound_3r(k) * (1 - 1e-6)), k)) << n;
      const std::string msg = message_of(ElementTemplate::standard(n, bound_3r(k) * (1 + 1e-6)), k);
      EXPECT_NE(msg.find("hole"), std::string::npos) << n << " " << k << ": " << msg;
      EXPECT_NE(msg.find(std::to_string(n) + "R"), std::string::npos) << msg;
    }
  }
  // Exactly at the 2R limit the dilated balls touch: a probe of exactly the gap size cannot pass.
  EXPECT_NO_THROW(dem::check_not_crossable(ElementTemplate::standard(2, 1.5025), 2.0));
  // Beyond the edge limit 3R falls apart into separate spheres: a gap, with the model's bound stated.
  const std::string msg = message_of(ElementTemplate::standard(3, 1.6), 2.0);
  EXPECT_NE(msg.find("between its spheres"), std::string::npos) << msg;
  EXPECT_NE(msg.find("1.301203"), std::string::npos) << msg;
}

// max_uncrossable_angularity (the campaign planner's ang limit after a model switch) is the bound the
// check enforces: just below accepted, just above rejected, for every standard model and ratio.
TEST(CrossingCheck, MaxUncrossableAngularityIsTheCheckedBound) {
  for (double k : {1.0, 1.5, 2.0, 3.0}) {
    EXPECT_DOUBLE_EQ(dem::max_uncrossable_angularity(2, k), bound_2r(k)) << k;
    for (int n : {2, 3, 4}) {
      const double a = dem::max_uncrossable_angularity(n, k);
      EXPECT_NO_THROW(dem::check_not_crossable(ElementTemplate::standard(n, a * (1 - 1e-6)), k)) << n << " " << k;
      EXPECT_THROW(dem::check_not_crossable(ElementTemplate::standard(n, a * (1 + 1e-6)), k), std::invalid_argument)
          << n << " " << k;
    }
  }
  EXPECT_NEAR(dem::max_uncrossable_angularity(3, 2.0), 1.301203, 1e-6);
  EXPECT_EQ(dem::max_uncrossable_angularity(3, 2.0), dem::max_uncrossable_angularity(4, 2.0));
  EXPECT_TRUE(std::isinf(dem::max_uncrossable_angularity(1, 2.0)));
  EXPECT_THROW(dem::max_uncrossable_angularity(5, 2.0), std::invalid_argument);
  EXPECT_THROW(dem::max_uncrossable_angularity(3, 0.5), std::invalid_argument);
}

TEST(CrossingCheck, TetrahedronCavityIsNotAPassage) {
  // 4R between the tetrahedron limit √(2/3)(1+1.005/k) = 1.2268 and the face limit 1.3012 (k = 2): the
  // centre is an enclosed cavity, every face is closed, so nothing passes.
  EXPECT_NO_THROW(dem::check_not_crossable(ElementTemplate::standard(4, 1.26), 2.0));
}

TEST(CrossingCheck, SingleSphereAlwaysAccepted) {
  for (double k : {1.0, 2.0, 10.0, 1e6}) EXPECT_NO_THROW(dem::check_not_crossable(ElementTemplate::standard(1, 0), k));
  EXPECT_NO_THROW(dem::check_not_crossable(ElementTemplate::standard(3, 0.0), 5.0));  // collapsed
}

TEST(CrossingCheck, CustomRingHasAHole) {
  // Six unit spheres on a ring of radius 2.2, touching neighbours overlap: the ring's centre is a hole.
  std::vector<SphereSpec> ring;
  for (int k = 0; k < 6; ++k) ring.push_back({Vector3d(2.2 * std::cos(k * kPi / 3), 2.2 * std::sin(k * kPi / 3), 0), 1.0});
  const std::string msg = message_of(ElementTemplate::custom("ring6", ring), 1.0);
  EXPECT_NE(msg.find("ring6"), std::string::npos) << msg;
  EXPECT_NE(msg.find("hole"), std::string::npos) << msg;
  EXPECT_NE(msg.find("R_max/R_min"), std::string::npos) << msg;
  // Plug the hole with a central sphere: every triangle of the fan is filled, nothing passes.
  ring.push_back({Vector3d::Zero(), 1.3});
  EXPECT_NO_THROW(dem::check_not_crossable(ElementTemplate::custom("plugged", ring), 1.0));
}

// ----- bad input --------------------------------------------------------------------------------------------

TEST(ElementTemplate, BadInputNamesTheField) {
  EXPECT_NE(thrown_message([] { ElementTemplate::standard(5, 1.0); }).find("n_spheres = 5"), std::string::npos);
  EXPECT_NE(thrown_message([] { ElementTemplate::standard(0, 1.0); }).find("allowed 1..4"), std::string::npos);
  EXPECT_NE(thrown_message([] { ElementTemplate::standard(2, -1.0); }).find("ang = -1: allowed >= 0"),
            std::string::npos);
  EXPECT_NE(thrown_message([] { ElementTemplate::standard(2, std::nan("")); }).find("ang = nan"), std::string::npos);
  EXPECT_NE(thrown_message([] { ElementTemplate::standard(2, INFINITY); }).find("ang = inf"), std::string::npos);
  EXPECT_NE(thrown_message([] { ElementTemplate::custom("empty", {}); }).find("spheres"), std::string::npos);
  const std::string r = thrown_message([] { ElementTemplate::custom("t", {{Vector3d::Zero(), 1.0}, {Vector3d::Zero(), -2.0}}); });
  EXPECT_NE(r.find("spheres[1].radius = -2"), std::string::npos) << r;
  EXPECT_NE(thrown_message([] { ElementTemplate::custom("t", {{Vector3d::Zero(), 0.0}}); }).find("spheres[0].radius"),
            std::string::npos);
  EXPECT_NE(thrown_message([] { ElementTemplate::custom("t", {{Vector3d(0, NAN, 0), 1.0}}); }).find("spheres[0].offset"),
            std::string::npos);
  const ElementTemplate t = ElementTemplate::standard(2, 1.0);
  EXPECT_NE(thrown_message([&] { dem::check_not_crossable(t, 0.5); }).find("R_max/R_min = 0.5: allowed >= 1"),
            std::string::npos);
  EXPECT_NE(thrown_message([&] { dem::check_not_crossable(t, NAN); }).find("R_max/R_min"), std::string::npos);
  EXPECT_NE(thrown_message([&] { dem::check_not_crossable(t, INFINITY); }).find("R_max/R_min"), std::string::npos);
}

}  // namespace
