#include "dem/result_inputs.hpp"

#include <cstdio>

namespace dem {

void visit_preparation_inputs(const JobSpec& spec, InputSink& k) {
  const Material& m = spec.material;
  k.f64("material.contact_modulus_pa", m.contact_modulus);
  k.f64("material.stiffness_ratio", m.stiffness_ratio);
  k.f64("material.friction_deg", m.friction_deg);
  k.f64("material.density_kg_per_m3", m.density);
  k.f64("material.local_damping", m.local_damping);
  const SampleSpec& s = spec.sample;  // not threads: results do not depend on it
  k.i32("sample.spheres_per_element", s.spheres_per_element);
  k.f64("sample.angularity", s.angularity);
  k.i32("sample.elements", s.elements);
  k.f64("sample.rmax_over_rmin", s.rmax_over_rmin);
  k.f64("sample.box_volume_m3", s.box_volume);
  k.u64("sample.seed", s.seed);
  const RefdParams& f = spec.refd;  // not stall_steps: it reads the state only
  k.f64("refd.sigma0_pa", f.sigma0);
  k.f64("refd.growth_rate", f.growth_rate);
  k.f64("refd.unbalanced_max", f.unbalanced_max);
  k.f64("refd.stress_tolerance", f.stress_tolerance);
  k.optional_f64("refd.growth_inertial_number", f.growth_inertial_number, f.growth_inertial_number > 0.0);
  k.optional_f64("refd.damping", f.damping, f.damping != -1.0);
  k.optional_f64("refd.frictionless_damping", f.frictionless_damping, f.frictionless_damping != -1.0);
  k.optional_f64("refd.max_stiffness_ratio", f.max_stiffness_ratio, f.max_stiffness_ratio > 0.0);
  k.optional_f64("refd.fire_time_step_factor", f.fire_time_step_factor, f.fire_time_step_factor > 0.0);
  k.i32("refd.friction_steps", f.friction_steps);
  k.i64("refd.max_steps", f.max_steps);
}

void visit_prepared_inputs(const JobSpec& spec, InputSink& k) {
  visit_preparation_inputs(spec, k);
  k.f64("rd", spec.rd);
  k.optional_text("rd_at", rd_at_name(spec.rd_at), spec.rd_at != RdAt::Preparation);
}

namespace {

/// "name=value;..." with doubles as %.17g (round trip) and -0 as 0 (the same input).
class KeyText final : public InputSink {
 public:
  KeyText() { field("key_version", "2"); }
  void f64(const char* name, double v) override {
    if (v == 0.0) v = 0.0;
    char buf[40];
    std::snprintf(buf, sizeof buf, "%.17g", v);
    field(name, buf);
  }
  void i32(const char* name, std::int32_t v) override { field(name, std::to_string(v)); }
  void i64(const char* name, std::int64_t v) override { field(name, std::to_string(v)); }
  void u64(const char* name, std::uint64_t v) override { field(name, std::to_string(v)); }
  void optional_f64(const char* name, double v, bool present) override {
    if (present) f64(name, v);
  }
  void optional_text(const char* name, const char* v, bool present) override {
    if (present) field(name, v);
  }
  std::string take() { return std::move(text_); }

 private:
  void field(const char* name, const std::string& value) {
    if (!text_.empty()) text_ += ';';
    text_ += name;
    text_ += '=';
    text_ += value;
  }
  std::string text_;
};

}  // namespace

std::string preparation_key(const JobSpec& spec) {
  KeyText k;
  visit_preparation_inputs(spec, k);
  return k.take();
}

std::string prepared_key(const JobSpec& spec) {
  KeyText k;
  visit_prepared_inputs(spec, k);
  return k.take();
}

}  // namespace dem
