#include "metrics.hpp"

#include <cstdio>

#include "convert.hpp"

namespace dem::server {
namespace {

/// A sample value: integers as integers, others with 15 significant digits.
std::string value_text(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.15g", v);
  return buf;
}

void header(std::string& out, const char* name, const char* type, const char* help) {
  out += "# HELP ";
  out += name;
  out += ' ';
  out += help;
  out += "\n# TYPE ";
  out += name;
  out += ' ';
  out += type;
  out += '\n';
}

void line(std::string& out, const std::string& name, const std::string& labels, double value) {
  out += name;
  if (!labels.empty()) out += "{" + labels + "}";
  out += ' ';
  out += value_text(value);
  out += '\n';
}

}  // namespace

std::string prometheus_label_value(const std::string& value) {
  std::string out;
  for (char c : value) {
    if (c == '\\') out += "\\\\";
    else if (c == '"') out += "\\\"";
    else if (c == '\n') out += "\\n";
    else out += c;
  }
  return out;
}

std::string prometheus_text(const MetricsSnapshot& m) {
  std::string out;
  header(out, "dem_jobs", "gauge", "Jobs in each state.");
  for (const auto& [state, n] : m.jobs)
    line(out, "dem_jobs", std::string("state=\"") + dem::wire::state_name(state) + "\"", static_cast<double>(n));
  const auto count = [&m](v1::JobState s) {
    const auto it = m.jobs.find(s);
    return it == m.jobs.end() ? 0.0 : static_cast<double>(it->second);
  };
  header(out, "dem_queue_depth", "gauge", "Jobs queued for a worker (state queued).");
  line(out, "dem_queue_depth", "", count(v1::JOB_STATE_QUEUED));
  header(out, "dem_queue_waiting", "gauge", "Jobs waiting for the porosity-bounds job they depend on (state waiting).");
  line(out, "dem_queue_waiting", "", count(v1::JOB_STATE_WAITING));
  header(out, "dem_campaigns", "gauge", "Calibration campaigns in each state.");
  for (const auto& [state, n] : m.campaigns)
    line(out, "dem_campaigns", std::string("state=\"") + dem::wire::state_name(state) + "\"", static_cast<double>(n));
  header(out, "dem_worker_sphere_steps_per_second", "gauge",
         "Sphere-steps per second of each worker that reported in the last minute (steps between its reports x "
         "spheres of its job / time between).");
  for (const auto& [worker, rate] : m.worker_sphere_steps_per_second)
    line(out, "dem_worker_sphere_steps_per_second", "worker=\"" + prometheus_label_value(worker) + "\"", rate);
  header(out, "dem_leases_expired_total", "counter",
         "Leases expired (a worker stopped reporting) since the server started.");
  line(out, "dem_leases_expired_total", "", static_cast<double>(m.leases_expired_total));
  header(out, "dem_samples_received_total", "counter",
         "Triaxial samples in accepted worker reports since the server started (a resent one counts again).");
  line(out, "dem_samples_received_total", "", static_cast<double>(m.samples_received_total));
  header(out, "dem_server_start_time_seconds", "gauge", "Unix time the server started (counters count from it).");
  line(out, "dem_server_start_time_seconds", "", m.start_time_seconds);
  return out;
}

}  // namespace dem::server
