#pragma once
// /metrics of dem-server: what is measured (MetricsSnapshot, gathered by the caller) and its
// Prometheus text exposition (format 0.0.4). Counters (_total) count since the server started: they
// reset on restart, which Prometheus' rate() and increase() handle; dem_server_start_time_seconds
// says when that was.
#include <cstdint>
#include <map>
#include <string>

#include "dem/v1/dem.pb.h"

namespace dem::server {

struct MetricsSnapshot {
  std::map<v1::JobState, std::int64_t> jobs;            ///< every state but UNSPECIFIED
  std::map<v1::CampaignState, std::int64_t> campaigns;  ///< every state but UNSPECIFIED
  std::map<std::string, double> worker_sphere_steps_per_second;  ///< workers that reported recently
  std::int64_t leases_expired_total = 0;
  std::int64_t samples_received_total = 0;
  double start_time_seconds = 0;  ///< Unix time the server started
};

/// State labels are dem::wire::state_name's ("queued", "running", ...).
/// The snapshot in the Prometheus text format, each metric with # HELP and # TYPE:
///   dem_jobs{state}                       gauge   jobs per state (every state, 0 included)
///   dem_queue_depth                       gauge   QUEUED jobs (waiting for a worker)
///   dem_queue_waiting                     gauge   WAITING jobs (waiting for their porosity bounds job)
///   dem_campaigns{state}                  gauge   campaigns per state
///   dem_worker_sphere_steps_per_second{worker}  gauge  per worker that reported within a minute
///   dem_leases_expired_total              counter leases expired since start
///   dem_samples_received_total            counter samples in accepted worker reports since start
///   dem_server_start_time_seconds         gauge   Unix time of the start
std::string prometheus_text(const MetricsSnapshot& m);

/// A label value escaped for the text format (backslash, double quote, newline).
std::string prometheus_label_value(const std::string& value);

}  // namespace dem::server
