#include "dem/simulation.hpp"

#include "dem/checkpoint.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <numbers>

#include "dem/thread_team.hpp"
#include "pair_kernel.hpp"
#include "rotation_kernel.hpp"
#include "clump_kernel.hpp"
#include "element_math.hpp"
#include "small_angle.hpp"
#include "sphere_kernel.hpp"
#include "validate.hpp"

namespace dem {

namespace {

// Elements per chunk of the deterministic reductions (wall forces, displacement): fixed, so partial
// sums are the same whatever the number of threads.
constexpr int kChunk = 64;

inline int chunk_count(int elements) { return (elements + kChunk - 1) / kChunk; }
// The first sphere of chunk c's elements; for c = chunk_count, one past the last sphere.
inline int chunk_first_sphere(const std::vector<int>& sph_begin, int c) {
  return sph_begin[std::min(static_cast<int>(sph_begin.size()) - 1, c * kChunk)];
}

// The per-element loops outside the step (for_chunk_ranges) run on the team only from this many
// elements: waking a sleeping team-mate costs tens of microseconds, and below it the loop is shorter
// than that. Measured (AMD EPYC family 26 model 2, 2 threads, 3R REFD bounds): 1.08x slower on the
// team at 1,000 elements, 1.25x faster at 8,000.
constexpr int kParallelLoopElements = 2048;

// The near list (dem/near_list.hpp): its margin as a fraction of the Verlet skin, and the steps
// without a radius change before it is used (REFD changes every radius at every step; a near list
// rebuilt at each would cost more than it saves).
constexpr double kNearMarginOfSkin = 0.1;
constexpr int kQuietStepsForNearList = 10;

// Cundall local non-viscous damping of each component (element_math.hpp).
inline Vec3 local_damping(const Vec3& f, const Vec3& v, double lambda) {
  return Vec3(element_math::damped(f[0], v[0], lambda), element_math::damped(f[1], v[1], lambda),
              element_math::damped(f[2], v[2], lambda));
}

// Rotation by the angle |w| dt about w, as a unit quaternion.
inline Quat rotation_quaternion(const Vec3& w, double dt) {
  const double rate = w.norm();
  if (rate == 0.0) return Quat::Identity();
  double c, s;
  small_angle::cos_sin(0.5 * rate * dt, c, s);
  const Vec3 v = (s / rate) * w;
  return Quat(c, v[0], v[1], v[2]);
}

// Products of unit quaternions drift from unit length only by round-off: one Newton step of
// 1/sqrt(|q|^2) about 1 brings them back without a sqrt or a division.
inline void renormalize(Quat& q) { q.coeffs() *= 0.5 * (3.0 - q.squaredNorm()); }

template <class T>
void permute(std::vector<T>& v, const std::vector<int>& order) {
  std::vector<T> out;
  out.reserve(v.size());
  for (int k : order) out.push_back(v[k]);
  v.swap(out);
}

// R v in the order of element_math::rotate.
inline Vec3 rotate(const Mat3& r, const Vec3& v) {
  double out[3];
  element_math::rotate(r, v[0], v[1], v[2], out);
  return Vec3(out[0], out[1], out[2]);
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
  element_id_.push_back(e);
  radius_.push_back(radius);
  growth_since_build_.push_back(0.0);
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
  path_orientation_.push_back(orientation_.back());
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
  centred_.push_back(0);
  set_element_radius(e, radius);
  set_centred(e);  // the offsets are set now (a radius scales them: zero stays zero)
  ready_ = false;  // the neighbor list must be rebuilt for the new spheres
  nlist_.clear();
  return e;
}

void Simulation::set_element_radius(int e, double radius) {
  detail::require_positive("element radius [m]", radius);
  max_growth_ = std::max(max_growth_, resize_element(e, radius));
  resized_ = true;
}

void Simulation::scale_element_radii(const std::vector<double>& base, double scale) {
  scale_element_radii(base, scale, nullptr);
}

void Simulation::scale_element_radii(const std::vector<double>& base, double scale, const MotionUpdate& motion) {
  const int ne = element_count();
  detail::require(base.size() == static_cast<std::size_t>(ne), "base radii count", base.size(),
                  "the element count " + std::to_string(ne));
  for (int e = 0; e < ne; ++e) detail::require_positive("element radius [m]", base[e] * scale);
  chunk_growth_.resize(chunk_count(ne));
  for_chunk_ranges([&](int c_begin, int c_end) {
    for (int c = c_begin; c < c_end; ++c) {
      double peak = 0.0;
      const int e_end = std::min(ne, (c + 1) * kChunk);
      for (int e = c * kChunk; e < e_end; ++e) {
        if (motion) motion(e, velocity_[e], omega_[e]);  // resize_element derives from the new motion
        peak = std::max(peak, resize_element(e, base[e] * scale));
      }
      chunk_growth_[c] = peak;
    }
  });
  // A maximum does not depend on the order it is taken in.
  for (double g : chunk_growth_) max_growth_ = std::max(max_growth_, g);
  resized_ = true;
}

void Simulation::for_element_ranges(const std::function<void(int begin, int end)>& body) {
  const int ne = element_count();
  for_chunk_ranges([&](int c_begin, int c_end) { body(c_begin * kChunk, std::min(ne, c_end * kChunk)); });
}

void Simulation::for_chunk_ranges(const std::function<void(int c_begin, int c_end)>& body) {
  const int ne = element_count();
  const int nchunks = chunk_count(ne);
  if (ne < kParallelLoopElements) {
    body(0, nchunks);
    return;
  }
  team_.get(threads_).run(nchunks, [&](int c_begin, int c_end, int) { body(c_begin, c_end); });
}

double Simulation::resize_element(int e, double radius) {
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
  // Growth eats into the Verlet skin like displacement does (surfaces and off-centre spheres move
  // outward): add it up per element since the last list build.
  growth_since_build_[e] += (radius - old_radius) * t.bounding_radius();
  const Mat3 rot = orientation_[e].toRotationMatrix();
  update_rigid_body_derived(e, rot);
  sync_spheres(e, rot);
  return growth_since_build_[e];
}

void Simulation::update_rigid_body_derived(int e) { update_rigid_body_derived(e, orientation_[e].toRotationMatrix()); }

void Simulation::update_rigid_body_derived(int e, const Mat3& rot) {
  // Angular momentum from the angular velocity: L = R I R^T omega.
  ang_mom_[e] = rotate(rot, inertia_[e].cwiseProduct(rot.transpose() * omega_[e]));
}

std::vector<int> Simulation::sort_elements_spatially() {
  const int ne = element_count();
  std::vector<int> order(ne);
  for (int e = 0; e < ne; ++e) order[e] = e;
  if (ne == 0) return order;
  // Cells of about two element diameters, visited z-major then y then x, like the list's cell loops.
  double reach = 0.0;
  Vec3 lo = position_[0], hi = position_[0];
  for (int e = 0; e < ne; ++e) {
    reach = std::max(reach, radius_[e] * templates_[template_id_[e]].bounding_radius());
    lo = lo.cwiseMin(position_[e]);
    hi = hi.cwiseMax(position_[e]);
  }
  const double cell = std::max(4.0 * reach, 1e-300);
  long dims[3];
  for (int a = 0; a < 3; ++a) dims[a] = std::min<long>(static_cast<long>((hi[a] - lo[a]) / cell) + 1, 1L << 20);
  std::vector<long> key(ne);
  for (int e = 0; e < ne; ++e) {
    long c[3];
    for (int a = 0; a < 3; ++a) c[a] = std::min(dims[a] - 1, static_cast<long>((position_[e][a] - lo[a]) / cell));
    key[e] = (c[2] * dims[1] + c[1]) * dims[0] + c[0];
  }
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return key[a] < key[b]; });

  for (auto* v : {&radius_, &growth_since_build_, &mass_, &inv_mass_, &volume_}) permute(*v, order);
  for (auto* v : {&inertia_, &inv_inertia_, &position_, &velocity_, &omega_, &ang_mom_, &force_, &torque_})
    permute(*v, order);
  for (auto* v : {&orientation_, &reference_orientation_, &path_orientation_}) permute(*v, order);
  for (auto* v : {&isotropic_, &prescribed_, &centred_}) permute(*v, order);
  permute(template_id_, order);
  permute(element_id_, order);

  // Spheres follow their elements, in the new order.
  std::vector<int> begin{0}, elem;
  std::vector<Vec3> body, pos, vel, omega;
  std::vector<double> radius;
  for (int e = 0; e < ne; ++e) {
    const int old = order[e];
    for (int s = sph_begin_[old]; s < sph_begin_[old + 1]; ++s) {
      elem.push_back(e);
      body.push_back(sph_body_[s]);
      radius.push_back(sph_radius_[s]);
      pos.push_back(sph_pos_[s]);
      vel.push_back(sph_vel_[s]);
      omega.push_back(sph_omega_[s]);
    }
    begin.push_back(static_cast<int>(elem.size()));
  }
  sph_begin_.swap(begin);
  sph_elem_.swap(elem);
  sph_body_.swap(body);
  sph_radius_.swap(radius);
  sph_pos_.swap(pos);
  sph_vel_.swap(vel);
  sph_omega_.swap(omega);
  nlist_.clear();
  pair_force_.clear();
  ready_ = false;
  return order;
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

void Simulation::set_contact_modulus(double contact_modulus) {
  Material m = material_;
  m.contact_modulus = contact_modulus;
  m.validate();
  // Without this the tangential forces would keep the old springs' values while the normal ones
  // jump by the ratio: a packing held by friction would lose its balance and rearrange.
  const double ratio = contact_modulus / material_.contact_modulus;
  for (ContactHistory& h : nlist_.history()) h.shear_force *= ratio;
  material_ = m;
  params_.contact_modulus = material_.contact_modulus;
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

void Simulation::set_motion(int e, const Vec3& v, const Vec3& w) {
  velocity_[e] = v;
  omega_[e] = w;
  const Mat3 rot = orientation_[e].toRotationMatrix();
  update_rigid_body_derived(e, rot);
  sync_spheres(e, rot);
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

bool Simulation::is_centred_sphere(int e) const { return centred_[e] != 0; }

void Simulation::set_centred(int e) {
  const int s0 = sph_begin_[e];
  centred_[e] = sph_begin_[e + 1] - s0 == 1 && sph_body_[s0].squaredNorm() == 0.0 ? 1 : 0;
}

void Simulation::sync_spheres(int e) {
  if (is_centred_sphere(e)) {
    sync_spheres(e, Mat3::Identity());
  } else {
    sync_spheres(e, orientation_[e].toRotationMatrix());
  }
}

void Simulation::sync_spheres(int e, const Mat3& rot) {
  const Vec3& x = position_[e];
  const Vec3& v = velocity_[e];
  const Vec3& w = omega_[e];
  const int s0 = sph_begin_[e];
  if (is_centred_sphere(e)) {  // no lever arm: the rotation does not matter
    sph_pos_[s0] = x;
    sph_vel_[s0] = v;
    sph_omega_[s0] = w;
    return;
  }
  for (int s = s0; s < sph_begin_[e + 1]; ++s) {
    const Vec3 arm = rotate(rot, sph_body_[s]);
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
  using Clock = std::chrono::steady_clock;
  const auto seconds = [](Clock::time_point a, Clock::time_point b) {
    return std::chrono::duration<double>(b - a).count();
  };
  if (!ready_) prepare_first_step();
  for (int k = 0; k < n; ++k) {
    const auto t0 = Clock::now();
    // Every sphere has moved at most disp_offset_ + max_disp_ since the Verlet build.
    if (nlist_.needs_rebuild(disp_offset_ + max_disp_ + max_growth_)) {
      nlist_.build(sph_pos_, sph_radius_, sph_elem_, team_.get(threads_));
      pair_force_.resize(nlist_.pair_count());
      size_scratch_buffers();
      near_.invalidate();
      disp_offset_ = 0.0, max_disp_ = 0.0;  // the moves start again from the new reference positions
      std::fill(growth_since_build_.begin(), growth_since_build_.end(), 0.0);
      max_growth_ = 0.0;
    }
    update_near_list();
    const auto t1 = Clock::now();
    forces_and_motion(phase_times_);
    const auto t2 = Clock::now();
    if (walls_) {
      walls_->update_stresses();
      walls_->advance(dt_);
    }
    const auto t3 = Clock::now();
    phase_times_.neighbor_build += seconds(t0, t1);
    phase_times_.walls += seconds(t2, t3);
    time_ += dt_;
    ++steps_;
  }
}

// Rows of the list per block of the contact law: a chunk is integrated right after the block that
// completes it, while its pairs' reactions are still in cache.
constexpr int kRowsPerBlock = 128;

void Simulation::update_near_list() {
  quiet_steps_ = resized_ ? 0 : std::min(quiet_steps_ + 1, kQuietStepsForNearList);
  resized_ = false;
  const bool use_margin = near_enabled_ && quiet_steps_ >= kQuietStepsForNearList;
  const bool kind_matches = near_.all() == !use_margin;
  if (kind_matches && !near_.needs_rebuild(max_disp_)) return;
  if (use_margin) {
    // Its reference positions restart the displacement count; how far they are from the Verlet
    // build's is kept, exactly, for the Verlet rebuild check.
    const std::vector<Vec3>& verlet_ref = nlist_.reference_positions();
    double d2 = 0.0;
    for (int s = 0; s < sphere_count(); ++s) d2 = std::max(d2, (sph_pos_[s] - verlet_ref[s]).squaredNorm());
    disp_offset_ = std::sqrt(d2);
    max_disp_ = 0.0;
    near_.build(nlist_, sph_pos_, sph_radius_, kNearMarginOfSkin * nlist_.skin(), pair_force_, nlist_.history());
  } else {
    // Every listed pair, measured from the Verlet build again: the move since is at most the move
    // up to the last near build plus the move since (the next step's element pass makes it exact).
    max_disp_ += disp_offset_;
    disp_offset_ = 0.0;
    near_.build_all(nlist_);
  }
  index_chunk_rows();
}

struct Simulation::ElementPass {
  const int* col_start;
  const int* col_round_pair;    // Simulation::col_round_pair_
  const int* col_round_sphere;  // Simulation::col_round_sphere_
  const PairReaction* pf;
  const Vec3* ref;
  bool walls;
  double wlo[3], whi[3];
  double ec, lambda, dt;
};

void Simulation::forces_and_motion(PhaseTimes& times) {
  // The contact law and the element pass, interleaved. An element can be integrated as soon as every
  // pair that touches its spheres has been computed: its own rows, and the rows of lower spheres in
  // which its spheres are partners (the half list has j > i). So the rows are walked in order, block
  // by block, and each chunk of elements is integrated right after the block that completes it,
  // while the reactions on its spheres (the column pairs, gathered from all over the pair array when
  // the two passes were separate) are still in cache.
  //
  // In parallel, each segment of chunks is a task, and the pairs that join two segments (a row in
  // one, its partner in a later one: the cross pairs) are the only coupling. A pair reads both
  // spheres' state, which must not move before it is computed, and both elements need its result.
  // So each segment computes its cross pairs first (a few percent of its pairs), keeping sphere i's
  // share aside, and signals; then it walks all its rows and chunks in order as above, adding those
  // shares to its top rows in list order. A later segment's chunks that are partners in those
  // pairs (its first chunks, near the cut in space) are integrated once the earlier segments have
  // signalled, which they do at their start; until then the walk goes on with the next rows. So
  // neither side leaves its order, and only the cross pairs' data crosses between the cores. Every
  // element is integrated from the same pair forces in the same order whichever thread runs it, and
  // the wall partials are per chunk, so results do not depend on the thread count. Only earlier
  // segments are ever waited for: the team claims tasks in order, so the wait always ends.
  using Clock = std::chrono::steady_clock;
  const auto seconds = [](Clock::time_point a, Clock::time_point b) {
    return std::chrono::duration<double>(b - a).count();
  };
  const int nchunks = chunk_count(element_count());
  partial_.resize(nchunks);
  ElementPass pass{near_.col_start().data(),
                   col_round_pair_.data(),
                   col_round_sphere_.data(),
                   pair_force_.data(),
                   near_.reference_positions().data(),
                   walls_.has_value(),
                   {0, 0, 0},
                   {0, 0, 0},
                   material_.contact_modulus,
                   material_.local_damping,
                   dt_};
  if (pass.walls)
    for (int a = 0; a < 3; ++a) {
      pass.wlo[a] = walls_->wall(a, 0).position;
      pass.whi[a] = walls_->wall(a, 1).position;
    }
  ThreadTeam& team = team_.get(threads_);
  const int segments = std::max(1, std::min(threads_, nchunks));
  plan_segments(segments);
  thread_pair_s_.assign(threads_, 0.0);
  thread_element_s_.assign(threads_, 0.0);

  const auto t0 = Clock::now();
  team.run(segments, [&](int g_begin, int g_end, int thread) {
    // Timed in locals: the per-thread slots share a cache line, written at every block.
    double pair_s = 0.0, element_s = 0.0;
    for (int g = g_begin; g < g_end; ++g) step_segment(g, pass, team, pair_s, element_s);
    thread_pair_s_[thread] += pair_s;
    thread_element_s_[thread] += element_s;
  });
  segment_rows_stale_ = false;
  reduce_chunk_partials();
  balance_segments();
  const auto t1 = Clock::now();

  double pair_s = 0.0, element_s = 0.0;
  for (int t = 0; t < threads_; ++t) {
    pair_s += thread_pair_s_[t];
    element_s += thread_element_s_[t];
  }
  const double pair_share = pair_s + element_s > 0.0 ? pair_s / (pair_s + element_s) : 1.0;
  times.pair_forces += pair_share * seconds(t0, t1);
  times.elements += (1.0 - pair_share) * seconds(t0, t1);
}

void Simulation::index_chunk_rows() {
  // The column pairs of sphere s are in ascending pair order, hence ascending row: the first is the
  // lowest row that has s as a partner.
  const int nchunks = chunk_count(element_count());
  const std::vector<int>& col_start = near_.col_start();
  const std::vector<int>& col_pair = near_.col_pair();
  const std::vector<int>& pair_i = nlist_.pair_i();
  segment_rows_stale_ = true;
  chunk_first_row_.assign(nchunks, 0);  // 0: incoming in every segment but the first
  if (!near_.valid()) return;  // no list yet: step() builds one first
  col_round_pair_.resize(col_pair.size());
  col_round_sphere_.resize(col_pair.size());
  for (int c = 0; c < nchunks; ++c) {
    const int s0 = chunk_first_sphere(sph_begin_, c), s1 = chunk_first_sphere(sph_begin_, c + 1);
    int first = s0;
    for (int s = s0; s < s1; ++s)
      if (col_start[s] < col_start[s + 1]) first = std::min(first, pair_i[col_pair[col_start[s]]]);
    chunk_first_row_[c] = first;
    int k = col_start[s0];
    for (int round = 0; k < col_start[s1]; ++round)
      for (int s = s0; s < s1; ++s)
        if (col_start[s] + round < col_start[s + 1]) {
          col_round_pair_[k] = col_pair[col_start[s] + round];
          col_round_sphere_[k++] = s;
        }
  }
}

void Simulation::plan_segments(int segments) {
  // Segments of whole chunks and, for each, its top row: every row of the segment with a partner in
  // a later segment is at or above the lowest chunk_first_row_ of the later chunks. A cut moves only
  // once balance_segments has put it 0.75 chunk away, so that it does not flip between two chunks
  // (each move lists the top rows again).
  const int nchunks = chunk_count(element_count());
  if (static_cast<int>(segment_cut_.size()) != segments + 1 || segment_cut_.back() != nchunks) {
    segment_cut_.resize(segments + 1);
    for (int g = 0; g <= segments; ++g) segment_cut_[g] = static_cast<double>(nchunks) * g / segments;
  }
  if (static_cast<int>(segment_start_.size()) != segments + 1 || segment_start_.back() != nchunks) {
    segment_start_.assign(segments + 1, -1);
    segment_rows_stale_ = true;
  }
  segment_top_row_.resize(segments);
  segment_rows_.resize(segments);
  segment_busy_s_.assign(segments, 0.0);
  segment_start_[0] = 0;
  for (int g = 1; g < segments; ++g) {  // at least one chunk each (segments <= nchunks)
    int start = segment_start_[g];
    if (start < 0 || std::abs(segment_cut_[g] - start) > 0.75) start = static_cast<int>(std::lround(segment_cut_[g]));
    start = std::clamp(start, segment_start_[g - 1] + 1, nchunks - (segments - g));
    if (start != segment_start_[g]) segment_rows_stale_ = true;
    segment_start_[g] = start;
  }
  segment_start_[segments] = nchunks;
  int later_first_row = chunk_first_sphere(sph_begin_, nchunks);
  for (int g = segments - 1; g >= 0; --g) {
    const int first_row = chunk_first_sphere(sph_begin_, segment_start_[g]);
    const int last_row = chunk_first_sphere(sph_begin_, segment_start_[g + 1]);
    segment_top_row_[g] = std::clamp(later_first_row, first_row, last_row);
    for (int c = segment_start_[g]; c < segment_start_[g + 1]; ++c)
      later_first_row = std::min(later_first_row, chunk_first_row_[c]);
  }
  if (segments > 1 && cross_torque_.size() != pair_force_.size()) cross_torque_.resize(pair_force_.size());
}

void Simulation::list_segment_rows(int g, int top, int last_row) {
  // Splits the top rows' pairs into the cross ones (partner at or past last_row) and the others. A
  // row's partners ascend, so its cross pairs are its last: the row sum takes the others, then them.
  SegmentRows& rows = segment_rows_[g];
  rows.cross.clear();
  rows.listed.clear();
  rows.cross_start.clear();
  rows.listed_start.clear();
  const int* row_start = near_.row_start().data();
  const int* slot = near_.pair().data();
  const int* partner = nlist_.partner().data();
  for (int i = top; i < last_row; ++i) {
    rows.cross_start.push_back(static_cast<int>(rows.cross.size()));
    rows.listed_start.push_back(static_cast<int>(rows.listed.size()));
    for (int q = row_start[i]; q < row_start[i + 1]; ++q) {
      const int p = slot[q];
      (partner[p] >= last_row ? rows.cross : rows.listed).push_back(p);
    }
  }
  rows.cross_start.push_back(static_cast<int>(rows.cross.size()));
  rows.listed_start.push_back(static_cast<int>(rows.listed.size()));
}

void Simulation::balance_segments() {
  // Segments of equal chunk counts are not equal work: the pairs per row vary, and the cross pairs
  // are computed by the earlier segment, apart from its walk, and read data the other thread wrote.
  // So each step moves the cuts a tenth of the way toward where this step's rates (chunks per busy
  // second) would have made every segment take the same time. A step slowed by one thread being
  // descheduled counts at most 2x, so one hiccup moves the cuts little. Where the cuts are never
  // changes a result (the thread count does not either).
  const int segments = static_cast<int>(segment_busy_s_.size());
  if (segments < 2) return;
  double total_s = 0.0;
  for (double t : segment_busy_s_) total_s += t;
  if (!(total_s > 0.0)) return;
  const double mean_s = total_s / segments;
  // Segment g would have taken mean_s at its width times this.
  const auto stretch = [&](int g) { return std::clamp(mean_s / std::max(segment_busy_s_[g], 1e-12), 0.5, 2.0); };
  double sum = 0.0;
  for (int g = 0; g < segments; ++g) sum += (segment_cut_[g + 1] - segment_cut_[g]) * stretch(g);
  const double scale = segment_cut_[segments] / sum;
  double cut = 0.0, old_previous = segment_cut_[0];
  for (int g = 1; g < segments; ++g) {
    const double old = segment_cut_[g];
    cut += (old - old_previous) * stretch(g - 1) * scale;
    old_previous = old;
    segment_cut_[g] = old + 0.1 * (cut - old);
  }
}

struct Simulation::SegmentWalk {
  int g;          // the segment
  int first_row;  // its rows [first_row, last_row)
  int top;        // its first row with a cross pair (last_row if none)
  int next;       // its next chunk to integrate, up to c1
  int c1;
  bool inputs_ready;  // every earlier segment has signalled: its cross pairs are done
  const ThreadTeam* team;
  double pair_s = 0.0, element_s = 0.0;
};

void Simulation::integrate_completed(SegmentWalk& walk, int b1, const ElementPass& pass) {
  for (; walk.next < walk.c1 && chunk_first_sphere(sph_begin_, walk.next + 1) <= b1; ++walk.next) {
    if (!walk.inputs_ready && chunk_first_row_[walk.next] < walk.first_row) {
      // An incoming chunk: it needs the earlier segments' cross pairs.
      bool ready = true;
      for (int h = 0; h < walk.g && ready; ++h) ready = walk.team->signalled(h);
      walk.inputs_ready = ready;
      if (!ready) return;
    }
    integrate_chunk(walk.next, pass);
  }
}

void Simulation::rows_and_chunks(SegmentWalk& walk, int i0, int i1, const ElementPass& pass) {
  using Clock = std::chrono::steady_clock;
  auto t = Clock::now();
  while (i0 < i1) {
    const int b1 = std::min(i1, (i0 / kRowsPerBlock + 1) * kRowsPerBlock);
    if (i0 >= walk.top) {  // the caller splits the walk there
      listed_pair_block(walk, i0, b1);
    } else {
      pair_block(i0, b1);
    }
    const auto t_pairs = Clock::now();
    walk.pair_s += std::chrono::duration<double>(t_pairs - t).count();
    const int before = walk.next;
    integrate_completed(walk, b1, pass);
    t = Clock::now();
    if (walk.next != before) walk.element_s += std::chrono::duration<double>(t - t_pairs).count();
    i0 = b1;
  }
}

void Simulation::step_segment(int g, const ElementPass& pass, ThreadTeam& team, double& pair_s, double& element_s) {
  using Clock = std::chrono::steady_clock;
  const auto t_begin = Clock::now();
  const int c0 = segment_start_[g], c1 = segment_start_[g + 1];
  const int last_row = chunk_first_sphere(sph_begin_, c1);
  SegmentWalk walk{g, chunk_first_sphere(sph_begin_, c0), segment_top_row_[g], c0, c1, g == 0, &team};
  // 1. The cross pairs, whose partners a later segment may move once this one has signalled.
  if (segment_rows_stale_) list_segment_rows(g, walk.top, last_row);
  const SegmentRows& rows = segment_rows_[g];
  if (!rows.cross.empty())
    kernel::active_pair_shares()(pair_args(), rows.cross.data(), static_cast<int>(rows.cross.size()),
                                 cross_torque_.data()->data());
  if (g + 1 < static_cast<int>(segment_top_row_.size())) team.signal(g);
  const auto t_cross = Clock::now();
  walk.pair_s += std::chrono::duration<double>(t_cross - t_begin).count();
  // 2. Every row in order, each chunk integrated after the block that completes it (an incoming
  // chunk once the earlier segments have signalled).
  rows_and_chunks(walk, walk.first_row, walk.top, pass);
  rows_and_chunks(walk, walk.top, last_row, pass);
  // 3. Chunks still waiting for an earlier segment's cross pairs (only if it has not signalled yet).
  if (!walk.inputs_ready && walk.next < c1) {
    for (int h = 0; h < g; ++h) team.wait_for_signal(h);
    walk.inputs_ready = true;
  }
  const auto t_waited = Clock::now();
  integrate_completed(walk, last_row, pass);
  walk.element_s += std::chrono::duration<double>(Clock::now() - t_waited).count();
  pair_s += walk.pair_s;
  element_s += walk.element_s;
  segment_busy_s_[g] = walk.pair_s + walk.element_s;
}

kernel::PairArgs Simulation::pair_args() {
  return kernel::PairArgs{near_.row_start().data(),
                          near_.pair().data(),
                          nlist_.pair_i().data(),
                          nlist_.partner().data(),
                          nlist_.history().data()->shear_force.data(),
                          pair_force_.data(),
                          sph_pos_.data()->data(),
                          sph_vel_.data()->data(),
                          sph_omega_.data()->data(),
                          sph_radius_.data(),
                          sphere_count(),
                          nlist_.pair_count(),
                          params_.contact_modulus,
                          params_.stiffness_ratio,
                          params_.friction,
                          dt_};
}

void Simulation::pair_block(int i0, int i1) {
  // The contact law over the rows' pairs, several at a time (the active SIMD target's loop,
  // pair_kernel.hpp): sphere j's reaction to the pair's slot, sphere i's share summed into its row.
  kernel::active_pair_rows()(pair_args(), i0, i1, row_force_.data()->data(), row_torque_.data()->data());
}

void Simulation::listed_pair_block(const SegmentWalk& walk, int i0, int i1) {
  const SegmentRows& rows = segment_rows_[walk.g];
  const int l0 = rows.listed_start[i0 - walk.top], l1 = rows.listed_start[i1 - walk.top];
  kernel::active_pair_rows_listed()(pair_args(), i0, i1, rows.listed.data() + l0, l1 - l0,
                                    row_force_.data()->data(), row_torque_.data()->data());
  // The cross pairs' shares after the row's other pairs, as the row's order has them: the same sum.
  for (int i = i0; i < i1; ++i)
    for (int k = rows.cross_start[i - walk.top]; k < rows.cross_start[i - walk.top + 1]; ++k) {
      const int p = rows.cross[k];
      row_force_[i] += pair_force_[p].force;
      row_torque_[i] += cross_torque_[p];
    }
}

void Simulation::rotate_free(int c) {
  // Free rotation over dt with the angular momentum L held fixed in the world frame. An element with
  // equal principal moments turns about L at the rate |L| / I, exactly. The others by the symmetric
  // splitting of Dullweber, Leimkuhler & McLachlan (1997): exact rotations about the body axes
  // x(dt/2) y(dt/2) z(dt) y(dt/2) x(dt/2). Symplectic and time-reversible: |L| and L are conserved
  // exactly and the energy error stays bounded, also for asymmetric tops. Those five rotations are a
  // long chain of dependent operations per element, so the chunk's asymmetric elements go through
  // them side by side, one vector lane each (rotation_kernel.hpp).
  // Elements with equal principal moments (spheres above all) turn about omega = L / I in lanes too
  // (kernel::SpinTile): one norm, a division and a quaternion product each, as costly as the rest of
  // a sphere's step when done one by one.
  const int e_end = std::min(element_count(), (c + 1) * kChunk);
  kernel::RotationTile tile;
  kernel::SpinTile spin;
  int lane_element[kernel::kRotationLanes], spin_element[kernel::kRotationLanes];
  static_assert(kernel::kRotationLanes == kChunk, "a tile holds one chunk");
  int n = 0, ns = 0;
  for (int e = c * kChunk; e < e_end; ++e) {
    if (prescribed_[e]) continue;
    const Quat& q = orientation_[e];
    const Vec3& inv_i = inv_inertia_[e];
    if (isotropic_[e]) {
      const Vec3 w = inv_i[0] * ang_mom_[e];
      for (int d = 0; d < 3; ++d) spin.w[d][ns] = w[d];
      for (int d = 0; d < 4; ++d) spin.q[d][ns] = q.coeffs()[d];
      spin_element[ns++] = e;
      continue;
    }
    const Vec3 lb = q.conjugate() * ang_mom_[e];  // body frame
    for (int d = 0; d < 3; ++d) {
      tile.l[d][n] = lb[d];
      tile.inv_i[d][n] = inv_i[d];
    }
    for (int d = 0; d < 4; ++d) tile.q[d][n] = q.coeffs()[d];
    lane_element[n++] = e;
  }
  if (ns > 0) {
    spin.n = ns;
    kernel::active_spin_rotations()(spin, dt_);
    for (int i = 0; i < ns; ++i)
      for (int d = 0; d < 4; ++d) orientation_[spin_element[i]].coeffs()[d] = spin.q[d][i];
  }
  if (n == 0) return;
  tile.n = n;
  kernel::active_free_rotations()(tile, dt_);
  for (int i = 0; i < n; ++i) {
    Quat& q = orientation_[lane_element[i]];
    for (int d = 0; d < 4; ++d) q.coeffs()[d] = tile.q[d][i];
    renormalize(q);
  }
}

[[gnu::always_inline]] inline bool Simulation::wall_force(const ElementPass& pass, const Vec3& x, double r, Vec3& fw,
                                                          WallPartial& wp) {
  // A sphere at least its radius from every wall touches none (r - gap > 0 exactly when gap < r):
  // most spheres, so one test instead of six overlaps. Skipping adds nothing to the sphere's force,
  // which is never -0 (a sum from +0), so the bits are the same.
  if (!pass.walls || std::min(std::min(std::min(x[0] - pass.wlo[0], pass.whi[0] - x[0]),
                                       std::min(x[1] - pass.wlo[1], pass.whi[1] - x[1])),
                              std::min(x[2] - pass.wlo[2], pass.whi[2] - x[2])) >= r)
    return false;
  for (int a = 0; a < 3; ++a) {
    const double flo = sphere_wall_force(pass.ec, r, x[a] - pass.wlo[a]);
    const double fhi = sphere_wall_force(pass.ec, r, pass.whi[a] - x[a]);
    if (flo > 0.0) {
      fw[a] += flo;
      wp.force[2 * a] += flo;
      wp.stiffness[2 * a] += wall_normal_stiffness(pass.ec, r);
      ++wp.contacts[2 * a];
    }
    if (fhi > 0.0) {
      fw[a] -= fhi;
      wp.force[2 * a + 1] += fhi;
      wp.stiffness[2 * a + 1] += wall_normal_stiffness(pass.ec, r);
      ++wp.contacts[2 * a + 1];
    }
  }
  return true;
}

int Simulation::sparse_wall_forces(const ElementPass& pass, int s0, int count, int* which, double* force,
                                   WallPartial& wp) {
  int walls = 0;
  for (int k = 0; k < count; ++k) {
    const int s = s0 + k;
    Vec3 fw = Vec3::Zero();
    if (!wall_force(pass, sph_pos_[s], sph_radius_[s], fw, wp)) continue;
    which[walls] = k;
    for (int d = 0; d < 3; ++d) force[3 * walls + d] = fw[d];
    ++walls;
  }
  return walls;
}

bool Simulation::free_sphere_chunk(int c) const {
  const int e_end = std::min(element_count(), (c + 1) * kChunk);
  unsigned char all = 1;  // no early exit: a chunk's 64 flags cost less than its branches
  for (int e = c * kChunk; e < e_end; ++e) all &= centred_[e] & isotropic_[e] & (prescribed_[e] ^ 1);
  return all != 0;
}

void Simulation::advance_sphere_chunk(int c, const ElementPass& pass, WallPartial& wp) {
  // The per-element code of integrate_chunk, for elements that are single centred spheres: each
  // element's sphere is its own index in the chunk's sphere run (one sphere each, in element order).
  const int e0 = c * kChunk, n = std::min(element_count(), (c + 1) * kChunk) - e0, s0 = sph_begin_[e0];
  static_assert(kChunk <= kernel::kSphereChunkMax, "a chunk fits the sphere kernel");
  int wall_element[kChunk];
  alignas(64) double wall[3 * kChunk];
  const int walls = sparse_wall_forces(pass, s0, n, wall_element, wall, wp);
  const kernel::SphereChunk chunk{n,
                                  row_force_[s0].data(),
                                  row_torque_[s0].data(),
                                  inv_inertia_[e0].data(),
                                  pass.ref[s0].data(),
                                  &mass_[e0],
                                  &inv_mass_[e0],
                                  gravity_.data(),
                                  walls,
                                  wall_element,
                                  wall,
                                  velocity_[e0].data(),
                                  ang_mom_[e0].data(),
                                  omega_[e0].data(),
                                  position_[e0].data(),
                                  orientation_[e0].coeffs().data(),
                                  force_[e0].data(),
                                  torque_[e0].data(),
                                  sph_pos_[s0].data(),
                                  sph_vel_[s0].data(),
                                  sph_omega_[s0].data()};
  wp.max_disp2 = std::max(wp.max_disp2, kernel::active_advance_spheres()(chunk, pass.dt, pass.lambda));
}

int Simulation::free_clump_chunk(int c) const {
  const int e0 = c * kChunk, e_end = std::min(element_count(), (c + 1) * kChunk);
  const int spheres = sph_begin_[e0 + 1] - sph_begin_[e0];
  if (spheres < 2 || spheres > kernel::kClumpMaxSpheres) return 0;
  // Whole chunk alike: one sphere count means the spheres are a regular run, spheres per element.
  if (sph_begin_[e_end] - sph_begin_[e0] != spheres * (e_end - e0)) return 0;
  unsigned char all = 1;
  for (int e = e0; e < e_end; ++e)
    all &= static_cast<unsigned char>(sph_begin_[e + 1] - sph_begin_[e] == spheres) & (isotropic_[e] ^ 1) &
           (prescribed_[e] ^ 1);
  return all != 0 ? spheres : 0;
}

void Simulation::advance_clump_chunk(int c, int spheres, const ElementPass& pass, WallPartial& wp) {
  // The chunk's spheres are one run, `spheres` per element in element order (free_clump_chunk), so
  // the kernel reads and writes the arrays in place; only the walls' forces, on the few spheres
  // near a wall, are gathered here.
  const int e0 = c * kChunk, n = std::min(element_count(), (c + 1) * kChunk) - e0, s0 = sph_begin_[e0];
  int wall_sphere[kernel::kClumpMaxSpheres * kChunk];
  alignas(64) double wall[3 * kernel::kClumpMaxSpheres * kChunk];
  const int walls = sparse_wall_forces(pass, s0, spheres * n, wall_sphere, wall, wp);
  kernel::ClumpChunk chunk;
  chunk.n = n;
  chunk.spheres = spheres;
  chunk.row_force = row_force_[s0].data();
  chunk.row_torque = row_torque_[s0].data();
  chunk.body = sph_body_[s0].data();
  chunk.ref = pass.ref[s0].data();
  chunk.sph_pos = sph_pos_[s0].data();
  chunk.sph_vel = sph_vel_[s0].data();
  chunk.sph_omega = sph_omega_[s0].data();
  chunk.wall_count = walls;
  chunk.wall_sphere = wall_sphere;
  chunk.wall_force = wall;
  chunk.mass = &mass_[e0];
  chunk.inv_mass = &inv_mass_[e0];
  chunk.inv_inertia = inv_inertia_[e0].data();
  chunk.gravity = gravity_.data();
  chunk.velocity = velocity_[e0].data();
  chunk.ang_mom = ang_mom_[e0].data();
  chunk.omega = omega_[e0].data();
  chunk.position = position_[e0].data();
  chunk.orientation = orientation_[e0].coeffs().data();
  chunk.force = force_[e0].data();
  chunk.torque = torque_[e0].data();
  wp.max_disp2 = std::max(wp.max_disp2, kernel::active_advance_clumps()(chunk, pass.dt, pass.lambda));
}

void Simulation::integrate_chunk(int c, const ElementPass& pass) {
  const int ne = element_count();
  WallPartial wp{};
  const int e_end = std::min(ne, (c + 1) * kChunk);
  // 0. The reactions of the pairs in which the chunk's spheres are partners, added to their row sums:
  //    one flat loop over the chunk's column entries in rounds (col_round_pair_), so no loop per
  //    sphere whose varying trip count (about 3) mispredicts, and no sum waits on the one before it.
  //    Each sphere's sum takes the same terms in the same order as a loop over its column: the same
  //    bits. The row sums are this chunk's own (its spheres'), so chunks on other threads never touch
  //    them. The pointers are copied to locals: stores through rf could alias pass's fields.
  {
    const int s0 = sph_begin_[c * kChunk], s1 = sph_begin_[e_end];
    Vec3* rf = row_force_.data();
    Vec3* rt = row_torque_.data();
    const int* round_sphere = pass.col_round_sphere;
    const int* round_pair = pass.col_round_pair;
    const PairReaction* pf = pass.pf;
    for (int k = pass.col_start[s0], k1 = pass.col_start[s1]; k < k1; ++k) {
      const int j = round_sphere[k];
      const PairReaction& q = pf[round_pair[k]];
      rf[j] -= q.force;
      rt[j] += q.torque_j;
    }
  }
  if (element_kernels_ && free_sphere_chunk(c)) {
    advance_sphere_chunk(c, pass, wp);
    partial_[c] = wp;
    return;
  }
  if (const int spheres = element_kernels_ ? free_clump_chunk(c) : 0) {
    advance_clump_chunk(c, spheres, pass, wp);
    partial_[c] = wp;
    return;
  }
  for (int e = c * kChunk; e < e_end; ++e) {
    // 1. Resultant force and torque about the centre of mass, summed in a fixed order.
    Vec3 f = mass_[e] * gravity_;
    Vec3 t = Vec3::Zero();
    const Vec3 com = position_[e];
    for (int s = sph_begin_[e]; s < sph_begin_[e + 1]; ++s) {
      Vec3 fs = row_force_[s], ts = row_torque_[s];
      const Vec3& x = sph_pos_[s];
      const double r = sph_radius_[s];
      Vec3 fw = Vec3::Zero();
      if (wall_force(pass, x, r, fw, wp)) fs += fw;
      f += fs;
      t += ts + (sph_pos_[s] - com).cross(fs);
    }
    force_[e] = f;
    torque_[e] = t;

    // 2. Leapfrog: velocities at half steps, positions and orientations at full steps.
    if (!prescribed_[e]) {
      velocity_[e] += (pass.dt * inv_mass_[e]) * local_damping(f, velocity_[e], pass.lambda);
      ang_mom_[e] += pass.dt * local_damping(t, omega_[e], pass.lambda);
      position_[e] += pass.dt * velocity_[e];
    } else {
      position_[e] += pass.dt * velocity_[e];
      orientation_[e] = (rotation_quaternion(omega_[e], pass.dt) * orientation_[e]).normalized();
    }
  }
  rotate_free(c);
  for (int e = c * kChunk; e < e_end; ++e) {
    // One rotation matrix serves the angular velocity and the spheres' positions.
    const bool centred = is_centred_sphere(e);
    const Mat3 rot = centred && isotropic_[e] ? Mat3::Identity() : orientation_[e].toRotationMatrix();
    if (prescribed_[e]) {
      update_rigid_body_derived(e, rot);
    } else if (isotropic_[e]) {
      omega_[e] = inv_inertia_[e][0] * ang_mom_[e];
    } else {
      omega_[e] = rotate(rot, inv_inertia_[e].cwiseProduct(rot.transpose() * ang_mom_[e]));
    }

    // 3. Spheres follow their element; track the largest move since the last list build.
    sync_spheres(e, rot);
    for (int s = sph_begin_[e]; s < sph_begin_[e + 1]; ++s)
      wp.max_disp2 = std::max(wp.max_disp2, (sph_pos_[s] - pass.ref[s]).squaredNorm());
  }
  partial_[c] = wp;
}

void Simulation::reduce_chunk_partials() {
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
  if (walls_) {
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
  for (const PairReaction& p : pair_force_) n += p.normal_force > 0.0 ? 1 : 0;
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

double Simulation::grain_diameter() const {
  if (element_count() == 0) return 0.0;
  double mass = 0.0;
  for (int e = 0; e < element_count(); ++e) mass += mass_[e];
  return std::cbrt(6.0 * (mass / element_count()) / (std::numbers::pi * material_.density));
}

double Simulation::unbalanced_force_ratio() const {
  if (element_count() == 0) return 0.0;
  double contact_sum = 0.0;
  long contacts = 0;
  for (const PairReaction& p : pair_force_)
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

namespace {
// Angle [rad] of the rotation that takes orientation `from` to `to`, in [0, pi].
double rotation_angle(const Quat& from, const Quat& to) {
  const Quat d = from.conjugate() * to;
  return 2.0 * std::atan2(d.vec().norm(), std::abs(d.w()));
}
}  // namespace

void Simulation::set_rotation_reference() {
  reference_orientation_ = orientation_;
  path_orientation_ = orientation_;
  rotation_path_sum_ = 0.0;
}

double Simulation::element_rotation(int e) const { return rotation_angle(reference_orientation_[e], orientation_[e]); }

void Simulation::accumulate_rotation_path() {
  for (int e = 0; e < element_count(); ++e) rotation_path_sum_ += rotation_angle(path_orientation_[e], orientation_[e]);
  path_orientation_ = orientation_;
}

double Simulation::mean_rotation_path() const {
  if (element_count() == 0) return 0.0;
  double sum = rotation_path_sum_;
  for (int e = 0; e < element_count(); ++e) sum += rotation_angle(path_orientation_[e], orientation_[e]);
  return sum / element_count();
}

double Simulation::mean_rotation() const {
  if (element_count() == 0) return 0.0;
  double sum = 0.0;
  for (int e = 0; e < element_count(); ++e) sum += element_rotation(e);
  return sum / element_count();
}

// ---------------------------------------------------------------- scratch

void Simulation::size_scratch_buffers() {
  row_force_.resize(sphere_count());
  row_torque_.resize(sphere_count());
  partial_.resize(chunk_count(element_count()));
}

}  // namespace dem
