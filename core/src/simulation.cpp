#include "dem/simulation.hpp"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "validate.hpp"

namespace dem {

namespace {

// Elements per chunk of the deterministic reductions (wall forces, displacement): fixed, so partial
// sums are the same whatever the number of threads.
constexpr int kChunk = 64;

inline double sign(double x) { return x > 0.0 ? 1.0 : (x < 0.0 ? -1.0 : 0.0); }

// Cundall local non-viscous damping: each component of the force is reduced by lambda |F_k| against
// the direction of motion, so energy is dissipated in proportion to the force, not the velocity.
inline Vec3 local_damping(const Vec3& f, const Vec3& v, double lambda) {
  return Vec3(f[0] - lambda * std::abs(f[0]) * sign(v[0]), f[1] - lambda * std::abs(f[1]) * sign(v[1]),
              f[2] - lambda * std::abs(f[2]) * sign(v[2]));
}

inline bool is_isotropic(const Vec3& inertia) {
  return inertia.maxCoeff() - inertia.minCoeff() <= 1e-9 * inertia.maxCoeff();
}

}  // namespace

Simulation::Simulation(const Material& material) : material_(material) {
  material_.validate();
  params_.contact_modulus = material_.contact_modulus;
  params_.stiffness_ratio = material_.stiffness_ratio;
  params_.friction = material_.friction_coefficient();
}

int Simulation::add_template(const ElementTemplate& tmpl) {
  templates_.push_back(tmpl);
  return static_cast<int>(templates_.size()) - 1;
}

int Simulation::add_element(int tmpl, double radius, const Vec3& position, const Quat& orientation,
                            const Vec3& velocity, const Vec3& angular_velocity) {
  detail::require(tmpl >= 0 && tmpl < template_count(), "template id", tmpl,
                  "0.." + std::to_string(template_count() - 1));
  detail::require_positive("element radius [m]", radius);
  detail::require(position.allFinite(), "element position [m]", position.norm(), "finite");
  detail::require(velocity.allFinite(), "element velocity [m/s]", velocity.norm(), "finite");
  detail::require(angular_velocity.allFinite(), "element angular velocity [rad/s]", angular_velocity.norm(),
                  "finite");
  const int e = element_count();
  const ElementTemplate& t = templates_[tmpl];
  template_id_.push_back(tmpl);
  radius_.push_back(radius);
  mass_.push_back(0.0);
  inv_mass_.push_back(0.0);
  volume_.push_back(0.0);
  inertia_.push_back(Vec3::Zero());
  inv_inertia_.push_back(Vec3::Zero());
  isotropic_.push_back(is_isotropic(t.principal_inertia()) ? 1 : 0);
  position_.push_back(position);
  velocity_.push_back(velocity);
  omega_.push_back(angular_velocity);
  ang_mom_.push_back(Vec3::Zero());
  force_.push_back(Vec3::Zero());
  torque_.push_back(Vec3::Zero());
  orientation_.push_back(orientation.normalized());
  reference_orientation_.push_back(orientation_.back());
  prescribed_.push_back(0);
  for (int k = 0; k < t.sphere_count(); ++k) {
    sph_elem_.push_back(e);
    sph_body_.push_back(Vec3::Zero());
    sph_radius_.push_back(0.0);
    sph_pos_.push_back(position);
    sph_vel_.push_back(velocity);
    sph_omega_.push_back(angular_velocity);
  }
  sph_begin_.push_back(static_cast<int>(sph_elem_.size()));
  set_element_radius(e, radius);
  ready_ = false;  // the neighbor list must be rebuilt for the new spheres
  nlist_.clear();
  return e;
}

void Simulation::set_element_radius(int e, double radius) {
  detail::require_positive("element radius [m]", radius);
  const ElementTemplate& t = templates_[template_id_[e]];
  const double old_radius = radius_[e];
  radius_[e] = radius;
  mass_[e] = t.mass(radius, material_.density);
  inv_mass_[e] = 1.0 / mass_[e];
  volume_[e] = t.volume() * radius * radius * radius;
  inertia_[e] = t.inertia(radius, material_.density);
  inv_inertia_[e] = inertia_[e].cwiseInverse();
  for (int k = 0; k < t.sphere_count(); ++k) {
    const int s = sph_begin_[e] + k;
    sph_body_[s] = radius * t.spheres()[k].offset;
    sph_radius_[s] = radius * t.spheres()[k].radius;
  }
  // Growth eats into the Verlet skin like displacement does; so does moving sphere centres outward.
  if (radius > old_radius) max_growth_ = std::max(max_growth_, (radius - old_radius) * t.bounding_radius());
  update_rigid_body_derived(e);
  sync_spheres(e);
}

void Simulation::update_rigid_body_derived(int e) {
  // Angular momentum from the angular velocity: L = R I R^T omega.
  const Mat3 rot = orientation_[e].toRotationMatrix();
  ang_mom_[e] = rot * inertia_[e].cwiseProduct(rot.transpose() * omega_[e]);
}

void Simulation::set_walls(const WallBox& box) { walls_ = box; }

void Simulation::set_friction_deg(double phi_mu_deg) {
  Material m = material_;
  m.friction_deg = phi_mu_deg;
  m.validate();
  material_ = m;
  params_.friction = material_.friction_coefficient();
}

void Simulation::set_local_damping(double lambda) {
  Material m = material_;
  m.local_damping = lambda;
  m.validate();
  material_ = m;
}

void Simulation::set_time_step(double dt) {
  detail::require_positive("time step [s]", dt);
  dt_ = dt;
}

void Simulation::set_skin(double skin) {
  detail::require_positive("Verlet skin [m]", skin);
  skin_ = skin;
  nlist_.set_skin(skin);
  ready_ = false;
}

void Simulation::set_threads(int threads) {
  detail::require(threads >= 1 && threads <= 1024, "threads", threads, "1..1024");
  threads_ = threads;
}

void Simulation::set_velocity(int e, const Vec3& v) { velocity_[e] = v; sync_spheres(e); }

void Simulation::set_angular_velocity(int e, const Vec3& w) {
  omega_[e] = w;
  update_rigid_body_derived(e);
  sync_spheres(e);
}

void Simulation::set_prescribed(int e, bool prescribed) { prescribed_[e] = prescribed ? 1 : 0; }

double Simulation::stable_time_step(double safety) const {
  detail::require(std::isfinite(safety) && safety > 0.0 && safety <= 1.0, "time step safety", safety, "(0, 1]");
  double dt = std::numeric_limits<double>::infinity();
  for (int e = 0; e < element_count(); ++e) {
    const double kn = material_.contact_modulus * radius_[e];
    double lever = 0.0, reach = 0.0;
    for (int s = sph_begin_[e]; s < sph_begin_[e + 1]; ++s) {
      lever = std::max(lever, sph_body_[s].norm());
      reach = std::max(reach, sph_body_[s].norm() + sph_radius_[s]);
    }
    const double k_t = (sph_begin_[e + 1] - sph_begin_[e]) * kn;
    const double k_r = kn * (lever * lever + material_.stiffness_ratio * reach * reach);
    dt = std::min({dt, std::sqrt(mass_[e] / k_t), std::sqrt(inertia_[e].minCoeff() / k_r)});
  }
  return safety * dt;
}

void Simulation::sync_spheres(int e) {
  const Mat3 rot = orientation_[e].toRotationMatrix();
  const Vec3& x = position_[e];
  const Vec3& v = velocity_[e];
  const Vec3& w = omega_[e];
  for (int s = sph_begin_[e]; s < sph_begin_[e + 1]; ++s) {
    const Vec3 arm = rot * sph_body_[s];
    sph_pos_[s] = x + arm;
    sph_vel_[s] = v + w.cross(arm);
    sph_omega_[s] = w;
  }
}

void Simulation::prepare_first_step() {
  if (dt_ <= 0.0) dt_ = stable_time_step();
  if (skin_ <= 0.0 && sphere_count() > 0) {
    skin_ = 0.3 * *std::min_element(sph_radius_.begin(), sph_radius_.end());
    nlist_.set_skin(skin_);
  }
  for (int e = 0; e < element_count(); ++e) sync_spheres(e);
  max_disp_ = std::numeric_limits<double>::infinity();  // force a build
  ready_ = true;
}

void Simulation::step(int n) {
  if (!ready_) prepare_first_step();
  for (int k = 0; k < n; ++k) {
    if (nlist_.needs_rebuild(max_disp_ + max_growth_)) {
      nlist_.build(sph_pos_, sph_radius_, sph_elem_, threads_);
      pair_force_.resize(nlist_.pair_count());
      max_growth_ = 0.0;
    }
    compute_pair_forces();
    integrate_elements();
    if (walls_) {
      walls_->update_stresses();
      walls_->advance(dt_);
    }
    time_ += dt_;
    ++steps_;
  }
}

void Simulation::compute_pair_forces() {
  const int np = nlist_.pair_count();
  const int* pi = nlist_.pair_i().data();
  const int* pj = nlist_.partner().data();
  ContactHistory* hist = nlist_.history().data();
  PairForce* out = pair_force_.data();
  const ContactParams params = params_;
  const double dt = dt_;
#pragma omp parallel for schedule(static) num_threads(threads_)
  for (int p = 0; p < np; ++p) {
    const int i = pi[p], j = pj[p];
    if (!sphere_sphere_force(params, dt, sph_pos_[i], sph_pos_[j], sph_radius_[i], sph_radius_[j], sph_vel_[i],
                             sph_vel_[j], sph_omega_[i], sph_omega_[j], hist[p], out[p])) {
      out[p] = PairForce{};
    }
  }
}

void Simulation::rotate_free(int e) {
  // Free rotation over dt with the angular momentum L held fixed in the world frame, by the symmetric
  // splitting of Dullweber, Leimkuhler & McLachlan (1997): exact rotations about the body axes
  // x(dt/2) y(dt/2) z(dt) y(dt/2) x(dt/2). Symplectic and time-reversible: |L| and L are conserved
  // exactly and the energy error stays bounded, also for asymmetric tops.
  Quat& q = orientation_[e];
  const Vec3& inv_i = inv_inertia_[e];
  if (isotropic_[e]) {
    const Vec3 w = inv_i[0] * ang_mom_[e];
    const double angle = w.norm() * dt_;
    if (angle > 0.0) q = Quat(Eigen::AngleAxisd(angle, w / w.norm())) * q;
    q.normalize();
    return;
  }
  Vec3 lb = q.conjugate() * ang_mom_[e];  // body frame
  static constexpr int kAxis[5] = {0, 1, 2, 1, 0};
  static constexpr double kFraction[5] = {0.5, 0.5, 1.0, 0.5, 0.5};
  for (int m = 0; m < 5; ++m) {
    const int k = kAxis[m], a = (k + 1) % 3, b = (k + 2) % 3;
    const double phi = kFraction[m] * dt_ * lb[k] * inv_i[k];
    const double c = std::cos(phi), s = std::sin(phi);
    // The body turns by +phi about its axis k, so body-frame components of L turn by -phi.
    const double la = c * lb[a] + s * lb[b];
    const double lbb = -s * lb[a] + c * lb[b];
    lb[a] = la;
    lb[b] = lbb;
    Vec3 axis = Vec3::Zero();
    axis[k] = std::sin(0.5 * phi);
    q = q * Quat(std::cos(0.5 * phi), axis[0], axis[1], axis[2]);
  }
  q.normalize();
}

void Simulation::integrate_elements() {
  const int ne = element_count();
  const int nchunks = (ne + kChunk - 1) / kChunk;
  partial_.resize(nchunks);
  const int* row_start = nlist_.row_start().data();
  const int* col_start = nlist_.col_start().data();
  const int* col_pair = nlist_.col_pair().data();
  const PairForce* pf = pair_force_.data();
  const std::vector<Vec3>& ref = nlist_.reference_positions();
  const bool walls = walls_.has_value();
  double wlo[3] = {0, 0, 0}, whi[3] = {0, 0, 0};
  if (walls)
    for (int a = 0; a < 3; ++a) {
      wlo[a] = walls_->wall(a, 0).position;
      whi[a] = walls_->wall(a, 1).position;
    }
  const double ec = material_.contact_modulus;
  const double lambda = material_.local_damping;
  const double dt = dt_;

#pragma omp parallel for schedule(static) num_threads(threads_)
  for (int c = 0; c < nchunks; ++c) {
    WallPartial wp{};
    const int e_end = std::min(ne, (c + 1) * kChunk);
    for (int e = c * kChunk; e < e_end; ++e) {
      // 1. Resultant force and torque about the centre of mass, summed in a fixed order.
      Vec3 f = mass_[e] * gravity_;
      Vec3 t = Vec3::Zero();
      for (int s = sph_begin_[e]; s < sph_begin_[e + 1]; ++s) {
        Vec3 fs = Vec3::Zero(), ts = Vec3::Zero();
        for (int p = row_start[s]; p < row_start[s + 1]; ++p) {
          fs += pf[p].force;
          ts += pf[p].torque_i;
        }
        for (int k = col_start[s]; k < col_start[s + 1]; ++k) {
          const PairForce& q = pf[col_pair[k]];
          fs -= q.force;
          ts += q.torque_j;
        }
        if (walls) {
          const Vec3& x = sph_pos_[s];
          const double r = sph_radius_[s];
          for (int a = 0; a < 3; ++a) {
            const double flo = sphere_wall_force(ec, r, x[a] - wlo[a]);
            const double fhi = sphere_wall_force(ec, r, whi[a] - x[a]);
            if (flo > 0.0) {
              fs[a] += flo;
              wp.force[2 * a] += flo;
              wp.stiffness[2 * a] += wall_normal_stiffness(ec, r);
              ++wp.contacts[2 * a];
            }
            if (fhi > 0.0) {
              fs[a] -= fhi;
              wp.force[2 * a + 1] += fhi;
              wp.stiffness[2 * a + 1] += wall_normal_stiffness(ec, r);
              ++wp.contacts[2 * a + 1];
            }
          }
        }
        f += fs;
        t += ts + (sph_pos_[s] - position_[e]).cross(fs);
      }
      force_[e] = f;
      torque_[e] = t;

      // 2. Leapfrog: velocities at half steps, positions and orientations at full steps.
      if (!prescribed_[e]) {
        velocity_[e] += (dt * inv_mass_[e]) * local_damping(f, velocity_[e], lambda);
        ang_mom_[e] += dt * local_damping(t, omega_[e], lambda);
        position_[e] += dt * velocity_[e];
        rotate_free(e);
        const Quat& q = orientation_[e];
        omega_[e] = q * inv_inertia_[e].cwiseProduct(q.conjugate() * ang_mom_[e]);
      } else {
        position_[e] += dt * velocity_[e];
        const double angle = omega_[e].norm() * dt;
        if (angle > 0.0)
          orientation_[e] = (Quat(Eigen::AngleAxisd(angle, omega_[e] / omega_[e].norm())) * orientation_[e])
                                .normalized();
        update_rigid_body_derived(e);
      }

      // 3. Spheres follow their element; track the largest move since the last list build.
      sync_spheres(e);
      for (int s = sph_begin_[e]; s < sph_begin_[e + 1]; ++s)
        wp.max_disp2 = std::max(wp.max_disp2, (sph_pos_[s] - ref[s]).squaredNorm());
    }
    partial_[c] = wp;
  }

  double max_disp2 = 0.0;
  double force[6] = {0, 0, 0, 0, 0, 0}, stiffness[6] = {0, 0, 0, 0, 0, 0};
  int contacts[6] = {0, 0, 0, 0, 0, 0};
  for (const WallPartial& wp : partial_) {
    max_disp2 = std::max(max_disp2, wp.max_disp2);
    for (int w = 0; w < 6; ++w) {
      force[w] += wp.force[w];
      stiffness[w] += wp.stiffness[w];
      contacts[w] += wp.contacts[w];
    }
  }
  max_disp_ = std::sqrt(max_disp2);
  if (walls) {
    for (int w = 0; w < 6; ++w) {
      Wall& wall = walls_->walls()[w];
      wall.force = force[w];
      wall.stiffness = stiffness[w];
      wall.contacts = contacts[w];
    }
  }
}

// ---------------------------------------------------------------- observables

double Simulation::kinetic_energy() const {
  double ke = 0.0;
  for (int e = 0; e < element_count(); ++e)
    ke += 0.5 * mass_[e] * velocity_[e].squaredNorm() + 0.5 * omega_[e].dot(ang_mom_[e]);
  return ke;
}

Vec3 Simulation::linear_momentum() const {
  Vec3 p = Vec3::Zero();
  for (int e = 0; e < element_count(); ++e) p += mass_[e] * velocity_[e];
  return p;
}

Vec3 Simulation::angular_momentum() const {
  Vec3 l = Vec3::Zero();
  for (int e = 0; e < element_count(); ++e) l += position_[e].cross(mass_[e] * velocity_[e]) + ang_mom_[e];
  return l;
}

int Simulation::sphere_contact_count() const {
  int n = 0;
  for (const PairForce& p : pair_force_) n += p.normal_force > 0.0 ? 1 : 0;
  return n;
}

int Simulation::wall_contact_count() const {
  if (!walls_) return 0;
  int n = 0;
  for (const Wall& w : walls_->walls()) n += w.contacts;
  return n;
}

double Simulation::coordination_number() const {
  return element_count() > 0 ? 2.0 * sphere_contact_count() / element_count() : 0.0;
}

double Simulation::solid_volume() const {
  double v = 0.0;
  for (double ve : volume_) v += ve;
  return v;
}

double Simulation::porosity() const {
  if (!walls_) throw std::logic_error("porosity needs a wall box");
  return 1.0 - solid_volume() / walls_->volume();
}

double Simulation::unbalanced_force_ratio() const {
  if (element_count() == 0) return 0.0;
  double contact_sum = 0.0;
  long contacts = 0;
  for (const PairForce& p : pair_force_)
    if (p.normal_force > 0.0) {
      contact_sum += p.force.norm();
      ++contacts;
    }
  if (walls_) {
    for (const Wall& w : walls_->walls()) {
      contact_sum += w.force;
      contacts += w.contacts;
    }
  }
  if (contacts == 0 || contact_sum <= 0.0) return 0.0;
  double resultant_sum = 0.0;
  for (int e = 0; e < element_count(); ++e) resultant_sum += force_[e].norm();
  return (resultant_sum / element_count()) / (contact_sum / contacts);
}

void Simulation::set_rotation_reference() { reference_orientation_ = orientation_; }

double Simulation::element_rotation(int e) const {
  const Quat d = reference_orientation_[e].conjugate() * orientation_[e];
  return 2.0 * std::atan2(d.vec().norm(), std::abs(d.w()));
}

double Simulation::mean_rotation() const {
  if (element_count() == 0) return 0.0;
  double sum = 0.0;
  for (int e = 0; e < element_count(); ++e) sum += element_rotation(e);
  return sum / element_count();
}

}  // namespace dem
