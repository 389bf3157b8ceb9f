#include "http_dashboard.hpp"

#include <google/protobuf/util/json_util.h>
#include <httplib.h>

#include <algorithm>
#include <chrono>
#include <climits>
#include <cstdio>
#include <ctime>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <stdexcept>

#include "job_views.hpp"
#include "submission.hpp"
#include "sweep_expand.hpp"

namespace dem::server {
namespace {

/// A request the API refuses before reaching the store: the HTTP status and why (and, for one
/// field's refusal, the field as data).
struct HttpError {
  int status;
  std::string message;
  std::optional<FieldViolation> violation = std::nullopt;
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

/// A refusal as JSON: {"error"}, and for one field's refusal also the field (its wire name), value and
/// allowed range, as the gRPC status details carry them, so the page shows it beside that field.
std::string refusal_json(const std::string& message, const std::optional<FieldViolation>& violation) {
  nlohmann::json j{{"error", message}};
  if (violation) {
    j["message"] = message;
    j["field"] = violation->field;
    j["value"] = violation->value;
    j["allowed"] = violation->allowed;
  }
  return j.dump();
}

/// A POST's body as read, or why it was not (a refusal, given after the token's check).
struct Body {
  std::string text;
  std::optional<HttpError> refusal;
};

/// Reads a POST's body when it is at most `limit` bytes. A longer one is read to its end and dropped
/// (the connection stays usable and the client gets the refusal, not a reset), up to `hard_limit`
/// (the server's: httplib skips a longer Content-Length itself, and stops a chunked body there).
/// `job`: the route carries a job, so its size is the packing's (the field the page shows it at).
Body read_body(const httplib::Request& req, httplib::Response& res, const httplib::ContentReader& read,
               std::size_t limit, std::size_t hard_limit, bool job) {
  Body body;
  std::uint64_t received = 0;
  const auto take = [&](const char* data, std::size_t n) {
    received += n;
    if (received <= limit) body.text.append(data, n);
    return received <= hard_limit;
  };
  // httplib reads a multipart body only with a part callback; the CSRF rule refuses it after.
  const bool complete = req.is_multipart_form_data()
                            ? read([](const httplib::MultipartFormData&) { return true; }, take)
                            : read(take);
  const bool sized = req.has_header("Content-Length");
  const std::uint64_t size = sized ? req.get_header_value<std::uint64_t>("Content-Length") : received;
  if (size > limit || res.status == 413) {
    const std::string value = sized ? std::to_string(size) + " bytes" : "more than " + std::to_string(limit) + " bytes";
    const std::string where = "POST " + req.path.substr(0, 100);
    body.text.clear();
    if (job) {
      const std::string allowed = "at most " + std::to_string(limit) + " bytes for the whole job (" + where +
                                  ": dem-server --max-message-bytes, as on the gRPC port)";
      const FieldViolation v{"packing", "a request of " + value, allowed};
      body.refusal = HttpError{413, v.field + " = " + v.value + ": allowed " + v.allowed, v};
    } else {
      body.refusal = HttpError{413, "the body = " + value + ": allowed at most " + std::to_string(limit) + " bytes (" +
                                        where + " carries no job)"};
    }
  } else if (!complete) {
    body.refusal = HttpError{400, "the body = " + std::to_string(received) + " bytes, cut short: allowed a complete body "
                                  "(the connection failed, or its chunked encoding was broken)"};
  }
  return body;
}

/// A request body in protobuf's JSON mapping (as the API answers: lowerCamelCase or proto names);
/// unknown fields refused. `what` names it in the error.
template <class Message>
Message from_json_body(const std::string& body, const std::string& what) {
  Message m;
  google::protobuf::util::JsonParseOptions options;
  options.ignore_unknown_fields = false;
  const auto status = google::protobuf::util::JsonStringToMessage(body.empty() ? "{}" : body, &m, options);
  if (!status.ok())
    throw HttpError{400, "the body: allowed a JSON " + what + " (" + std::string(status.message()).substr(0, 300) + ")"};
  return m;
}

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
  r.set_newest_first(query_integer(req, "newest_first", 0, 1, 0) == 1);
  return r;
}

std::string checked_name(const std::string& what, const std::string& name, std::size_t max_length) {
  if (!valid_resource_name(name, max_length))
    throw HttpError{400, what + " = \"" + name.substr(0, max_length) + "\": allowed 1.." + std::to_string(max_length) +
                             " characters of letters, digits, '.', '_', '-'"};
  return name;
}

/// A field of JobSpec a sweep may list: a number (not a list, not a message), by its wire path
/// ("material.contact_modulus_pa"). Throws a 400 naming it otherwise.
const google::protobuf::FieldDescriptor* sweep_field(const std::string& path) {
  using google::protobuf::FieldDescriptor;
  const google::protobuf::Descriptor* d = v1::JobSpec::descriptor();
  const FieldDescriptor* f = nullptr;
  std::size_t from = 0;
  for (;;) {
    const std::size_t dot = path.find('.', from);
    f = d ? d->FindFieldByName(path.substr(from, dot == std::string::npos ? std::string::npos : dot - from)) : nullptr;
    if (f == nullptr || f->is_repeated()) break;
    if (dot == std::string::npos) break;
    d = f->message_type();
    from = dot + 1;
  }
  const bool number = f && !f->is_repeated() &&
                      (f->cpp_type() == FieldDescriptor::CPPTYPE_DOUBLE || f->cpp_type() == FieldDescriptor::CPPTYPE_INT32 ||
                       f->cpp_type() == FieldDescriptor::CPPTYPE_INT64 || f->cpp_type() == FieldDescriptor::CPPTYPE_UINT64);
  if (!number)
    throw invalid_field(path, shown_text(path, 100),
                        "a number field of dem.v1.JobSpec by its wire name (e.g. rd, sigma3_pa, material.friction_deg)");
  return f;
}

/// One list item as the text expand_sweep works on (exact: doubles with 17 digits).
std::string sweep_item(const std::string& field, const google::protobuf::FieldDescriptor* f, const nlohmann::json& v) {
  using google::protobuf::FieldDescriptor;
  const auto refuse = [&](const std::string& allowed) {
    return invalid_field(field, v.dump().substr(0, 80), allowed);
  };
  if (f->cpp_type() == FieldDescriptor::CPPTYPE_DOUBLE) {
    if (!v.is_number()) throw refuse("a list of numbers (SI, as on the wire)");
    char buf[40];
    std::snprintf(buf, sizeof buf, "%.17g", v.get<double>());
    return buf;
  }
  if (f->cpp_type() == FieldDescriptor::CPPTYPE_UINT64) {
    if (!v.is_number_unsigned()) throw refuse("a list of integers 0..18446744073709551615");
    return std::to_string(v.get<std::uint64_t>());
  }
  const std::int64_t lo = f->cpp_type() == FieldDescriptor::CPPTYPE_INT32 ? INT32_MIN : INT64_MIN;
  const std::int64_t hi = f->cpp_type() == FieldDescriptor::CPPTYPE_INT32 ? INT32_MAX : INT64_MAX;
  if (!v.is_number_integer() || (v.is_number_unsigned() && v.get<std::uint64_t>() > static_cast<std::uint64_t>(hi)) ||
      (!v.is_number_unsigned() && (v.get<std::int64_t>() < lo || v.get<std::int64_t>() > hi)))
    throw refuse("a list of integers " + std::to_string(lo) + ".." + std::to_string(hi));
  return std::to_string(v.get<std::int64_t>());
}

/// Sets the field at `path` of `spec` from its item text (sweep_item's).
void set_sweep_field(v1::JobSpec& spec, const std::string& path, const std::string& text) {
  using google::protobuf::FieldDescriptor;
  google::protobuf::Message* m = &spec;
  std::size_t from = 0;
  for (std::size_t dot; (dot = path.find('.', from)) != std::string::npos; from = dot + 1) {
    const FieldDescriptor* f = m->GetDescriptor()->FindFieldByName(path.substr(from, dot - from));
    m = m->GetReflection()->MutableMessage(m, f);
  }
  const FieldDescriptor* f = m->GetDescriptor()->FindFieldByName(path.substr(from));
  const google::protobuf::Reflection* r = m->GetReflection();
  switch (f->cpp_type()) {
    case FieldDescriptor::CPPTYPE_DOUBLE: r->SetDouble(m, f, std::strtod(text.c_str(), nullptr)); break;
    case FieldDescriptor::CPPTYPE_INT32: r->SetInt32(m, f, static_cast<std::int32_t>(std::stoll(text))); break;
    case FieldDescriptor::CPPTYPE_INT64: r->SetInt64(m, f, std::stoll(text)); break;
    case FieldDescriptor::CPPTYPE_UINT64: r->SetUInt64(m, f, std::stoull(text)); break;
    default: throw std::logic_error("sweep field " + path + " is not a number");
  }
}

/// demctl's default sweep name: sweep-<UTC time>.
std::string default_sweep_name() {
  const std::time_t now = std::time(nullptr);
  std::tm utc{};
  gmtime_r(&now, &utc);
  char buf[64];
  std::strftime(buf, sizeof buf, "sweep-%Y%m%d-%H%M%S", &utc);
  return buf;
}

/// The CSRF rule of a POST (http_dashboard.hpp): JSON only, and from this server's own origin when
/// the browser names one. Throws a 403.
void require_same_site(const httplib::Request& req) {
  const std::string type = req.get_header_value("Content-Type");
  if (type.rfind("application/json", 0) != 0)
    throw HttpError{403, "POST " + req.path.substr(0, 100) + ": allowed only with 'Content-Type: application/json' (got " +
                             shown_text(type, 60) + "): a cross-site form may not act"};
  if (!req.has_header("Origin")) return;
  const std::string origin = req.get_header_value("Origin");
  const std::string host = req.get_header_value("Host");
  if (origin != "http://" + host && origin != "https://" + host)
    throw HttpError{403, "POST " + req.path.substr(0, 100) + ": Origin " + shown_text(origin, 100) +
                             " is not this dashboard's (" + shown_text(host, 100) + "): cross-site requests may not act"};
}

}  // namespace

Dashboard::Dashboard(Store& store, SampleHub& hub, JobService& jobs, const Authorizer* auth, Metrics metrics, Log log,
                     std::size_t max_job_body_bytes)
    : store_(store),
      hub_(hub),
      jobs_(jobs),
      auth_(auth),
      metrics_(std::move(metrics)),
      log_(std::move(log)),
      max_job_body_bytes_(std::max(max_job_body_bytes, kMaxBodyBytes)) {}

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
  // The largest body of any route (httplib skips a longer Content-Length and answers 413); each POST
  // route keeps to its own limit (read_body).
  server_->set_payload_max_length(max_job_body_bytes_);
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
  using Run = std::function<std::string(const Caller&)>;
  const auto serve = [this](const RpcMethod& method, const char* content_type, const httplib::Request& req,
                            httplib::Response& res, const Run& run) {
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
      if (req.method == "POST") require_same_site(req);
      reply(res, 200, run(caller), content_type);
    } catch (const HttpError& e) {
      reply(res, e.status, refusal_json(e.message, e.violation));
    } catch (const RequestError& e) {
      reply(res, http_status(e.code()), refusal_json(e.what(), e.violation()));
    } catch (const std::exception& e) {
      log_("HTTP " + req.path + ": internal error: " + e.what());
      reply(res, 500, error_json(std::string("internal error: ") + e.what()));
    }
  };
  const auto route = [serve](const RpcMethod& method, const char* content_type, Handler handler) {
    return [serve, method, content_type, handler = std::move(handler)](const httplib::Request& req,
                                                                       httplib::Response& res) {
      serve(method, content_type, req, res, [&](const Caller& by) { return handler(req, by); });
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
  // Actions (POST; JSON bodies or none): the owner rule applies. The body is read first, whole and
  // within the route's limit (`job`: a job's, else kMaxBodyBytes), whatever the token, so the
  // connection stays in step; a body over the limit is refused after the token's check.
  using Action = std::function<std::string(const httplib::Request&, const std::string& body, const Caller&)>;
  const auto action = [this, serve, &http](const std::string& pattern, const RpcMethod& method, bool job, Action handler) {
    const std::size_t limit = job ? max_job_body_bytes_ : kMaxBodyBytes;
    http.Post(pattern, [this, serve, method, job, limit, handler = std::move(handler)](
                           const httplib::Request& req, httplib::Response& res, const httplib::ContentReader& read) {
      const Body body = read_body(req, res, read, limit, max_job_body_bytes_, job);
      serve(method, "application/json", req, res, [&](const Caller& by) {
        if (body.refusal) throw *body.refusal;
        return handler(req, body.text, by);
      });
    });
  };

  action(R"(/api/jobs/([^/]+)/cancel)", rpc::kCancelJob, false,
         [this](const httplib::Request& req, const std::string&, const Caller& by) {
           return job_json(store_.cancel(path_id(req, "job id"), by));
         });
  action(R"(/api/campaigns/([^/]+)/cancel)", rpc::kCancelCampaign, false,
         [this](const httplib::Request& req, const std::string&, const Caller& by) {
           const std::int64_t id = path_id(req, "campaign id");
           store_.cancel_campaign(id, by);
           return to_json(campaign_view(store_, id));
         });
  // Submissions: SubmitJob's and StartCampaign's code (JobService), with their roles.
  action("/api/jobs", rpc::kSubmitJob, true, [this](const httplib::Request&, const std::string& body, const Caller& by) {
    v1::SubmitJobResponse r = jobs_.submit(from_json_body<v1::SubmitJobRequest>(body, "dem.v1.SubmitJobRequest"), by);
    if (r.has_job()) r.mutable_job()->mutable_spec()->clear_packing();
    return to_json(r);
  });
  action("/api/sweeps", rpc::kSubmitJob, true,
         [this](const httplib::Request&, const std::string& body, const Caller& by) { return submit_sweep(body, by); });
  action("/api/campaigns", rpc::kStartCampaign, false,
         [this](const httplib::Request&, const std::string& body, const Caller& by) {
           return to_json(jobs_.start_campaign(
               from_json_body<v1::StartCampaignRequest>(body, "dem.v1.StartCampaignRequest"), by));
         });
  // What the page needs to show only what the token may do (the actions check again when called).
  http.Get("/api/session", route(rpc::kListJobs, "application/json", [this](const httplib::Request& req, const Caller& by) {
             const bool has = req.has_header("Authorization");
             const std::string value = has ? req.get_header_value("Authorization") : std::string();
             const auto may = [&](const RpcMethod& m) {
               return auth_ == nullptr || auth_->permits(has ? &value : nullptr, m.path);
             };
             return nlohmann::json{{"name", by.name},
                                   {"open", auth_ == nullptr || auth_->open()},
                                   {"actsOnAll", by.acts_on_all},
                                   {"may",
                                    {{"submitJob", may(rpc::kSubmitJob)},
                                     {"cancelJob", may(rpc::kCancelJob)},
                                     {"startCampaign", may(rpc::kStartCampaign)},
                                     {"cancelCampaign", may(rpc::kCancelCampaign)}}}}
                 .dump();
           }));
  api("/api/defaults", rpc::kGetDefaults, [](const httplib::Request& req) {
    const v1::JobKind kind = kind_param(query_text(req, "kind"));
    return to_json(defaults_view(kind == v1::JOB_KIND_UNSPECIFIED ? v1::JOB_KIND_TRIAXIAL : kind));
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

  http.set_error_handler([this](const httplib::Request& req, httplib::Response& res) {
    if (!res.body.empty()) return;  // a handler's own error
    if (res.status == 404) {
      reply(res, 404, error_json("no such path: " + req.path.substr(0, 200)));
    } else if (res.status == 413) {  // a body no route reads (read_body refuses the routes' own)
      reply(res, 413, error_json("the body = " + req.get_header_value("Content-Length").substr(0, 20) +
                                 " bytes: allowed at most " + std::to_string(max_job_body_bytes_) + " bytes"));
    } else {
      reply(res, res.status, error_json("HTTP " + std::to_string(res.status)));
    }
  });
}

std::string Dashboard::submit_sweep(const std::string& body, const Caller& caller) {
  nlohmann::json in;
  try {
    in = nlohmann::json::parse(body.empty() ? "{}" : body);
  } catch (const nlohmann::json::exception& e) {
    throw HttpError{400, std::string("the body: allowed a JSON object {\"name\", \"spec\", \"lists\"} (") + e.what() + ")"};
  }
  const auto refuse = [](const std::string& why) {
    return HttpError{400, "the body: " + why + ": allowed {\"name\": NAME (default sweep-<UTC time>), \"spec\": a "
                          "dem.v1.JobSpec, \"lists\": {FIELD: [values in SI], ...}}"};
  };
  if (!in.is_object()) throw refuse("not an object");
  for (const auto& [key, value] : in.items())
    if (key != "name" && key != "spec" && key != "lists") throw refuse("unknown member " + shown_text(key, 40));
  if (in.contains("name") && !in["name"].is_string()) throw refuse("name is not a string");
  if (in.contains("lists") && !in["lists"].is_object()) throw refuse("lists is not an object");
  const std::string name = in.value("name", std::string());
  v1::SubmitJobRequest one;
  one.set_sweep(name.empty() ? default_sweep_name() : name);
  if (in.contains("spec"))
    *one.mutable_spec() = from_json_body<v1::JobSpec>(in["spec"].dump(), "dem.v1.JobSpec (\"spec\")");

  // The lists as demctl sweep's flag texts, keyed by wire field: the same expansion (the product, in
  // the order of the names, the last varying fastest; at most kMaxSweepJobs jobs).
  demctl::FlagTexts lists;
  if (in.contains("lists")) {
    for (const auto& [field, values] : in["lists"].items()) {
      const google::protobuf::FieldDescriptor* f = sweep_field(field);
      if (!values.is_array() || values.empty())
        throw invalid_field(field, values.dump().substr(0, 80), "a non-empty list of numbers (SI, as on the wire)");
      std::string text;
      for (const nlohmann::json& v : values) {
        const std::string item = sweep_item(field, f, v);
        text += (text.empty() ? "" : ",") + item;
      }
      lists.text[field] = text;
      lists.given.insert(field);
    }
  }
  std::vector<demctl::FlagTexts> combinations;
  try {
    combinations = demctl::expand_sweep(lists);
  } catch (const demctl::UsageError& e) {
    throw invalid_argument(e.what());
  }
  std::vector<v1::SubmitJobRequest> requests;
  for (const demctl::FlagTexts& c : combinations) {
    v1::SubmitJobRequest r = one;
    for (const std::string& field : c.given) set_sweep_field(*r.mutable_spec(), field, c.text.at(field));
    requests.push_back(std::move(r));
  }
  // Every job checked before any is submitted (as demctl and the Python client do, validate_only).
  for (std::size_t k = 0; k < requests.size(); ++k) {
    v1::SubmitJobRequest check = requests[k];
    check.set_validate_only(true);
    try {
      jobs_.submit(check, caller);
    } catch (const RequestError& e) {
      std::string which;
      for (const std::string& field : combinations[k].given)
        which += (which.empty() ? "" : ", ") + field + " = " + combinations[k].text.at(field);
      throw RequestError(e.code(),
                         "sweep job " + std::to_string(k + 1) + " of " + std::to_string(requests.size()) +
                             (which.empty() ? "" : " (" + which + ")") + ": " + e.what(),
                         e.violation());
    }
  }
  nlohmann::json ids = nlohmann::json::array();
  for (const v1::SubmitJobRequest& r : requests) ids.push_back(std::to_string(jobs_.submit(r, caller).job().id()));
  return nlohmann::json{{"sweep", one.sweep()}, {"jobIds", ids}}.dump();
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
