#pragma once
// The web dashboard of dem-server (dem-server --http HOST:PORT): a static page (embedded at build
// time, dashboard/), a JSON API under /api/ (GET reads; POST /api/jobs/ID/cancel and
// /api/campaigns/ID/cancel, under the owner rule of caller.hpp) and /metrics, on cpp-httplib.
//
// JSON: the proto messages in protobuf's JSON mapping (the wire contract's: lowerCamelCase names,
// enums by name, int64 as strings), every scalar field present (unset messages left out). Errors: {"error": "..."} with 400 (a bad
// parameter, named with its value and allowed range), 401 (no or unknown token), 403 (a token
// without the role, or acting on what another token owns), 404 (unknown), 409 (not possible in the current state), 503 (shutting down).
//
// Auth: `Authorization: Bearer TOKEN`, checked by the Authorizer against the role of the RPC each
// endpoint stands for (http_dashboard.cpp's route table), so auth.cpp's table stays the one source.
// /metrics needs what ListJobs needs (read). The page and its scripts need no token.
#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <thread>

#include "auth.hpp"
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
  /// `auth` nullptr or open: every request allowed. Everything must outlive the dashboard.
  Dashboard(Store& store, SampleHub& hub, const Authorizer* auth, Metrics metrics, Log log);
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

  Store& store_;
  SampleHub& hub_;
  const Authorizer* auth_;
  Metrics metrics_;
  Log log_;
  std::unique_ptr<httplib::Server> server_;
  std::thread thread_;
};

}  // namespace dem::server
