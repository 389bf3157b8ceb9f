#pragma once
// The web dashboard of dem-server (dem-server --http HOST:PORT): a static page (embedded at build
// time, dashboard/), a JSON API under /api/ and /metrics, on cpp-httplib.
//
// Reads (GET): /api/jobs (?state, kind, sweep, page_size, page_token, newest_first), /api/jobs/ID,
// /api/jobs/ID/samples (a long poll), /api/sweeps[/NAME], /api/campaigns[/ID], /api/experiments[/NAME],
// /api/defaults?kind=KIND (GetDefaults), /api/session (who the token is and which actions it may
// take, so the page shows only those). Actions (POST, JSON body): /api/jobs (a SubmitJobRequest,
// validate_only included), /api/sweeps ({"name", "spec", "lists": {"FIELD": [values, SI], ...}}:
// every combination checked, then submitted), /api/campaigns (a StartCampaignRequest),
// /api/jobs/ID/cancel and /api/campaigns/ID/cancel (no body), under the owner rule of caller.hpp. Each
// runs the JobService code of its RPC (job_service.hpp) with that RPC's role.
//
// JSON: the proto messages in protobuf's JSON mapping (the wire contract's: lowerCamelCase names,
// enums by name, int64 as strings), every scalar field present (unset messages left out); request
// bodies the same (proto field names accepted too, unknown fields refused). A body is at most
// max_job_body_bytes for the POSTs that carry a job (/api/jobs, /api/sweeps: a packing may come with
// it; dem-server --max-message-bytes, what the gRPC port accepts) and kMaxBodyBytes for the others.
// Errors: {"error": "..."} with 400 (a bad parameter or body, named with its value and allowed
// range), 401 (no or unknown token), 403 (a token without the role, acting on what another token
// owns, or a POST that may be cross-site), 404 (unknown), 409 (not possible in the current state),
// 413 (a body over its limit: its size and the limit; a job's is the packing's refusal), 429 (a
// limit), 503 (shutting down). A refusal of one field also carries it as data, as the gRPC status
// details do (dem.v1.FieldViolation): {"error", "message", "field" (the wire name, "sigma3_pa"),
// "value", "allowed"}.
//
// Auth: `Authorization: Bearer TOKEN`, checked by the Authorizer against the role of the RPC each
// endpoint stands for (http_dashboard.cpp's route table), so auth.cpp's table stays the one source.
// /metrics needs what ListJobs needs (read). The page and its scripts need no token.
// CSRF: the token travels in a header, never a cookie, so another site's page cannot act with it; and
// every POST must say `Content-Type: application/json` (which a cross-site form cannot send, and a
// cross-site script only after a CORS preflight this server never grants) and, when it carries an
// Origin, come from this server's own origin. That also covers a server without tokens.
#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <thread>

#include "auth.hpp"
#include "job_service.hpp"
#include "listen_address.hpp"
#include "metrics.hpp"
#include "sample_hub.hpp"
#include "store.hpp"

namespace httplib {
class Server;
}

namespace dem::server {

/// The embedded page (dashboard_assets.cpp, generated from dashboard/ by the build).
struct DashboardAsset {
  const char* path;          ///< "/app.js"
  const char* content_type;
  const char* body;
};
extern const DashboardAsset kDashboardAssets[];
extern const int kDashboardAssetCount;

class Dashboard {
 public:
  static constexpr int kMaxWaitMs = 30000;         ///< longest long poll
  static constexpr int kMaxSamplesPerPoll = 2000;  ///< a longer history comes in several polls

  using Metrics = std::function<MetricsSnapshot()>;
  using Log = std::function<void(const std::string&)>;
  static constexpr std::size_t kMaxBodyBytes = 1 << 20;  ///< a POST's body that carries no job (a campaign, a cancel)

  /// `auth` nullptr or open: every request allowed. `jobs`: the service whose code the actions run.
  /// `max_job_body_bytes`: the body of a POST that carries a job, with its packing (the gRPC port's
  /// message limit, dem-server --max-message-bytes; the JSON of a packing is ~2 % longer than its
  /// proto, its newlines escaped). Everything must outlive the dashboard.
  Dashboard(Store& store, SampleHub& hub, JobService& jobs, const Authorizer* auth, Metrics metrics, Log log,
            std::size_t max_job_body_bytes);
  ~Dashboard();  ///< stops
  Dashboard(const Dashboard&) = delete;
  Dashboard& operator=(const Dashboard&) = delete;

  /// Binds `address` and serves from a thread of its own; HTTPS when `tls_cert` and `tls_key` (PEM
  /// files) are given. Returns the bound port. Throws std::runtime_error naming the address (or the
  /// certificate) when it cannot.
  int start(const HttpAddress& address, const std::string& tls_cert = {}, const std::string& tls_key = {});
  /// Stops listening and joins; open long polls end once the hub is shut down (they wait on it).
  void stop();

 private:
  void routes();
  /// The long poll of /api/jobs/{id}/samples: {"job", "samples" (seq > after, at most limit),
  /// "more" (more are stored), "lastSeq"}. Returns at once when there are samples or the job has
  /// ended; else waits until the job changes (a sample, progress, its state) or `wait` passes.
  std::string samples_poll(std::int64_t id, std::int64_t after, std::chrono::milliseconds wait, int limit);

  /// POST /api/sweeps: the lists expanded (demctl's rule, sweep_expand.hpp, on the fields' wire
  /// names), every job checked, then every job submitted. {"sweep", "jobIds"}.
  std::string submit_sweep(const std::string& body, const Caller& caller);

  Store& store_;
  SampleHub& hub_;
  JobService& jobs_;
  const Authorizer* auth_;
  Metrics metrics_;
  Log log_;
  std::size_t max_job_body_bytes_;
  std::unique_ptr<httplib::Server> server_;
  std::thread thread_;
};

}  // namespace dem::server
