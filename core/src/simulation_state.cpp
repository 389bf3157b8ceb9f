// Simulation's checkpoint section (Simulation::save_state, load_state): every field that the next
// steps depend on, in a fixed binary layout (dem/checkpoint.hpp), checked on the way in.
#include <cstring>

#include "dem/checkpoint.hpp"
#include "dem/simulation.hpp"

namespace dem {

namespace {

constexpr std::uint32_t kSimTag = 0x53494d55;  // "SIMU"
constexpr std::uint32_t kSimEndTag = 0x454e4453;  // "ENDS"

static_assert(sizeof(Vec3) == 3 * sizeof(double) && sizeof(Quat) == 4 * sizeof(double) &&
              sizeof(PairReaction) == 7 * sizeof(double));

void write_vec3(BinaryWriter& w, const Eigen::Vector3d& v) {
  for (int a = 0; a < 3; ++a) w.f64(v[a]);
}
Eigen::Vector3d read_vec3(BinaryReader& r, const char* what) {
  Eigen::Vector3d v;
  for (int a = 0; a < 3; ++a) v[a] = r.f64(what);
  return v;
}

bool same_bits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }
template <class M>
bool same_bits(const M& a, const M& b) {
  return std::memcmp(a.data(), b.data(), sizeof(double) * a.size()) == 0;
}

void write_template(BinaryWriter& w, const ElementTemplate& t) {
  w.str(t.name());
  w.f64(t.angularity());
  w.u64(t.spheres().size());
  for (const SphereSpec& s : t.spheres()) {
    write_vec3(w, s.offset);
    w.f64(s.radius);
  }
  w.f64(t.volume());
  write_vec3(w, t.principal_inertia());
  w.f64(t.bounding_radius());
  write_vec3(w, t.input_centroid());
  for (int k = 0; k < 9; ++k) w.f64(t.principal_axes().data()[k]);
}

struct StoredTemplate {
  std::string name;
  double ang = 0.0;
  std::vector<SphereSpec> spheres;
  double volume = 0.0, bounding = 0.0;
  Eigen::Vector3d inertia, centroid;
  Eigen::Matrix3d axes;
};

StoredTemplate read_template(BinaryReader& r) {
  StoredTemplate t;
  t.name = r.str("template name");
  t.ang = r.f64("template angularity");
  const std::size_t n = r.count(4 * sizeof(double), "template spheres");
  for (std::size_t k = 0; k < n; ++k) {
    SphereSpec s;
    s.offset = read_vec3(r, "template sphere offset");
    s.radius = r.f64("template sphere radius");
    t.spheres.push_back(s);
  }
  t.volume = r.f64("template volume");
  t.inertia = read_vec3(r, "template inertia");
  t.bounding = r.f64("template bounding radius");
  t.centroid = read_vec3(r, "template centroid");
  for (int k = 0; k < 9; ++k) t.axes.data()[k] = r.f64("template axes");
  return t;
}

bool template_matches(const ElementTemplate& t, const StoredTemplate& s) {
  if (t.name() != s.name || !same_bits(t.angularity(), s.ang) || t.spheres().size() != s.spheres.size() ||
      !same_bits(t.volume(), s.volume) || !same_bits(t.principal_inertia(), s.inertia) ||
      !same_bits(t.bounding_radius(), s.bounding) || !same_bits(t.input_centroid(), s.centroid) ||
      !same_bits(t.principal_axes(), s.axes))
    return false;
  for (std::size_t k = 0; k < s.spheres.size(); ++k)
    if (!same_bits(t.spheres()[k].offset, s.spheres[k].offset) || !same_bits(t.spheres()[k].radius, s.spheres[k].radius))
      return false;
  return true;
}

// The template a stored definition describes, rebuilt the way it was built: standard "nR" models by
// ElementTemplate::standard, others from their spheres in the input frame.
ElementTemplate rebuild_template(const StoredTemplate& s) {
  try {
    if (s.name.size() == 2 && s.name[1] == 'R' && s.name[0] >= '1' && s.name[0] <= '4')
      return ElementTemplate::standard(s.name[0] - '0', s.ang);
    std::vector<SphereSpec> input;
    for (const SphereSpec& b : s.spheres) input.push_back(SphereSpec{s.centroid + s.axes * b.offset, b.radius});
    return ElementTemplate::custom(s.name, input);
  } catch (const std::invalid_argument& e) {
    throw CheckpointError(std::string("checkpoint corrupt: template ") + s.name + " cannot be rebuilt: " + e.what());
  }
}

void write_wall(BinaryWriter& w, const Wall& x) {
  w.i32(x.axis);
  w.i32(x.side);
  w.f64(x.position);
  w.f64(x.velocity);
  w.u8(static_cast<std::uint8_t>(x.mode));
  w.f64(x.target_stress);
  w.f64(x.max_speed);
  w.f64(x.gain);
  w.f64(x.integral_gain);
  w.f64(x.integral_speed);
  w.f64(x.force);
  w.f64(x.stiffness);
  w.i32(x.contacts);
  w.f64(x.stress);
}

Wall read_wall(BinaryReader& r) {
  Wall x;
  x.axis = r.i32("wall axis");
  x.side = r.i32("wall side");
  x.position = r.f64("wall position");
  x.velocity = r.f64("wall velocity");
  const std::uint8_t mode = r.u8("wall mode");
  BinaryReader::check(mode <= static_cast<std::uint8_t>(WallMode::Stress), "wall mode " + std::to_string(mode));
  x.mode = static_cast<WallMode>(mode);
  x.target_stress = r.f64("wall target stress");
  x.max_speed = r.f64("wall max speed");
  x.gain = r.f64("wall gain");
  x.integral_gain = r.f64("wall integral gain");
  x.integral_speed = r.f64("wall integral speed");
  x.force = r.f64("wall force");
  x.stiffness = r.f64("wall stiffness");
  x.contacts = r.i32("wall contacts");
  x.stress = r.f64("wall stress");
  return x;
}

}  // namespace

void Simulation::save_state(BinaryWriter& w) const {
  // About 300 bytes per element, 110 per sphere and 100 per listed pair: one allocation.
  w.reserve(w.size() + 4096 + 320 * position_.size() + 112 * sph_pos_.size() + 100 * pair_force_.size());
  w.u32(kSimTag);
  w.f64(material_.contact_modulus);
  w.f64(material_.stiffness_ratio);
  w.f64(material_.friction_deg);
  w.f64(material_.density);
  w.f64(material_.local_damping);
  w.f64(params_.contact_modulus);
  w.f64(params_.stiffness_ratio);
  w.f64(params_.friction);
  w.u64(templates_.size());
  for (const ElementTemplate& t : templates_) write_template(w, t);
  w.boolean(walls_.has_value());
  if (walls_)
    for (const Wall& x : walls_->walls()) write_wall(w, x);
  write_vec3(w, gravity_);
  w.f64(dt_);
  w.f64(skin_);
  w.f64(time_);
  w.i64(steps_);
  w.boolean(ready_);
  w.f64(disp_offset_ + max_disp_);  // the move since the Verlet build: the near list is rebuilt on load
  w.f64(max_growth_);
  // Elements.
  w.i32_vector(template_id_);
  w.i32_vector(element_id_);
  for (const auto* v : {&radius_, &mass_, &inv_mass_, &volume_, &growth_since_build_}) w.f64_vector(*v);
  for (const auto* v : {&inertia_, &inv_inertia_, &position_, &velocity_, &omega_, &ang_mom_, &force_, &torque_})
    w.f64_records(*v);
  w.f64_records(orientation_);
  w.f64_records(reference_orientation_);
  w.f64_records(path_orientation_);
  w.f64(rotation_path_sum_);
  w.u8_vector(prescribed_);
  w.u8_vector(isotropic_);
  w.i32_vector(sph_begin_);
  // Spheres.
  w.i32_vector(sph_elem_);
  w.f64_records(sph_body_);
  w.f64_vector(sph_radius_);
  w.f64_records(sph_pos_);
  w.f64_records(sph_vel_);
  w.f64_records(sph_omega_);
  nlist_.save_state(w);
  w.f64_records(pair_force_);
  w.u32(kSimEndTag);
}

void Simulation::load_state(BinaryReader& r) {
  BinaryReader::check(r.u32("simulation tag") == kSimTag, "simulation section missing");
  Simulation s(material_);  // built aside, then swapped in: *this is unchanged if anything throws
  s.threads_ = threads_;
  s.material_.contact_modulus = r.f64("material");
  s.material_.stiffness_ratio = r.f64("material");
  s.material_.friction_deg = r.f64("material");
  s.material_.density = r.f64("material");
  s.material_.local_damping = r.f64("material");
  try {
    s.material_.validate();
  } catch (const std::invalid_argument& e) {
    throw CheckpointError(std::string("checkpoint corrupt: material: ") + e.what());
  }
  s.params_.contact_modulus = r.f64("contact params");
  s.params_.stiffness_ratio = r.f64("contact params");
  s.params_.friction = r.f64("contact params");
  const std::size_t nt = r.count(1, "templates");
  BinaryReader::check(templates_.empty() || nt == templates_.size(),
                      "checkpoint has " + std::to_string(nt) + " templates, this simulation " +
                          std::to_string(templates_.size()));
  for (std::size_t k = 0; k < nt; ++k) {
    const StoredTemplate st = read_template(r);
    s.templates_.push_back(templates_.empty() ? rebuild_template(st) : templates_[k]);
    BinaryReader::check(template_matches(s.templates_.back(), st),
                        "template " + st.name + " differs from the one the checkpoint was taken with");
  }
  if (r.boolean("has walls")) {
    WallBox box(Vec3::Zero(), Vec3::Ones());
    for (int k = 0; k < 6; ++k) {
      box.walls()[k] = read_wall(r);
      BinaryReader::check(box.walls()[k].axis == k / 2 && box.walls()[k].side == k % 2, "wall order");
    }
    s.walls_ = box;
  }
  s.gravity_ = read_vec3(r, "gravity");
  s.dt_ = r.f64("dt");
  s.skin_ = r.f64("skin");
  s.time_ = r.f64("time");
  s.steps_ = r.i64("steps");
  s.ready_ = r.boolean("ready");
  s.max_disp_ = r.f64("max_disp");
  s.max_growth_ = r.f64("max_growth");
  s.template_id_ = r.i32_vector("template ids");
  s.element_id_ = r.i32_vector("element ids");
  for (auto* v : {&s.radius_, &s.mass_, &s.inv_mass_, &s.volume_, &s.growth_since_build_}) *v = r.f64_vector("element scalars");
  for (auto* v : {&s.inertia_, &s.inv_inertia_, &s.position_, &s.velocity_, &s.omega_, &s.ang_mom_, &s.force_,
                  &s.torque_})
    r.f64_records(*v, "element vectors");
  r.f64_records(s.orientation_, "orientations");
  r.f64_records(s.reference_orientation_, "reference orientations");
  r.f64_records(s.path_orientation_, "rotation path orientations");
  s.rotation_path_sum_ = r.f64("rotation path");
  s.prescribed_ = r.u8_vector("prescribed flags");
  s.isotropic_ = r.u8_vector("isotropic flags");
  s.sph_begin_ = r.i32_vector("sphere ranges");
  s.sph_elem_ = r.i32_vector("sphere elements");
  r.f64_records(s.sph_body_, "sphere offsets");
  s.sph_radius_ = r.f64_vector("sphere radii");
  r.f64_records(s.sph_pos_, "sphere positions");
  r.f64_records(s.sph_vel_, "sphere velocities");
  r.f64_records(s.sph_omega_, "sphere angular velocities");

  // Consistency: every array of the right size, every index in range.
  const std::size_t ne = s.template_id_.size(), ns = s.sph_elem_.size();
  bool ok = s.element_id_.size() == ne && s.prescribed_.size() == ne && s.isotropic_.size() == ne &&
            s.sph_begin_.size() == ne + 1 && s.sph_body_.size() == ns && s.sph_radius_.size() == ns &&
            s.sph_pos_.size() == ns && s.sph_vel_.size() == ns && s.sph_omega_.size() == ns &&
            s.orientation_.size() == ne && s.reference_orientation_.size() == ne &&
            s.path_orientation_.size() == ne && ns <= 2147483647u;
  for (const auto* v : {&s.radius_, &s.mass_, &s.inv_mass_, &s.volume_, &s.growth_since_build_}) ok = ok && v->size() == ne;
  for (const auto* v : {&s.inertia_, &s.inv_inertia_, &s.position_, &s.velocity_, &s.omega_, &s.ang_mom_, &s.force_,
                        &s.torque_})
    ok = ok && v->size() == ne;
  BinaryReader::check(ok, "simulation arrays of inconsistent sizes");
  ok = s.sph_begin_[0] == 0 && static_cast<std::size_t>(s.sph_begin_[ne]) == ns;
  for (std::size_t e = 0; ok && e < ne; ++e) {
    ok = s.template_id_[e] >= 0 && static_cast<std::size_t>(s.template_id_[e]) < nt &&
         s.sph_begin_[e + 1] - s.sph_begin_[e] == s.templates_[s.template_id_[e]].sphere_count();
    for (int k = s.sph_begin_[e]; ok && k < s.sph_begin_[e + 1]; ++k) ok = s.sph_elem_[k] == static_cast<int>(e);
  }
  BinaryReader::check(ok, "simulation element and sphere indices inconsistent");
  s.nlist_.load_state(r, static_cast<int>(ns));
  r.f64_records(s.pair_force_, "pair forces");
  BinaryReader::check(s.pair_force_.size() == static_cast<std::size_t>(s.nlist_.pair_count()) || !s.ready_,
                      "pair forces do not match the neighbor list");
  BinaryReader::check(r.u32("simulation end tag") == kSimEndTag, "simulation section end missing");

  s.centred_.assign(ne, 0);
  for (std::size_t e = 0; e < ne; ++e) s.set_centred(static_cast<int>(e));
  s.size_scratch_buffers();  // so that the next step does not allocate
  // The near list (and with it the chunks' first rows) is rebuilt by the first step.
  s.phase_times_ = phase_times_;
  *this = std::move(s);
}

}  // namespace dem
