#include "result_json.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <map>
#include <set>
#include <stdexcept>

namespace demctl {

using nlohmann::json;

namespace {

json header(const RunOptions& o, double wall_time_s) {
  json j;
  j["program"] = "demctl";
  j["version"] = DEM_VERSION;
  j["command"] = std::string("run ") + command_name(o.command);
  j["command_line"] = o.argv;
  j["seed"] = o.seed;
  j["sign_convention"] = kSignConvention;
  j["wall_time_s"] = wall_time_s;
  return j;
}

json path_json(const dem::PorosityBounds& b) {
  json path = json::array();
  for (const dem::RefdPoint& p : b.path) {
    path.push_back({{"friction_deg", p.friction_deg},
                    {"porosity", p.porosity},
                    {"coordination", p.coordination},
                    {"mean_stress_kPa", p.mean_stress / 1e3},
                    {"step", p.step}});
  }
  return path;
}

void collect_units(const json& j, const std::string& prefix, std::map<std::string, std::string>& units) {
  if (j.is_object()) {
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
}

}  // namespace

std::string unit_of_key(const std::string& key) {
  static const std::pair<const char*, const char*> suffixes[] = {
      {"_kg_per_m3", "kg/m^3"}, {"_per_step", "1/step"}, {"_percent", "%"}, {"_MPa", "MPa"},
      {"_kPa", "kPa"},          {"_deg", "deg"},         {"_m3", "m^3"},    {"_s", "s"},
  };
  for (const auto& [suffix, unit] : suffixes) {
    const std::size_t n = std::strlen(suffix);
    if (key.size() > n && key.compare(key.size() - n, n, suffix) == 0) return unit;
  }
  static const std::set<std::string> counts = {"elements",
                                               "steps",
                                               "step",
                                               "threads",
                                               "spheres_per_element",
                                               "refd_steps",
                                               "refd_max_steps",
                                               "refd_friction_steps",
                                               "isotropic_max_steps"};
  if (counts.count(key) != 0) return "count";
  if (key == "seed") return "integer";
  if (key == "rd") return "%";  // the key for the reached relative density
  return "1";
}

void add_units(json& j) {
  j.erase("units");
  std::map<std::string, std::string> units;
  collect_units(j, "", units);
  j["units"] = units;
}

json inputs_json(const RunOptions& o) {
  const dem::SampleSpec spec = o.sample_spec();
  const dem::RefdParams refd = o.refd_params();
  json in;
  in["model"] = o.model;
  in["spheres_per_element"] = o.spheres_per_element;
  in["ang"] = o.ang;
  in["contact_modulus_MPa"] = o.ec_mpa;
  in["alpha"] = o.alpha;
  in["friction_deg"] = o.phi_deg;
  in["density_kg_per_m3"] = o.density;
  in["local_damping"] = o.damping;
  in["elements"] = o.elements;
  in["rmax_over_rmin"] = o.rmax_rmin;
  in["box_volume_m3"] = spec.box_volume;
  in["sigma0_kPa"] = o.sigma0_kpa;
  in["growth_rate_per_step"] = refd.growth_rate;
  in["refd_unbalanced_max"] = refd.unbalanced_max;
  in["refd_stress_tolerance"] = refd.stress_tolerance;
  in["refd_friction_steps"] = refd.friction_steps;
  in["refd_max_steps"] = refd.max_steps;
  in["seed"] = o.seed;
  in["threads"] = o.threads;
  if (o.command == Command::Sample) {
    const IsotropicSettings iso;
    in["rd_percent"] = o.rd_percent;
    in["sigma3_kPa"] = o.sigma3_kpa;
    in["n_min"] = o.n_min ? json(*o.n_min) : json(nullptr);
    in["n_max"] = o.n_max ? json(*o.n_max) : json(nullptr);
    in["isotropic_tolerance"] = iso.tolerance;
    in["isotropic_unbalanced_max"] = iso.unbalanced_max;
    in["isotropic_max_steps"] = iso.max_steps;
  }
  in["out"] = o.out.string();
  return in;
}

json porosity_bounds_json(const RunOptions& o, const dem::PorosityBounds& b, double wall_time_s) {
  json j = header(o, wall_time_s);
  j["n_min"] = b.n_min;
  j["n_max"] = b.n_max;
  j["refd_path"] = path_json(b);
  j["steps"] = b.steps;
  j["inputs"] = inputs_json(o);
  add_units(j);
  return j;
}

json sample_json(const RunOptions& o, const dem::PorosityBounds& bounds, bool bounds_from_flags,
                 const dem::SampleResult& prepared, const dem::IsotropicResult& iso, double wall_time_s) {
  json j = header(o, wall_time_s);
  j["n_min"] = bounds.n_min;
  j["n_max"] = bounds.n_max;
  j["bounds_source"] = bounds_from_flags ? "flags --n-min --n-max" : "REFD run (find_porosity_bounds)";
  if (!bounds_from_flags) {
    j["refd_path"] = path_json(bounds);
    j["refd_steps"] = bounds.steps;
  }
  // The sample as it stands after isotropic compression to sigma_3.
  j["porosity"] = iso.porosity;
  j["rd"] = 100.0 * dem::relative_density(iso.porosity, bounds.n_min, bounds.n_max);  // [%], eq. 8
  j["coordination"] = iso.coordination;
  j["sigma3_kPa"] = o.sigma3_kpa;
  j["sigma3_max_deviation_percent"] = 100.0 * iso.max_stress_error;
  j["preparation"] = {{"target_rd_percent", 100.0 * prepared.target_rd},
                      {"target_porosity", prepared.target_porosity},
                      {"porosity", prepared.porosity},
                      {"rd_percent", 100.0 * prepared.rd},
                      {"coordination", prepared.coordination},
                      {"friction_at_stop_deg", prepared.friction_at_stop_deg},
                      {"steps", prepared.steps}};
  j["isotropic"] = {{"porosity", iso.porosity},
                    {"coordination", iso.coordination},
                    {"max_stress_error_percent", 100.0 * iso.max_stress_error},
                    {"steps", iso.steps}};
  j["inputs"] = inputs_json(o);
  add_units(j);
  return j;
}

void write_file_atomically(const std::filesystem::path& dir, const std::string& name, const std::string& text) {
  const auto sys_error = [](const std::string& what, const std::string& path) {
    return std::runtime_error(what + " " + path + ": " + std::strerror(errno));
  };
  std::string tmp = (dir / ("." + name + ".tmp.XXXXXX")).string();
  const int fd = ::mkstemp(tmp.data());
  if (fd < 0) throw sys_error("cannot create a temporary file", tmp);
  const auto fail = [&](const std::string& what) {
    const std::runtime_error e = sys_error(what, tmp);
    ::close(fd);
    ::unlink(tmp.c_str());
    return e;
  };
  ::fchmod(fd, 0644);  // mkstemp makes it 0600; results are for everyone who may read DIR
  const char* p = text.data();
  std::size_t left = text.size();
  while (left > 0) {
    const ssize_t n = ::write(fd, p, left);
    if (n < 0) {
      if (errno == EINTR) continue;
      throw fail("cannot write");
    }
    p += n;
    left -= static_cast<std::size_t>(n);
  }
  if (::fsync(fd) != 0) throw fail("cannot flush");
  if (::close(fd) != 0) {
    const std::runtime_error e = sys_error("cannot close", tmp);
    ::unlink(tmp.c_str());
    throw e;
  }
  const std::string final_path = (dir / name).string();
  if (::rename(tmp.c_str(), final_path.c_str()) != 0) {
    const std::runtime_error e = sys_error("cannot rename to " + final_path + ":", tmp);
    ::unlink(tmp.c_str());
    throw e;
  }
  // Make the rename itself durable.
  const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY);
  if (dfd >= 0) {
    ::fsync(dfd);
    ::close(dfd);
  }
}

}  // namespace demctl
