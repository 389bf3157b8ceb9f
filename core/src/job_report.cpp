#include "dem/job_report.hpp"

#include <cstdio>
#include <cstring>
#include <map>
#include <set>

#include "dem/sample_preparation.hpp"

namespace dem {

using nlohmann::json;

namespace {

json path_json(const PorosityBounds& b) {
  json path = json::array();
  for (const RefdPoint& p : b.path) {
    path.push_back({{"friction_deg", p.friction_deg},
                    {"porosity", p.porosity},
                    {"coordination", p.coordination},
                    {"mean_stress_kPa", p.mean_stress / 1e3},
                    {"step", p.step}});
  }
  return path;
}

void collect_units(const json& j, const std::string& prefix, std::map<std::string, std::string>& units) {
  if (!j.is_object()) return;
  for (auto it = j.begin(); it != j.end(); ++it) {
    const std::string path = prefix.empty() ? it.key() : prefix + "." + it.key();
    if (it.value().is_number()) {
      units[path] = unit_of_key(it.key());
    } else if (it.value().is_array()) {
      for (const json& e : it.value()) {
        if (e.is_number()) units[path + "[]"] = unit_of_key(it.key());
        collect_units(e, path + "[]", units);
      }
    } else {
      collect_units(it.value(), path, units);
    }
  }
}

const char* model_name(int spheres) {
  static const char* names[] = {"?", "1R", "2R", "3R", "4R"};
  return spheres >= 1 && spheres <= 4 ? names[spheres] : names[0];
}

json triaxial_json(const TriaxialResult& t) {
  json j;
  j["E0"] = t.macro.E0;  // [Pa]
  j["nu0"] = t.macro.nu0;
  j["phi_peak_deg"] = t.macro.phi_peak_deg;
  j["phi_c_deg"] = t.macro.phi_c_deg;
  j["psi_deg"] = t.macro.psi_deg;
  j["eps1_at_peak"] = t.macro.eps1_at_peak;
  j["mean_rotation"] = t.samples.empty() ? 0.0 : t.samples.back().rotation;  // [rad], at the end
  j["mean_rotation_path"] = t.samples.empty() ? 0.0 : t.samples.back().rotation_path;  // [rad], at the end
  j["sigma3_max_dev"] = t.sigma3_max_deviation;                              // fraction
  j["inertial_number"] = t.inertial_number;
  j["strain_rate_per_s"] = t.strain_rate;
  j["grain_diameter_m"] = t.grain_diameter;  // a of I: the diameter of a sphere of the mean element mass
  j["shear_steps"] = t.steps;
  j["time_step_s"] = t.time_step;
  j["samples"] = t.samples.size();
  if (!t.samples.empty()) {
    const TriaxialSample& s = t.samples.back();
    j["final"] = {{"eps1", s.eps1},          {"eps_v", s.eps_v},     {"q_kPa", s.q / 1e3},
                  {"p_kPa", s.p / 1e3},      {"porosity", s.porosity}, {"coordination", s.coordination}};
  }
  return j;
}

}  // namespace

std::string unit_of_key(const std::string& key) {
  static const std::pair<const char*, const char*> suffixes[] = {
      {"_kg_per_m3", "kg/m^3"}, {"_per_step", "1/step"}, {"_per_s", "1/s"}, {"_percent", "%"},
      {"_MPa", "MPa"},          {"_kPa", "kPa"},         {"_Pa", "Pa"},     {"_deg", "deg"},
      {"_rad", "rad"},          {"_m3", "m^3"},          {"_m", "m"},       {"_s", "s"},
  };
  for (const auto& [suffix, unit] : suffixes) {
    const std::size_t n = std::strlen(suffix);
    if (key.size() > n && key.compare(key.size() - n, n, suffix) == 0) return unit;
  }
  static const std::set<std::string> counts = {
      "elements",      "steps",          "step",          "threads",           "spheres_per_element",
      "refd_steps",    "refd_max_steps", "refd_friction_steps", "isotropic_max_steps", "shear_steps",
      "samples",       "packing_elements", "steps_this_run"};
  if (counts.count(key) != 0) return "count";
  if (key == "seed") return "integer";
  if (key == "rd") return "%";       // the key for the reached relative density
  if (key == "E0") return "Pa";      // the key for the initial modulus
  if (key == "mean_rotation" || key == "mean_rotation_path") return "rad";
  if (key == "seconds") return "s";
  return "1";
}

void add_units(json& j) {
  j.erase("units");
  std::map<std::string, std::string> units;
  collect_units(j, "", units);
  j["units"] = units;
}

json job_inputs_json(const JobSpec& spec) {
  json in;
  in["job"] = job_kind_name(spec.kind);
  const bool from_packing = !spec.packing.empty();
  if (from_packing) {
    in["packing"] = spec.packing_name;
  } else {
    in["model"] = model_name(spec.sample.spheres_per_element);
    in["spheres_per_element"] = spec.sample.spheres_per_element;
    in["ang"] = spec.sample.angularity;
    in["elements"] = spec.sample.elements;
    in["rmax_over_rmin"] = spec.sample.rmax_over_rmin;
    in["box_volume_m3"] = spec.sample.box_volume;
  }
  in["contact_modulus_MPa"] = spec.material.contact_modulus / 1e6;
  in["alpha"] = spec.material.stiffness_ratio;
  in["friction_deg"] = spec.material.friction_deg;
  in["density_kg_per_m3"] = spec.material.density;
  in["local_damping"] = spec.material.local_damping;
  in["sigma0_kPa"] = spec.refd.sigma0 / 1e3;
  in["growth_rate_per_step"] = spec.refd.growth_rate;
  in["growth_inertial_number"] = spec.refd.growth_inertial_number;
  {  // what the preparation worked with (RefdParams damping and max_stiffness_ratio applied)
    const Material prep = preparation_material(spec.material, spec.refd);
    in["max_stiffness_ratio"] = spec.refd.max_stiffness_ratio;
    in["preparation_damping"] = prep.local_damping;
    in["frictionless_damping"] = preparation_damping(spec.material, spec.refd, 0.0);
    in["fire_time_step_factor"] = spec.refd.fire_time_step_factor;
    in["preparation_contact_modulus_MPa"] = prep.contact_modulus / 1e6;
  }
  in["refd_unbalanced_max"] = spec.refd.unbalanced_max;
  in["refd_stress_tolerance"] = spec.refd.stress_tolerance;
  in["refd_friction_steps"] = spec.refd.friction_steps;
  in["refd_max_steps"] = spec.refd.max_steps;
  in["seed"] = spec.sample.seed;
  in["threads"] = spec.sample.threads;
  if (spec.kind != JobKind::PorosityBounds) {
    in["rd_percent"] = 100.0 * spec.rd;
    in["rd_at"] = rd_at_name(spec.rd_at);  // where rd_percent is meant: "prepared" (at sigma0) or "sigma3"
    in["sigma3_kPa"] = spec.sigma3 / 1e3;
    const bool given = spec.bounds && spec.bounds_given;
    in["n_min"] = given ? json(spec.bounds->n_min) : json(nullptr);
    in["n_max"] = given ? json(spec.bounds->n_max) : json(nullptr);
    in["isotropic_tolerance"] = spec.isotropic.tolerance;
    in["isotropic_unbalanced_max"] = spec.isotropic.unbalanced_max;
    in["isotropic_max_steps"] = spec.isotropic.max_steps;
  }
  if (spec.kind == JobKind::Triaxial) {
    const TriaxialParams& t = spec.triaxial;
    in["final_strain_percent"] = 100.0 * t.final_strain;
    in["inertial_number"] = t.strain_rate > 0.0 ? json(nullptr) : json(t.inertial_number);
    in["strain_rate_per_s"] = t.strain_rate > 0.0 ? json(t.strain_rate) : json(nullptr);
    in["time_step_safety"] = t.time_step_safety;
    in["sample_interval_percent"] = 100.0 * t.sample_interval;
    in["initial_sample_interval_percent"] = 100.0 * t.initial_sample_interval;
    json cycles = json::array();
    for (const LoadCycle& c : t.cycles)
      cycles.push_back({{"at_strain_percent", 100.0 * c.at_strain}, {"unload_to_fraction", c.unload_to_fraction}});
    in["cycles"] = cycles;
    if (!t.snapshot_strains.empty()) {  // only then: result.json of jobs without snapshots unchanged
      json strains = json::array();
      for (double e : t.snapshot_strains) strains.push_back(100.0 * e);
      in["snapshot_strains_percent"] = strains;
    }
    in["servo_gain"] = t.servo_gain;
    in["servo_integral_gain"] = t.servo_integral_gain;
  }
  return in;
}

json job_result_json(const JobSpec& spec, const JobOutcome& o, const RunRecord& record) {
  json j;
  j["program"] = record.program;
  j["version"] = DEM_VERSION;
  j["command"] = record.command;
  if (!record.command_line.empty()) j["command_line"] = record.command_line;
  j["job"] = job_kind_name(spec.kind);
  j["seed"] = spec.sample.seed;
  j["sign_convention"] = kSignConvention;
  j["wall_time_s"] = o.wall_time_s;
  // Where this process spent its time; steps_per_s from the steps it ran itself.
  json stages = json::array();
  for (const StageTime& t : o.stage_times)
    stages.push_back({{"stage", t.stage},
                      {"steps", t.steps},
                      {"steps_this_run", t.steps_this_run},
                      {"seconds", t.seconds},
                      {"steps_per_s", t.seconds > 0.0 ? json(t.steps_this_run / t.seconds) : json(nullptr)},
                      {"resumed", t.resumed}});
  j["stage_times"] = stages;

  if (o.bounds_known) {
    j["n_min"] = o.bounds.n_min;
    j["n_max"] = o.bounds.n_max;
  } else {
    j["n_min"] = nullptr;
    j["n_max"] = nullptr;
  }
  if (spec.kind == JobKind::PorosityBounds) {
    j["refd_path"] = path_json(o.bounds);
    j["steps"] = o.bounds.steps;
  } else {
    j["bounds_source"] = !o.bounds_known       ? "none (a packing without --n-min --n-max: RD unknown)"
                         : o.bounds_found      ? "REFD run of this job (find_porosity_bounds)"
                         : spec.bounds_given   ? "given n_min, n_max"
                                               : "an earlier porosity-bounds job of the same material and seed";
    if (o.bounds_known && !o.bounds.path.empty()) {
      j["refd_path"] = path_json(o.bounds);
      j["refd_steps"] = o.bounds.steps;
    }
    if (o.isotropic) {
      const IsotropicResult& iso = *o.isotropic;
      // The sample as it stands after isotropic compression to sigma_3.
      j["porosity"] = iso.porosity;
      const std::optional<double> rd = o.rd();
      j["rd"] = rd ? json(100.0 * *rd) : json(nullptr);  // [%], eq. 8
      j["coordination"] = iso.coordination;
      j["sigma3_kPa"] = spec.sigma3 / 1e3;
      j["sigma3_max_deviation_percent"] = 100.0 * iso.max_stress_error;
    } else if (o.prepared) {  // a preparation job: the sample at sigma0
      j["porosity"] = o.prepared->porosity;
      j["rd"] = 100.0 * o.prepared->rd;  // [%], eq. 8
      j["coordination"] = o.prepared->coordination;
    }
    // Both RDs, whichever the target was (rd_at): the sample as prepared at sigma0, and after the
    // isotropic compression to sigma3 (= "rd" there).
    const std::optional<double> rd_prepared = o.rd_prepared(), rd_at_sigma3 = o.rd_at_sigma3();
    j["rd_at"] = rd_at_name(spec.rd_at);
    j["rd_prepared_percent"] = rd_prepared ? json(100.0 * *rd_prepared) : json(nullptr);
    if (spec.kind != JobKind::Preparation)
      j["rd_at_sigma3_percent"] = rd_at_sigma3 ? json(100.0 * *rd_at_sigma3) : json(nullptr);
    if (spec.rd_at == RdAt::Sigma3) {  // the preparations tried to reach rd at sigma3 (next_rd_target)
      j["rd_at_sigma3_tolerance_percent"] = 100.0 * kRdAtSigma3Tolerance;
      json attempts = json::array();
      for (const RdAttempt& a : o.rd_attempts)
        attempts.push_back({{"target_rd_percent", 100.0 * a.target_rd},
                            {"rd_prepared_percent", 100.0 * a.rd_prepared},
                            {"rd_at_sigma3_percent", 100.0 * a.rd_at_sigma3},
                            {"steps", a.steps}});
      j["rd_attempts"] = attempts;
    }
    // Which run prepared the sample: a sweep's jobs share one preparation job's (DESIGN 4).
    j["prepared_sample_source"] = !o.prepared       ? json(nullptr)
                                  : o.prepared_shared ? json(spec.prepared_sample_source.empty()
                                                                 ? std::string("a given prepared sample")
                                                                 : spec.prepared_sample_source)
                                                      : json("this job (prepare_sample)");
    if (o.prepared) {
      const SampleResult& p = *o.prepared;
      j["preparation"] = {{"target_rd_percent", 100.0 * p.target_rd},
                          {"target_porosity", p.target_porosity},
                          {"porosity", p.porosity},
                          {"rd_percent", 100.0 * p.rd},
                          {"coordination", p.coordination},
                          {"friction_at_stop_deg", p.friction_at_stop_deg},
                          {"steps", p.steps}};
    } else {
      j["preparation"] = {{"packing", spec.packing_name}, {"packing_elements", o.packing_elements}};
    }
    if (o.isotropic)
      j["isotropic"] = {{"porosity", o.isotropic->porosity},
                        {"coordination", o.isotropic->coordination},
                        {"max_stress_error_percent", 100.0 * o.isotropic->max_stress_error},
                        {"steps", o.isotropic->steps}};
  }
  if (o.triaxial) {
    const json t = triaxial_json(*o.triaxial);  // named: a temporary would die before the loop
    for (auto it = t.begin(); it != t.end(); ++it) j[it.key()] = it.value();
    j["samples_file"] = "samples.csv";
  }
  j["warnings"] = o.warnings();  // the job succeeded, but these must be read with its results
  j["inputs"] = job_inputs_json(spec);
  add_units(j);
  return j;
}

const std::vector<std::string>& sample_columns() {
  static const std::vector<std::string> columns = {"step",   "time", "eps1",     "eps3", "epsv",     "sigma1",    "sigma3",
                                                   "q",      "p",    "porosity", "z",    "rotation", "unbalanced",
                                                   "rotation_path"};
  return columns;
}

std::string samples_csv(const std::vector<TriaxialSample>& samples) {
  std::string out;
  for (std::size_t k = 0; k < sample_columns().size(); ++k) {
    if (k) out += ',';
    out += sample_columns()[k];
  }
  out += '\n';
  char buf[512];
  for (const TriaxialSample& s : samples) {
    const int n = std::snprintf(buf, sizeof buf,
                                "%ld,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g\n", s.step,
                                s.time, s.eps1, s.eps3, s.eps_v, s.sigma1, s.sigma3, s.q, s.p, s.porosity,
                                s.coordination, s.rotation, s.unbalanced, s.rotation_path);
    out.append(buf, static_cast<std::size_t>(n));
  }
  return out;
}

}  // namespace dem
