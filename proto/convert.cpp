#include "convert.hpp"

#include <stdexcept>
#include <string>

#include "dem/input_error.hpp"

namespace dem::wire {

v1::JobKind to_proto(JobKind kind) {
  switch (kind) {
    case JobKind::PorosityBounds: return v1::JOB_KIND_POROSITY_BOUNDS;
    case JobKind::Sample: return v1::JOB_KIND_SAMPLE;
    case JobKind::Triaxial: return v1::JOB_KIND_TRIAXIAL;
    case JobKind::Preparation: return v1::JOB_KIND_PREPARATION;
  }
  return v1::JOB_KIND_UNSPECIFIED;
}

JobKind from_proto(v1::JobKind kind) {
  switch (kind) {
    case v1::JOB_KIND_POROSITY_BOUNDS: return JobKind::PorosityBounds;
    case v1::JOB_KIND_SAMPLE: return JobKind::Sample;
    case v1::JOB_KIND_TRIAXIAL: return JobKind::Triaxial;
    case v1::JOB_KIND_PREPARATION: return JobKind::Preparation;
    default: break;
  }
  throw std::invalid_argument("kind = " + std::to_string(static_cast<int>(kind)) +
                              ": allowed POROSITY_BOUNDS (1), SAMPLE (2), TRIAXIAL (3), PREPARATION (4)");
}

v1::RdAt to_proto(RdAt at) { return at == RdAt::Sigma3 ? v1::RD_AT_SIGMA3 : v1::RD_AT_PREPARATION; }

RdAt from_proto(v1::RdAt at) {
  switch (at) {
    case v1::RD_AT_PREPARATION: return RdAt::Preparation;
    case v1::RD_AT_SIGMA3: return RdAt::Sigma3;
    default: break;
  }
  throw InputError("rd_at", std::to_string(static_cast<int>(at)), "RD_AT_PREPARATION (0), RD_AT_SIGMA3 (1)");
}

v1::RdAttempt to_proto(const RdAttempt& a) {
  v1::RdAttempt w;
  w.set_target_rd(a.target_rd);
  w.set_rd_prepared(a.rd_prepared);
  w.set_rd_at_sigma3(a.rd_at_sigma3);
  w.set_steps(a.steps);
  return w;
}

const char* state_name(v1::JobState state) {
  switch (state) {
    case v1::JOB_STATE_WAITING: return "waiting";
    case v1::JOB_STATE_QUEUED: return "queued";
    case v1::JOB_STATE_RUNNING: return "running";
    case v1::JOB_STATE_SUCCEEDED: return "succeeded";
    case v1::JOB_STATE_FAILED: return "failed";
    case v1::JOB_STATE_CANCELLED: return "cancelled";
    default: return "unspecified";
  }
}

const char* state_name(v1::CampaignState state) {
  switch (state) {
    case v1::CAMPAIGN_STATE_RUNNING: return "running";
    case v1::CAMPAIGN_STATE_SUCCEEDED: return "succeeded";
    case v1::CAMPAIGN_STATE_FAILED: return "failed";
    case v1::CAMPAIGN_STATE_CANCELLED: return "cancelled";
    default: return "unspecified";
  }
}

v1::PorosityBounds to_proto(const PorosityBounds& b) {
  v1::PorosityBounds w;
  w.set_n_min(b.n_min);
  w.set_n_max(b.n_max);
  w.set_steps(b.steps);
  for (const RefdPoint& p : b.path) {
    v1::RefdPoint* q = w.add_path();
    q->set_friction_deg(p.friction_deg);
    q->set_porosity(p.porosity);
    q->set_coordination(p.coordination);
    q->set_mean_stress_pa(p.mean_stress);
    q->set_step(p.step);
  }
  return w;
}

PorosityBounds from_proto(const v1::PorosityBounds& w) {
  PorosityBounds b;
  b.n_min = w.n_min();
  b.n_max = w.n_max();
  b.steps = w.steps();
  for (const v1::RefdPoint& q : w.path()) {
    b.path.push_back({q.friction_deg(), q.porosity(), q.coordination(), q.mean_stress_pa(), static_cast<long>(q.step())});
  }
  return b;
}

v1::JobSpec to_proto(const JobSpec& s) {
  v1::JobSpec w;
  w.set_kind(to_proto(s.kind));
  v1::Material* m = w.mutable_material();
  m->set_contact_modulus_pa(s.material.contact_modulus);
  m->set_stiffness_ratio(s.material.stiffness_ratio);
  m->set_friction_deg(s.material.friction_deg);
  m->set_density_kg_per_m3(s.material.density);
  m->set_local_damping(s.material.local_damping);
  v1::SampleSpec* a = w.mutable_sample();
  a->set_spheres_per_element(s.sample.spheres_per_element);
  a->set_angularity(s.sample.angularity);
  a->set_elements(s.sample.elements);
  a->set_rmax_over_rmin(s.sample.rmax_over_rmin);
  a->set_box_volume_m3(s.sample.box_volume);
  a->set_seed(s.sample.seed);
  v1::RefdParams* r = w.mutable_refd();
  r->set_sigma0_pa(s.refd.sigma0);
  r->set_growth_rate(s.refd.growth_rate);
  r->set_growth_inertial_number(s.refd.growth_inertial_number);
  if (s.refd.damping != -1.0) r->set_damping(s.refd.damping);
  r->set_max_stiffness_ratio(s.refd.max_stiffness_ratio);
  if (s.refd.frictionless_damping != -1.0) r->set_frictionless_damping(s.refd.frictionless_damping);
  r->set_fire_time_step_factor(s.refd.fire_time_step_factor);
  r->set_unbalanced_max(s.refd.unbalanced_max);
  r->set_stress_tolerance(s.refd.stress_tolerance);
  r->set_friction_steps(s.refd.friction_steps);
  r->set_max_steps(s.refd.max_steps);
  w.set_rd(s.rd);
  w.set_rd_at(to_proto(s.rd_at));
  w.set_sigma3_pa(s.sigma3);
  if (s.bounds) *w.mutable_bounds() = to_proto(*s.bounds);
  w.set_bounds_given(s.bounds_given);
  v1::IsotropicParams* i = w.mutable_isotropic();
  i->set_tolerance(s.isotropic.tolerance);
  i->set_unbalanced_max(s.isotropic.unbalanced_max);
  i->set_max_steps(s.isotropic.max_steps);
  v1::TriaxialParams* t = w.mutable_triaxial();
  t->set_strain_rate_per_s(s.triaxial.strain_rate);
  t->set_inertial_number(s.triaxial.inertial_number);
  t->set_final_strain(s.triaxial.final_strain);
  t->set_sample_interval(s.triaxial.sample_interval);
  t->set_initial_sample_interval(s.triaxial.initial_sample_interval);
  for (const LoadCycle& c : s.triaxial.cycles) {
    v1::LoadCycle* wc = t->add_cycles();
    wc->set_at_strain(c.at_strain);
    wc->set_unload_to_fraction(c.unload_to_fraction);
  }
  t->set_servo_gain(s.triaxial.servo_gain);
  t->set_servo_integral_gain(s.triaxial.servo_integral_gain);
  for (double e : s.triaxial.snapshot_strains) t->add_snapshot_strains(e);
  w.set_packing(s.packing);
  w.set_packing_name(s.packing_name);
  return w;
}

JobSpec from_proto(const v1::JobSpec& w, int threads) {
  JobSpec s;
  s.kind = from_proto(w.kind());
  s.material.contact_modulus = w.material().contact_modulus_pa();
  s.material.stiffness_ratio = w.material().stiffness_ratio();
  s.material.friction_deg = w.material().friction_deg();
  s.material.density = w.material().density_kg_per_m3();
  s.material.local_damping = w.material().local_damping();
  s.sample.spheres_per_element = w.sample().spheres_per_element();
  s.sample.angularity = w.sample().angularity();
  s.sample.elements = w.sample().elements();
  s.sample.rmax_over_rmin = w.sample().rmax_over_rmin();
  s.sample.box_volume = w.sample().box_volume_m3();
  s.sample.seed = w.sample().seed();
  s.sample.threads = threads;
  s.refd.sigma0 = w.refd().sigma0_pa();
  s.refd.growth_rate = w.refd().growth_rate();
  s.refd.growth_inertial_number = w.refd().growth_inertial_number();
  s.refd.damping = w.refd().has_damping() ? w.refd().damping() : -1.0;
  s.refd.max_stiffness_ratio = w.refd().max_stiffness_ratio();
  s.refd.frictionless_damping = w.refd().has_frictionless_damping() ? w.refd().frictionless_damping() : -1.0;
  s.refd.fire_time_step_factor = w.refd().fire_time_step_factor();
  s.refd.unbalanced_max = w.refd().unbalanced_max();
  s.refd.stress_tolerance = w.refd().stress_tolerance();
  s.refd.friction_steps = w.refd().friction_steps();
  s.refd.max_steps = w.refd().max_steps();
  s.rd = w.rd();
  s.rd_at = from_proto(w.rd_at());
  s.sigma3 = w.sigma3_pa();
  if (w.has_bounds()) s.bounds = from_proto(w.bounds());
  s.bounds_given = w.bounds_given();
  s.isotropic.tolerance = w.isotropic().tolerance();
  s.isotropic.unbalanced_max = w.isotropic().unbalanced_max();
  s.isotropic.max_steps = w.isotropic().max_steps();
  const v1::TriaxialParams& t = w.triaxial();
  s.triaxial.strain_rate = t.strain_rate_per_s();
  s.triaxial.inertial_number = t.inertial_number();
  s.triaxial.final_strain = t.final_strain();
  s.triaxial.sample_interval = t.sample_interval();
  s.triaxial.initial_sample_interval = t.initial_sample_interval();
  for (const v1::LoadCycle& c : t.cycles()) s.triaxial.cycles.push_back({c.at_strain(), c.unload_to_fraction()});
  s.triaxial.servo_gain = t.servo_gain();
  s.triaxial.servo_integral_gain = t.servo_integral_gain();
  s.triaxial.snapshot_strains.assign(t.snapshot_strains().begin(), t.snapshot_strains().end());
  s.packing = w.packing();
  s.packing_name = w.packing_name();
  // The state itself comes from WorkerService.GetPreparedSample (the worker sets s.prepared_sample).
  if (w.prepared_sample_job() != 0)
    s.prepared_sample_source = "preparation job " + std::to_string(w.prepared_sample_job());
  return s;
}

v1::Snapshot to_proto(const TriaxialSnapshot& s, std::int64_t job_id) {
  v1::Snapshot w;
  w.set_job_id(job_id);
  w.set_index(s.index);
  w.set_eps1_target(s.eps1_target);
  w.set_eps1(s.eps1);
  w.set_step(s.step);
  w.set_time_s(s.time);
  w.set_particles_vtp(s.particles_vtp);
  w.set_walls_vtp(s.walls_vtp);
  return w;
}

v1::Sample to_proto(const TriaxialSample& s, long seq) {
  v1::Sample w;
  w.set_seq(seq);
  w.set_step(s.step);
  w.set_time_s(s.time);
  w.set_eps1(s.eps1);
  w.set_eps3(s.eps3);
  w.set_eps_v(s.eps_v);
  w.set_sigma1_pa(s.sigma1);
  w.set_sigma3_pa(s.sigma3);
  w.set_q_pa(s.q);
  w.set_p_pa(s.p);
  w.set_porosity(s.porosity);
  w.set_coordination(s.coordination);
  w.set_rotation_rad(s.rotation);
  w.set_unbalanced(s.unbalanced);
  return w;
}

TriaxialSample from_proto(const v1::Sample& w) {
  TriaxialSample s;
  s.step = static_cast<long>(w.step());
  s.time = w.time_s();
  s.eps1 = w.eps1();
  s.eps3 = w.eps3();
  s.eps_v = w.eps_v();
  s.sigma1 = w.sigma1_pa();
  s.sigma3 = w.sigma3_pa();
  s.q = w.q_pa();
  s.p = w.p_pa();
  s.porosity = w.porosity();
  s.coordination = w.coordination();
  s.rotation = w.rotation_rad();
  s.unbalanced = w.unbalanced();
  return s;
}

v1::MacroParameters to_proto(const MacroParameters& m, double mean_rotation) {
  v1::MacroParameters w;
  w.set_e0_pa(m.E0);
  w.set_nu0(m.nu0);
  w.set_phi_peak_deg(m.phi_peak_deg);
  w.set_phi_c_deg(m.phi_c_deg);
  w.set_psi_deg(m.psi_deg);
  w.set_mean_rotation_rad(mean_rotation);
  return w;
}

MacroParameters from_proto(const v1::MacroParameters& w) {
  MacroParameters m;
  m.E0 = w.e0_pa();
  m.nu0 = w.nu0();
  m.phi_peak_deg = w.phi_peak_deg();
  m.phi_c_deg = w.phi_c_deg();
  m.psi_deg = w.psi_deg();
  return m;
}

v1::ParameterInterval to_proto(const calibration::StepInterval& i) {
  v1::ParameterInterval w;
  w.set_available(i.available);
  w.set_estimate(i.estimate);
  w.set_low(i.low);
  w.set_high(i.high);
  w.set_confidence(i.confidence);
  w.set_replicates(i.replicates);
  w.set_dof(i.dof);
  w.set_spread(i.spread);
  w.set_slope(i.slope);
  w.set_effective_replicates(i.effective_replicates);
  w.set_method(i.method);
  return w;
}

v1::ModelParameters to_proto(const calibration::Parameters& p) {
  v1::ModelParameters w;
  w.set_spheres_per_element(p.spheres_per_element);
  w.set_angularity(p.angularity);
  w.set_stiffness_ratio(p.stiffness_ratio);
  w.set_contact_modulus_pa(p.contact_modulus);
  w.set_friction_deg(p.friction_deg);
  return w;
}

calibration::Parameters from_proto(const v1::ModelParameters& w) {
  calibration::Parameters p;
  p.spheres_per_element = w.spheres_per_element();
  p.angularity = w.angularity();
  p.stiffness_ratio = w.stiffness_ratio();
  p.contact_modulus = w.contact_modulus_pa();
  p.friction_deg = w.friction_deg();
  return p;
}

v1::CalibrationStep to_proto(calibration::Step step) {
  return static_cast<v1::CalibrationStep>(static_cast<int>(step) + 1);
}

calibration::Step from_proto(v1::CalibrationStep step) {
  const int v = static_cast<int>(step);
  if (v < 1 || v > calibration::kStepCount)
    throw std::invalid_argument("calibration step = " + std::to_string(v) + ": allowed 1..4");
  return static_cast<calibration::Step>(v - 1);
}

namespace {
void range_from(const v1::SearchRange& w, calibration::Range& r) {
  if (w.min() != 0.0 || w.max() != 0.0) r = {w.min(), w.max()};
}
void range_to(const calibration::Range& r, v1::SearchRange* w) {
  w->set_min(r.min);
  w->set_max(r.max);
}
}  // namespace

calibration::Settings from_proto(const v1::CalibrationSettings& w) {
  calibration::Settings s;
  if (w.candidates_per_round() != 0) s.candidates_per_round = w.candidates_per_round();
  if (w.budget() != 0) s.budget = w.budget();
  if (w.tolerance_phi_c_deg() != 0.0) s.tolerance_phi_c_deg = w.tolerance_phi_c_deg();
  if (w.tolerance_nu0() != 0.0) s.tolerance_nu0 = w.tolerance_nu0();
  if (w.tolerance_e0() != 0.0) s.tolerance_E0 = w.tolerance_e0();
  if (w.tolerance_phi_peak_deg() != 0.0) s.tolerance_phi_peak_deg = w.tolerance_phi_peak_deg();
  range_from(w.angularity(), s.angularity);
  range_from(w.stiffness_ratio(), s.stiffness_ratio);
  range_from(w.contact_modulus_pa(), s.contact_modulus);
  range_from(w.friction_deg(), s.friction_deg);
  s.switch_to_3r = !w.no_model_switch();
  if (w.replicates() != 0) s.replicates = w.replicates();
  if (w.tolerance_psi_deg() != 0.0) s.tolerance_psi_deg = w.tolerance_psi_deg();
  if (w.max_passes() != 0) s.max_passes = w.max_passes();
  // Absent (0): a campaign stored before the closing check; the server stamps new ones.
  s.revision = w.planner_revision();
  // Absent: a campaign stored before early stop (off); the server stamps new ones.
  s.early_stop = w.has_early_stop() && w.early_stop();
  return s;
}

v1::CalibrationSettings to_proto(const calibration::Settings& s) {
  v1::CalibrationSettings w;
  w.set_candidates_per_round(s.candidates_per_round);
  w.set_budget(s.budget);
  w.set_tolerance_phi_c_deg(s.tolerance_phi_c_deg);
  w.set_tolerance_nu0(s.tolerance_nu0);
  w.set_tolerance_e0(s.tolerance_E0);
  w.set_tolerance_phi_peak_deg(s.tolerance_phi_peak_deg);
  range_to(s.angularity, w.mutable_angularity());
  range_to(s.stiffness_ratio, w.mutable_stiffness_ratio());
  range_to(s.contact_modulus, w.mutable_contact_modulus_pa());
  range_to(s.friction_deg, w.mutable_friction_deg());
  w.set_no_model_switch(!s.switch_to_3r);
  w.set_replicates(s.replicates);
  w.set_tolerance_psi_deg(s.tolerance_psi_deg);
  w.set_planner_revision(s.revision);
  w.set_early_stop(s.early_stop);
  w.set_max_passes(s.max_passes);
  return w;
}

v1::Progress to_proto(const Progress& p, const std::string& stage) {
  v1::Progress w;
  w.set_stage(stage);
  w.set_phase(p.phase);
  w.set_porosity(p.porosity);
  w.set_mean_stress_pa(p.mean_stress);
  w.set_fraction(p.fraction);
  w.set_step(p.step);
  w.set_unbalanced_ratio(p.unbalanced);
  w.set_unbalanced_max(p.unbalanced_max);
  return w;
}

Progress from_proto(const v1::Progress& w) {
  Progress p;
  p.phase = w.phase();
  p.porosity = w.porosity();
  p.mean_stress = w.mean_stress_pa();
  p.fraction = w.fraction();
  p.step = static_cast<long>(w.step());
  p.unbalanced = w.unbalanced_ratio();
  p.unbalanced_max = w.unbalanced_max();
  return p;
}

v1::Progress shear_progress(const TriaxialSample& now, double fraction, const std::string& stage) {
  v1::Progress w;
  w.set_stage(stage);
  w.set_phase("shear");
  w.set_porosity(now.porosity);
  w.set_mean_stress_pa(now.p);
  w.set_eps1(now.eps1);
  w.set_q_pa(now.q);
  w.set_eps_v(now.eps_v);
  w.set_fraction(fraction);
  w.set_step(now.step);
  return w;
}

TriaxialSample shear_state(const v1::Progress& w) {
  TriaxialSample s;
  s.eps1 = w.eps1();
  s.q = w.q_pa();
  s.p = w.mean_stress_pa();
  s.eps_v = w.eps_v();
  s.porosity = w.porosity();
  s.step = static_cast<long>(w.step());
  return s;
}

}  // namespace dem::wire
