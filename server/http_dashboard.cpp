#include "http_dashboard.hpp"

#include <google/protobuf/util/json_util.h>
#include <httplib.h>

#include <algorithm>
#include <chrono>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "job_views.hpp"
#include "submission.hpp"

namespace dem::server {
namespace {

/// A request the API refuses before reaching the store: the HTTP status and why.
struct HttpError {
  int status;
  std::string message;
};

// Long polls hold a thread each for up to 30 s: more threads than cpp-httplib's default (8 here), so
// a few open dashboards do not starve the short requests.
constexpr std::size_t kThreads = 32;

std::string to_json(const google::protobuf::Message& message) {
  google::protobuf::util::JsonPrintOptions options;
  options.always_print_primitive_fields = true;  // the page need not know proto3's defaults
  std::string out;
  const auto status = google::protobuf::util::MessageToJsonString(message, &out, options);
  if (!status.ok()) throw std::runtime_error("JSON of " + message.GetTypeName() + ": " + status.ToString());
  return out;
}

/// A job as the API shows it: without its packing (up to 256 MiB; `demctl show` has it).
std::string job_json(v1::Job job) {
  job.mutable_spec()->clear_packing();
  return to_json(job);
}

template <class Messages>
std::string json_array(const Messages& messages) {
  std::string out = "[";
  for (const auto& m : messages) out += (out.size() > 1 ? "," : "") + to_json(m);
  return out + "]";
}

std::string error_json(const std::string& message) { return nlohmann::json{{"error", message}}.dump(); }

void reply(httplib::Response& res, int status, const std::string& body, const char* type = "application/json") {
  res.status = status;
  res.set_header("Cache-Control", "no-store");
  res.set_content(body, type);
}

int http_status(RequestError::Code code) {
  switch (code) {
    case RequestError::Code::InvalidArgument: return 400;
    case RequestError::Code::NotFound: return 404;
    case RequestError::Code::FailedPrecondition: return 409;
    case RequestError::Code::ResourceExhausted: return 429;
    case RequestError::Code::AlreadyExists: return 409;
    case RequestError::Code::PermissionDenied: return 403;
  }
  return 500;
}

/// A decimal integer in [min, max]; `what` names it in the error ("id", "after").
std::int64_t parse_integer(const std::string& what, const std::string& text, std::int64_t min, std::int64_t max) {
  const auto bad = [&] {
    return HttpError{400, what + " = \"" + text.substr(0, 40) + "\": allowed an integer " + std::to_string(min) +
                              " to " + std::to_string(max)};
  };
  const bool negative = !text.empty() && text[0] == '-';
  const std::string digits = negative ? text.substr(1) : text;
  if (digits.empty() || digits.size() > 18 || digits.find_first_not_of("0123456789") != std::string::npos) throw bad();
  const std::int64_t v = (negative ? -1 : 1) * std::stoll(digits);
  if (v < min || v > max) throw bad();
  return v;
}

std::int64_t query_integer(const httplib::Request& req, const std::string& name, std::int64_t min, std::int64_t max,
                           std::int64_t fallback) {
  if (!req.has_param(name.c_str())) return fallback;
  return parse_integer(name, req.get_param_value(name.c_str()), min, max);
}

std::string query_text(const httplib::Request& req, const char* name) {
  return req.has_param(name) ? req.get_param_value(name) : std::string();
}

std::int64_t path_id(const httplib::Request& req, const std::string& what) {
  return parse_integer(what, req.matches[1].str(), 1, INT64_MAX);
}

/// "queued", "QUEUED" or "JOB_STATE_QUEUED"; empty: every state.
v1::JobState state_param(const std::string& text) {
  if (text.empty()) return v1::JOB_STATE_UNSPECIFIED;
  std::string upper = text;
  for (char& c : upper) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  if (upper.rfind("JOB_STATE_", 0) != 0) upper = "JOB_STATE_" + upper;
  v1::JobState state{};
  if (!v1::JobState_Parse(upper, &state) || state == v1::JOB_STATE_UNSPECIFIED)
    throw HttpError{400, "state = \"" + text.substr(0, 40) +
                             "\": allowed waiting, queued, running, succeeded, failed, cancelled (or none: every state)"};
  return state;
}

/// "triaxial", "sample", "porosity-bounds" (or the enum names); empty: every kind.
v1::JobKind kind_param(const std::string& text) {
  if (text.empty()) return v1::JOB_KIND_UNSPECIFIED;
  std::string upper = text;
  for (char& c : upper) c = c == '-' ? '_' : static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  if (upper.rfind("JOB_KIND_", 0) != 0) upper = "JOB_KIND_" + upper;
  v1::JobKind kind{};
  if (!v1::JobKind_Parse(upper, &kind) || kind == v1::JOB_KIND_UNSPECIFIED)
    throw HttpError{400, "kind = \"" + text.substr(0, 40) +
                             "\": allowed porosity-bounds, sample, triaxial (or none: every kind)"};
  return kind;
}

v1::ListJobsRequest list_request(const httplib::Request& req) {
  v1::ListJobsRequest r;
  r.set_state(state_param(query_text(req, "state")));
  r.set_kind(kind_param(query_text(req, "kind")));
  r.set_sweep(query_text(req, "sweep"));
  r.set_page_size(static_cast<int>(query_integer(req, "page_size", 0, Store::kMaxPageSize, 0)));
  r.set_page_token(query_text(req, "page_token"));
  return r;
}

std::string checked_name(const std::string& what, const std::string& name, std::size_t max_length) {
  if (!valid_resource_name(name, max_length))
    throw HttpError{400, what + " = \"" + name.substr(0, max_length) + "\": allowed 1.." + std::to_string(max_length) +
                             " characters of letters, digits, '.', '_', '-'"};
  return name;
}

}  // namespace

Dashboard::Dashboard(Store& store, SampleHub& hub, const Authorizer* auth, Metrics metrics, Log log)
    : store_(store), hub_(hub), auth_(auth), metrics_(std::move(metrics)), log_(std::move(log)) {}

Dashboard::~Dashboard() { stop(); }

int Dashboard::start(const HttpAddress& address, const std::string& tls_cert, const std::string& tls_key) {
  if (tls_cert.empty() != tls_key.empty())
    throw std::runtime_error("--tls-cert and --tls-key go together: allowed both or neither");
  if (!tls_cert.empty()) {
    auto https = std::make_unique<httplib::SSLServer>(tls_cert.c_str(), tls_key.c_str());
    if (!https->is_valid())
      throw std::runtime_error("--http " + address.text() + ": cannot serve HTTPS with --tls-cert " + tls_cert +
                               " and --tls-key " + tls_key + " (a matching PEM certificate and key?)");
    server_ = std::move(https);
  } else {
    server_ = std::make_unique<httplib::Server>();
  }
  server_->new_task_queue = [] { return new httplib::ThreadPool(kThreads); };
  // An idle keep-alive connection holds a thread until this passes, also at shutdown.
  server_->set_keep_alive_timeout(1);
  server_->set_read_timeout(10);
  server_->set_write_timeout(10);
  routes();
  const int port = address.port == 0 ? server_->bind_to_any_port(address.host)
                                     : (server_->bind_to_port(address.host, address.port) ? address.port : -1);
  if (port <= 0)
    throw std::runtime_error("--http " + address.text() +
                             ": cannot listen there (port in use, or not an address of this machine?)");
  thread_ = std::thread([this] { server_->listen_after_bind(); });
  return port;
}

void Dashboard::stop() {
  if (server_) server_->stop();
  if (thread_.joinable()) thread_.join();
}

void Dashboard::routes() {
  httplib::Server& http = *server_;

  // The page: no token needed (it holds no data; the API calls it makes carry the token).
  for (int i = 0; i < kDashboardAssetCount; ++i) {
    const DashboardAsset& a = kDashboardAssets[i];
    const auto serve = [a](const httplib::Request&, httplib::Response& res) { reply(res, 200, a.body, a.content_type); };
    http.Get(a.path, serve);
    if (std::string(a.path) == "/index.html") http.Get("/", serve);
  }

  // Every API route: the role of the RPC it stands for, then the handler's JSON (given who calls, for
  // the owner rule); what the handler throws becomes the status it means.
  using Handler = std::function<std::string(const httplib::Request&, const Caller&)>;
  const auto route = [this](const RpcMethod& method, const char* content_type, Handler handler) {
    return [this, method, content_type, handler = std::move(handler)](const httplib::Request& req,
                                                                      httplib::Response& res) {
      Caller caller;
      if (auth_ != nullptr && !auth_->open()) {
        const bool has = req.has_header("Authorization");
        const std::string value = has ? req.get_header_value("Authorization") : std::string();
        const grpc::Status st = auth_->check_header(has ? &value : nullptr, method.path, &caller,
                                                    "http " + req.remote_addr + ":" + std::to_string(req.remote_port));
        if (!st.ok()) {
          const bool unauthenticated = st.error_code() == grpc::StatusCode::UNAUTHENTICATED;
          if (unauthenticated) res.set_header("WWW-Authenticate", "Bearer");
          std::string why = st.error_message();
          if (unauthenticated && !has) why = "no token: send the header 'Authorization: Bearer TOKEN'";
          reply(res, unauthenticated ? 401 : 403, error_json(why));
          return;
        }
      }
      try {
        reply(res, 200, handler(req, caller), content_type);
      } catch (const HttpError& e) {
        reply(res, e.status, error_json(e.message));
      } catch (const RequestError& e) {
        reply(res, http_status(e.code()), error_json(e.what()));
      } catch (const std::exception& e) {
        log_("HTTP " + req.path + ": internal error: " + e.what());
        reply(res, 500, error_json(std::string("internal error: ") + e.what()));
      }
    };
  };
  // Reads (GET): not owned, the caller does not matter.
  const auto api = [&route, &http](const std::string& pattern, const RpcMethod& method,
                                   std::function<std::string(const httplib::Request&)> handler,
                                   const char* content_type = "application/json") {
    http.Get(pattern, route(method, content_type, [handler = std::move(handler)](const httplib::Request& req,
                                                                                   const Caller&) {
               return handler(req);
             }));
  };
  // Actions (POST, no body): the owner rule applies.
  const auto action = [&route, &http](const std::string& pattern, const RpcMethod& method, Handler handler) {
    http.Post(pattern, route(method, "application/json", std::move(handler)));
  };

  action(R"(/api/jobs/([^/]+)/cancel)", rpc::kCancelJob,
         [this](const httplib::Request& req, const Caller& by) {
           return job_json(store_.cancel(path_id(req, "job id"), by));
         });
  action(R"(/api/campaigns/([^/]+)/cancel)", rpc::kCancelCampaign,
         [this](const httplib::Request& req, const Caller& by) {
           const std::int64_t id = path_id(req, "campaign id");
           store_.cancel_campaign(id, by);
           return to_json(campaign_view(store_, id));
         });
  api("/api/jobs", rpc::kListJobs,
      [this](const httplib::Request& req) { return to_json(list_jobs_view(store_, list_request(req))); });
  api(R"(/api/jobs/([^/]+))", rpc::kGetJob, [this](const httplib::Request& req) {
    return job_json(store_.get_job(path_id(req, "job id")));
  });
  api(R"(/api/jobs/([^/]+)/samples)", rpc::kWatchJob, [this](const httplib::Request& req) {
    const std::int64_t id = path_id(req, "job id");
    const std::int64_t after = query_integer(req, "after", 0, INT64_MAX, 0);
    const std::int64_t wait_ms = query_integer(req, "wait_ms", 0, kMaxWaitMs, 0);
    const int limit = static_cast<int>(query_integer(req, "limit", 1, kMaxSamplesPerPoll, kMaxSamplesPerPoll));
    return samples_poll(id, after, std::chrono::milliseconds(wait_ms), limit);
  });
  api("/api/sweeps", rpc::kListSweeps,
      [this](const httplib::Request&) { return "{\"sweeps\":" + json_array(store_.list_sweeps()) + "}"; });
  api(R"(/api/sweeps/([^/]+))", rpc::kListJobs, [this](const httplib::Request& req) {
    const std::string name = checked_name("sweep", req.matches[1].str(), 64);
    const std::vector<v1::Sweep> sweeps = store_.list_sweeps();
    const auto it = std::find_if(sweeps.begin(), sweeps.end(), [&](const v1::Sweep& s) { return s.name() == name; });
    if (it == sweeps.end()) throw HttpError{404, "sweep \"" + name + "\" not found"};
    v1::ListJobsRequest r = list_request(req);
    r.set_sweep(name);
    const v1::ListJobsResponse jobs = list_jobs_view(store_, r);
    return "{\"sweep\":" + to_json(*it) + ",\"jobs\":" + json_array(jobs.jobs()) +
           ",\"nextPageToken\":" + nlohmann::json(jobs.next_page_token()).dump() + "}";
  });
  api("/api/campaigns", rpc::kListCampaigns,
      [this](const httplib::Request&) { return to_json(campaigns_view(store_)); });
  api(R"(/api/campaigns/([^/]+))", rpc::kGetCampaign,
      [this](const httplib::Request& req) { return to_json(campaign_view(store_, path_id(req, "campaign id"))); });
  api("/api/experiments", rpc::kListExperiments, [this](const httplib::Request&) {
    return "{\"experiments\":" + json_array(store_.list_experiments()) + "}";
  });
  api(R"(/api/experiments/([^/]+))", rpc::kGetExperiment, [this](const httplib::Request& req) {
    return to_json(store_.experiment(checked_name("experiment", req.matches[1].str(), 100)));
  });
  // Metrics are read access: what ListJobs shows, counted (Prometheus sends the token with
  // `authorization: {credentials: ...}` in its scrape config).
  api(
      "/metrics", rpc::kListJobs,
      [this](const httplib::Request&) { return prometheus_text(metrics_()); },
      "text/plain; version=0.0.4; charset=utf-8");

  http.set_error_handler([](const httplib::Request& req, httplib::Response& res) {
    if (!res.body.empty()) return;  // a handler's own error
    if (res.status == 404) {
      reply(res, 404, error_json("no such path: " + req.path.substr(0, 200)));
    } else {
      reply(res, res.status, error_json("HTTP " + std::to_string(res.status)));
    }
  });
}

std::string Dashboard::samples_poll(std::int64_t id, std::int64_t after, std::chrono::milliseconds wait, int limit) {
  const SampleHub::Clock::time_point deadline = SampleHub::Clock::now() + wait;
  bool changed = false;
  for (;;) {
    // The version before the reads, so a change between them still wakes the wait below. The job
    // before its samples: once it reads as ended, every sample it will ever have is stored.
    const std::uint64_t version = hub_.version(id);
    v1::Job job = store_.get_job(id);
    std::vector<v1::Sample> samples = store_.samples_after(id, after, limit + 1);
    const bool more = static_cast<int>(samples.size()) > limit;
    if (more) samples.resize(static_cast<std::size_t>(limit));
    const SampleHub::Clock::time_point now = SampleHub::Clock::now();
    if (!samples.empty() || changed || is_terminal(job.state()) || now >= deadline || hub_.is_shut_down()) {
      const std::int64_t last = samples.empty() ? after : samples.back().seq();
      return "{\"job\":" + job_json(std::move(job)) + ",\"samples\":" + json_array(samples) +
             ",\"more\":" + (more ? "true" : "false") + ",\"lastSeq\":" + std::to_string(last) + "}";
    }
    hub_.wait(id, version, std::chrono::duration_cast<std::chrono::milliseconds>(deadline - now) +
                               std::chrono::milliseconds(1));
    changed = hub_.version(id) != version;
  }
}

}  // namespace dem::server
