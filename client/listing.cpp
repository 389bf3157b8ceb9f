#include "listing.hpp"

#include <cstdio>
#include <ctime>
#include <set>

#include "convert.hpp"
#include "dem/job_report.hpp"

namespace demctl {

namespace {

using nlohmann::json;

std::string text_of(const json& v) {
  if (v.is_null()) return "-";
  if (v.is_string()) return v.get<std::string>();
  if (v.is_number_float()) return num(v.get<double>());
  return v.dump();
}

/// Columns padded to their widest cell, two spaces apart.
std::string table(const std::vector<std::vector<std::string>>& rows) {
  std::vector<std::size_t> width;
  for (const auto& row : rows) {
    if (width.size() < row.size()) width.resize(row.size(), 0);
    for (std::size_t c = 0; c < row.size(); ++c) width[c] = std::max(width[c], row[c].size());
  }
  std::string out;
  for (const auto& row : rows) {
    std::string line;
    for (std::size_t c = 0; c < row.size(); ++c) {
      line += row[c];
      if (c + 1 < row.size()) line += std::string(width[c] - row[c].size() + 2, ' ');
    }
    out += line + "\n";
  }
  return out;
}

/// Inputs in paper units; without threads (a worker's setting, not part of the wire spec).
json inputs_json(const dem::v1::JobSpec& spec) {
  try {
    json in = dem::job_inputs_json(dem::wire::from_proto(spec));
    in.erase("threads");
    return in;
  } catch (const std::exception&) {
    return nullptr;  // a spec this demctl cannot read (a newer server)
  }
}

const char* kind_name(dem::v1::JobKind kind) {
  try {
    return dem::job_kind_name(dem::wire::from_proto(kind));
  } catch (const std::exception&) {
    return "unspecified";
  }
}

bool is_triaxial_or_sample(const dem::v1::Job& job) { return job.spec().kind() != dem::v1::JOB_KIND_POROSITY_BOUNDS; }

}  // namespace

std::string num(double v, const char* format) {
  char buf[64];
  std::snprintf(buf, sizeof buf, format, v);
  return buf;
}

void print(const std::string& text) {
  std::fwrite(text.data(), 1, text.size(), stdout);
  std::fflush(stdout);
}

std::string text_table(const std::vector<std::vector<std::string>>& rows) { return table(rows); }

json job_json(const dem::v1::Job& job) {
  json j;
  j["id"] = job.id();
  j["name"] = job.name();
  j["kind"] = kind_name(job.spec().kind());
  j["state"] = dem::wire::state_name(job.state());
  j["sweep"] = job.sweep();
  j["depends_on"] = job.depends_on();
  j["prepared_sample_job"] = job.spec().prepared_sample_job();  // 0: prepares its own sample
  j["attempt"] = job.attempt();
  j["worker"] = job.worker();
  j["create_time_ms"] = job.create_time_ms();
  j["start_time_ms"] = job.start_time_ms();
  j["end_time_ms"] = job.end_time_ms();
  j["error"] = job.error();
  j["sample_count"] = job.sample_count();
  j["cancel_requested"] = job.cancel_requested();
  if (job.has_progress()) {
    const dem::v1::Progress& p = job.progress();
    j["progress"] = {{"stage", p.stage()},       {"phase", p.phase()},
                     {"porosity", p.porosity()}, {"mean_stress_kPa", p.mean_stress_pa() / 1e3},
                     {"fraction", p.fraction()}, {"step", p.step()},
                     {"unbalanced", p.unbalanced_ratio()}, {"unbalanced_max", p.unbalanced_max()}};
  }
  if (!job.owner().empty()) j["owner"] = job.owner();
  if (job.has_checkpoint()) {
    const dem::v1::Checkpoint& c = job.checkpoint();
    j["checkpoint"] = {{"stage", c.stage()},           {"step", c.step()},       {"samples", c.samples()},
                       {"size_bytes", c.size_bytes()}, {"time_ms", c.time_ms()}, {"attempt", c.attempt()}};
  }
  j["inputs"] = inputs_json(job.spec());
  if (job.has_bounds()) j["bounds"] = {{"n_min", job.bounds().n_min()}, {"n_max", job.bounds().n_max()}};
  if (job.state() == dem::v1::JOB_STATE_SUCCEEDED && is_triaxial_or_sample(job)) {
    j["porosity"] = job.porosity();
    j["rd_reached_percent"] = 100.0 * job.rd_reached();
    // Both RDs whatever spec.rd_at targeted: as prepared at sigma0 (none for a packing), at sigma3.
    const bool packing = !job.spec().packing().empty() || !job.spec().packing_name().empty();
    j["rd_prepared_percent"] = packing ? json(nullptr) : json(100.0 * job.rd_prepared());
    if (job.spec().kind() != dem::v1::JOB_KIND_PREPARATION) j["rd_at_sigma3_percent"] = 100.0 * job.rd_at_sigma3();
    if (job.rd_attempts_size() > 0) {
      json attempts = json::array();
      for (const dem::v1::RdAttempt& a : job.rd_attempts())
        attempts.push_back({{"target_rd_percent", 100.0 * a.target_rd()},
                            {"rd_prepared_percent", 100.0 * a.rd_prepared()},
                            {"rd_at_sigma3_percent", 100.0 * a.rd_at_sigma3()},
                            {"steps", a.steps()}});
      j["rd_attempts"] = attempts;
    }
  }
  if (job.warnings_size() > 0) j["warnings"] = std::vector<std::string>(job.warnings().begin(), job.warnings().end());
  if (job.has_macro()) {
    const dem::v1::MacroParameters& m = job.macro();
    j["macro"] = {{"E0_MPa", m.e0_pa() / 1e6},         {"nu0", m.nu0()},         {"phi_peak_deg", m.phi_peak_deg()},
                  {"phi_c_deg", m.phi_c_deg()},        {"psi_deg", m.psi_deg()}, {"mean_rotation_rad", m.mean_rotation_rad()},
                  {"mean_rotation_path_rad", m.mean_rotation_path_rad()}};
  }
  return j;
}

namespace {

/// The job it waits or waited for; for a job that found its prepared sample cached, that sample's job.
std::string depends_text(const dem::v1::Job& job) {
  const std::int64_t id = job.depends_on() ? job.depends_on() : job.spec().prepared_sample_job();
  return id ? std::to_string(id) : "-";
}

}  // namespace

std::string jobs_table(const std::vector<dem::v1::Job>& jobs) {
  std::vector<std::vector<std::string>> rows = {
      {"ID", "KIND", "STATE", "SWEEP", "RD[%]", "SIGMA3[kPa]", "DEPENDS", "WORKER", "SAMPLES"}};
  for (const dem::v1::Job& job : jobs) {
    const bool loaded = is_triaxial_or_sample(job);
    rows.push_back({std::to_string(job.id()), kind_name(job.spec().kind()), dem::wire::state_name(job.state()),
                    job.sweep().empty() ? "-" : job.sweep(), loaded ? num(100.0 * job.spec().rd()) : "-",
                    loaded && job.spec().kind() != dem::v1::JOB_KIND_PREPARATION ? num(job.spec().sigma3_pa() / 1e3) : "-",
                    depends_text(job), job.worker().empty() ? "-" : job.worker(),
                    std::to_string(job.sample_count())});
  }
  return table(rows);
}

std::string job_details(const dem::v1::Job& job) {
  const json j = job_json(job);
  std::vector<std::vector<std::string>> rows;
  for (const char* key :
       {"id", "kind", "state", "sweep", "depends_on", "prepared_sample_job", "attempt", "worker", "sample_count", "error"}) {
    const json& v = j.at(key);
    if ((v.is_string() && v.get<std::string>().empty()) || (key != std::string("id") && v == 0)) continue;
    rows.push_back({std::string(key) + ":", text_of(v)});
  }
  if (job.cancel_requested() && job.state() == dem::v1::JOB_STATE_RUNNING) rows.push_back({"cancel:", "requested"});
  if (!job.owner().empty()) rows.push_back({"owner:", job.owner()});
  if (job.has_checkpoint()) {
    const dem::v1::Checkpoint& c = job.checkpoint();
    rows.push_back({"checkpoint:", c.stage() + ", step " + std::to_string(c.step()) + ", " +
                                       std::to_string(c.samples()) + " samples, " +
                                       num(c.size_bytes() / 1048576.0, "%.1f") + " MiB"});
  }
  if (j.contains("progress")) {
    const json& p = j["progress"];
    rows.push_back({"progress:", text_of(p["stage"]) + ", " + text_of(p["phase"]) + ", " +
                                     num(100.0 * p["fraction"].get<double>(), "%.0f") + " %"});
  }
  if (j.contains("bounds")) {
    rows.push_back({"bounds:", "n_min = " + num(j["bounds"]["n_min"], "%.4f") + ", n_max = " +
                                   num(j["bounds"]["n_max"], "%.4f")});
  }
  if (j.contains("porosity")) {
    rows.push_back({"reached:", "n = " + num(j["porosity"], "%.4f") + ", RD = " +
                                    num(j["rd_reached_percent"], "%.2f") + " %"});
    std::string both;
    if (!j["rd_prepared_percent"].is_null()) both = "prepared " + num(j["rd_prepared_percent"], "%.2f") + " % at sigma0";
    if (j.contains("rd_at_sigma3_percent"))
      both += (both.empty() ? "" : ", ") + num(j["rd_at_sigma3_percent"], "%.2f") + " % at sigma3";
    if (j.contains("rd_attempts")) {
      both += " (--rd-at sigma3: " + std::to_string(j["rd_attempts"].size()) + " preparations, target RD -> RD at sigma3:";
      for (const json& a : j["rd_attempts"])
        both += " " + num(a["target_rd_percent"], "%.2f") + " -> " + num(a["rd_at_sigma3_percent"], "%.2f");
      both += ")";
    }
    if (!both.empty()) rows.push_back({"RD:", both});
  }
  if (j.contains("warnings")) {
    for (const json& w : j["warnings"]) rows.push_back({"warning:", text_of(w)});
  }
  if (j.contains("macro")) {
    const json& m = j["macro"];
    rows.push_back({"macro:", "E0 = " + num(m["E0_MPa"], "%.4g") + " MPa, nu0 = " + num(m["nu0"], "%.3f") +
                                  ", phi_peak = " + num(m["phi_peak_deg"], "%.2f") + " deg, phi_c = " +
                                  num(m["phi_c_deg"], "%.2f") + " deg, psi = " + num(m["psi_deg"], "%.2f") + " deg"});
  }
  if (j["inputs"].is_object()) {
    for (const auto& [key, value] : j["inputs"].items()) rows.push_back({"  " + key + ":", text_of(value)});
  }
  return table(rows);
}

json sweep_rows(const std::vector<dem::v1::Job>& jobs) {
  std::vector<json> inputs;
  for (const dem::v1::Job& job : jobs) inputs.push_back(inputs_json(job.spec()));
  // The inputs that differ between any two jobs, in key order.
  std::set<std::string> varying;
  for (const json& in : inputs) {
    if (!in.is_object()) continue;
    for (const auto& [key, value] : in.items()) {
      for (const json& other : inputs)
        if (!other.is_object() || !other.contains(key) || other[key] != value) varying.insert(key);
    }
  }
  varying.erase("spheres_per_element");  // the same as model
  json rows = json::array();
  for (std::size_t i = 0; i < jobs.size(); ++i) {
    const dem::v1::Job& job = jobs[i];
    json row;
    row["id"] = job.id();
    json in = json::object();
    for (const std::string& key : varying) in[key] = inputs[i].is_object() && inputs[i].contains(key) ? inputs[i][key] : nullptr;
    row["inputs"] = in;
    row["state"] = dem::wire::state_name(job.state());
    const bool done = job.state() == dem::v1::JOB_STATE_SUCCEEDED && job.has_macro();
    const dem::v1::MacroParameters& m = job.macro();
    row["phi_peak_deg"] = done ? json(m.phi_peak_deg()) : json(nullptr);
    row["phi_c_deg"] = done ? json(m.phi_c_deg()) : json(nullptr);
    row["E0_MPa"] = done ? json(m.e0_pa() / 1e6) : json(nullptr);
    row["nu0"] = done ? json(m.nu0()) : json(nullptr);
    row["psi_deg"] = done ? json(m.psi_deg()) : json(nullptr);
    rows.push_back(row);
  }
  return rows;
}

std::string sweep_table(const json& rows) {
  std::vector<std::string> keys;
  if (!rows.empty())
    for (const auto& [key, value] : rows[0]["inputs"].items()) keys.push_back(key);
  std::vector<std::string> header = {"ID"};
  header.insert(header.end(), keys.begin(), keys.end());
  for (const char* h : {"STATE", "phi_peak[deg]", "phi_c[deg]", "E0[MPa]", "nu0", "psi[deg]"}) header.push_back(h);
  std::vector<std::vector<std::string>> table_rows = {header};
  const auto fixed = [](const json& v, const char* format) { return v.is_null() ? std::string("-") : num(v, format); };
  for (const json& r : rows) {
    std::vector<std::string> row = {text_of(r["id"])};
    for (const std::string& k : keys) row.push_back(text_of(r["inputs"][k]));
    row.push_back(text_of(r["state"]));
    row.push_back(fixed(r["phi_peak_deg"], "%.2f"));
    row.push_back(fixed(r["phi_c_deg"], "%.2f"));
    row.push_back(fixed(r["E0_MPa"], "%.4g"));
    row.push_back(fixed(r["nu0"], "%.3f"));
    row.push_back(fixed(r["psi_deg"], "%.2f"));
    table_rows.push_back(row);
  }
  return table(table_rows);
}

std::vector<dem::v1::Job> list_all_jobs(ServiceClient& client, dem::v1::ListJobsRequest request) {
  std::vector<dem::v1::Job> jobs;
  request.set_page_size(1000);
  for (;;) {
    dem::v1::ListJobsResponse response;
    auto context = ServiceClient::call_context();
    client.check(client.stub().ListJobs(context.get(), request, &response));
    for (dem::v1::Job& job : *response.mutable_jobs()) jobs.push_back(std::move(job));
    if (response.next_page_token().empty()) return jobs;
    request.set_page_token(response.next_page_token());
  }
}

json sweep_json(const dem::v1::Sweep& sweep) {
  return {{"name", sweep.name()}, {"jobs", sweep.jobs()}, {"create_time_ms", sweep.create_time_ms()}};
}

std::string sweeps_table(const std::vector<dem::v1::Sweep>& sweeps) {
  std::vector<std::vector<std::string>> rows = {{"NAME", "JOBS", "CREATED (UTC)"}};
  for (const dem::v1::Sweep& s : sweeps) {
    std::string created = "-";
    if (s.create_time_ms() > 0) {
      const std::time_t t = static_cast<std::time_t>(s.create_time_ms() / 1000);
      std::tm utc{};
      gmtime_r(&t, &utc);
      char buf[32];
      std::strftime(buf, sizeof buf, "%Y-%m-%d %H:%M:%S", &utc);
      created = buf;
    }
    rows.push_back({s.name(), std::to_string(s.jobs()), created});
  }
  return table(rows);
}

}  // namespace demctl
