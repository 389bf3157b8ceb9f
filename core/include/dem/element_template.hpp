#pragma once
// Element templates: the rigid shape of a clump of spheres, in units of the element radius R.
//
// A template is a list of spheres (offset, relative radius) expressed in its principal frame, centred
// on the centre of mass of the union of the spheres. Mass properties are those of the union (overlaps
// counted once), computed once per template for R = 1 and unit density, then scaled: volume and mass
// by R^3, inertia by R^5 (paper 2.2, DESIGN.md 3).
#include <Eigen/Core>
#include <string>
#include <vector>

namespace dem {

/// One sphere of a template. offset and radius are in units of the element radius R.
struct SphereSpec {
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();
  double radius = 1.0;
};

/// Mass properties of a union of spheres at unit density.
struct UnionMassProperties {
  double volume = 0.0;                                       ///< union volume [R^3]
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();        ///< centre of the union [R]
  Eigen::Matrix3d inertia = Eigen::Matrix3d::Zero();         ///< about the centroid, unit density [R^5]
};

/// Exact (to ~1e-10 relative) volume, centroid and inertia tensor of a union of spheres.
/// Spheres contained in another one, or coincident with it, are counted once.
UnionMassProperties union_mass_properties(const std::vector<SphereSpec>& spheres);

class ElementTemplate {
 public:
  /// The paper's standard models: n_spheres = 1 (1R), 2 (2R: +-ang on x), 3 (3R: equilateral
  /// triangle of side 2 ang in a plane), 4 (4R: regular tetrahedron of edge 2 ang); ang = d/(2R), eq. 7.
  /// ang = 0 collapses to one sphere. Throws std::invalid_argument naming the field for bad input.
  static ElementTemplate standard(int n_spheres, double ang);

  /// A user template: offsets and relative radii in units of R (any frame; it is re-centred and
  /// rotated to its principal axes). Throws std::invalid_argument for an empty list or bad radii.
  static ElementTemplate custom(const std::string& name, const std::vector<SphereSpec>& spheres);

  const std::string& name() const { return name_; }
  double angularity() const { return ang_; }   ///< ang for standard models, 0 for custom
  /// Spheres in the principal frame, centred on the centre of mass (duplicates removed).
  const std::vector<SphereSpec>& spheres() const { return spheres_; }
  int sphere_count() const { return static_cast<int>(spheres_.size()); }
  double volume() const { return volume_; }                          ///< union volume at R = 1
  const Eigen::Vector3d& principal_inertia() const { return inertia_; }  ///< R = 1, unit density
  /// Largest distance from the centre of mass to a sphere surface, in units of R.
  double bounding_radius() const { return bounding_radius_; }
  /// Where the spheres were given: centre of mass in the input coordinates [R], and the principal
  /// axes as columns in the input frame (a proper rotation), so input = centroid + axes * body.
  const Eigen::Vector3d& input_centroid() const { return input_centroid_; }
  const Eigen::Matrix3d& principal_axes() const { return principal_axes_; }

  /// Mass [kg] of an element of radius R [m] and density rho [kg/m^3].
  double mass(double R, double rho) const { return rho * volume_ * R * R * R; }
  /// Principal moments of inertia [kg m^2] for radius R [m] and density rho [kg/m^3].
  Eigen::Vector3d inertia(double R, double rho) const { return rho * R * R * R * R * R * inertia_; }

 private:
  ElementTemplate(std::string name, double ang, const std::vector<SphereSpec>& spheres);
  std::string name_;
  double ang_ = 0.0;
  std::vector<SphereSpec> spheres_;
  double volume_ = 0.0;
  Eigen::Vector3d inertia_ = Eigen::Vector3d::Zero();
  double bounding_radius_ = 1.0;
  Eigen::Vector3d input_centroid_ = Eigen::Vector3d::Zero();
  Eigen::Matrix3d principal_axes_ = Eigen::Matrix3d::Identity();
};

/// Paper 2.2: "elements can never cross each other". Throws std::invalid_argument (message names the
/// template, ang and R_max/R_min) if a sphere of the sample's smallest radius R_min could pass through
/// a gap or hole of an element of the largest radius R_max = rmax_over_rmin * R_min.
void check_not_crossable(const ElementTemplate& tmpl, double rmax_over_rmin);

/// The largest ang at which the standard model of n_spheres (1..4) is not crossable at R_max/R_min =
/// rmax_over_rmin (>= 1): the closed forms check_not_crossable reproduces, 1 + 1.005/k for 2R and
/// (sqrt(3)/2)(1 + 1.005/k) for 3R and 4R (1.005: the probe's 0.5 % clearance); +infinity for 1R.
/// Throws std::invalid_argument for another n_spheres or a bad ratio.
double max_uncrossable_angularity(int n_spheres, double rmax_over_rmin);

}  // namespace dem
