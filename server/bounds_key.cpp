#include "bounds_key.hpp"

#include <cstdio>
#include <string_view>

namespace dem::server {
namespace {

class KeyWriter {
 public:
  void real(std::string_view name, double v) {
    if (v == 0.0) v = 0.0;  // -0 and 0 are the same input
    char buf[40];
    std::snprintf(buf, sizeof buf, "%.17g", v);
    field(name, buf);
  }
  void integer(std::string_view name, long long v) { field(name, std::to_string(v)); }
  void unsigned_integer(std::string_view name, unsigned long long v) { field(name, std::to_string(v)); }
  std::string take() { return std::move(text_); }

 private:
  void field(std::string_view name, std::string_view value) {
    if (!text_.empty()) text_ += ';';
    text_ += name;
    text_ += '=';
    text_ += value;
  }
  std::string text_;
};

}  // namespace

std::string bounds_key(const v1::JobSpec& spec) {
  KeyWriter k;
  k.integer("key_version", 1);
  const v1::Material& m = spec.material();
  k.real("material.contact_modulus_pa", m.contact_modulus_pa());
  k.real("material.stiffness_ratio", m.stiffness_ratio());
  k.real("material.friction_deg", m.friction_deg());
  k.real("material.density_kg_per_m3", m.density_kg_per_m3());
  k.real("material.local_damping", m.local_damping());
  const v1::SampleSpec& s = spec.sample();
  k.integer("sample.spheres_per_element", s.spheres_per_element());
  k.real("sample.angularity", s.angularity());
  k.integer("sample.elements", s.elements());
  k.real("sample.rmax_over_rmin", s.rmax_over_rmin());
  k.real("sample.box_volume_m3", s.box_volume_m3());
  k.unsigned_integer("sample.seed", s.seed());
  const v1::RefdParams& r = spec.refd();
  k.real("refd.sigma0_pa", r.sigma0_pa());
  k.real("refd.growth_rate", r.growth_rate());
  // Only when set, so that the keys of jobs without it (every cache entry before it) stay as they were.
  if (r.growth_inertial_number() != 0.0) k.real("refd.growth_inertial_number", r.growth_inertial_number());
  if (r.has_damping()) k.real("refd.damping", r.damping());
  if (r.has_frictionless_damping()) k.real("refd.frictionless_damping", r.frictionless_damping());
  if (r.max_stiffness_ratio() != 0.0) k.real("refd.max_stiffness_ratio", r.max_stiffness_ratio());
  if (r.fire_time_step_factor() != 0.0) k.real("refd.fire_time_step_factor", r.fire_time_step_factor());
  k.real("refd.unbalanced_max", r.unbalanced_max());
  k.real("refd.stress_tolerance", r.stress_tolerance());
  k.integer("refd.friction_steps", r.friction_steps());
  k.integer("refd.max_steps", r.max_steps());
  return k.take();
}

bool needs_bounds(const v1::JobSpec& spec) {
  return (spec.kind() == v1::JOB_KIND_SAMPLE || spec.kind() == v1::JOB_KIND_TRIAXIAL ||
          spec.kind() == v1::JOB_KIND_PREPARATION) &&
         !spec.has_bounds() && spec.packing().empty();
}

v1::JobSpec bounds_job_spec(const v1::JobSpec& spec) {
  v1::JobSpec b;
  b.set_kind(v1::JOB_KIND_POROSITY_BOUNDS);
  *b.mutable_material() = spec.material();
  *b.mutable_sample() = spec.sample();
  *b.mutable_refd() = spec.refd();
  return b;
}

std::string prepared_key(const v1::JobSpec& spec) {
  KeyWriter k;
  k.real("rd", spec.rd());
  return bounds_key(spec) + ";prepared_key_version=1;" + k.take();
}

bool shares_prepared_sample(const v1::JobSpec& spec) {
  return (spec.kind() == v1::JOB_KIND_SAMPLE || spec.kind() == v1::JOB_KIND_TRIAXIAL) && needs_bounds(spec) &&
         spec.prepared_sample_job() == 0;
}

v1::JobSpec preparation_job_spec(const v1::JobSpec& spec) {
  v1::JobSpec p = bounds_job_spec(spec);
  p.set_kind(v1::JOB_KIND_PREPARATION);
  p.set_rd(spec.rd());
  return p;
}

}  // namespace dem::server
