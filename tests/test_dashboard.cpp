// The web dashboard and /metrics (server/http_dashboard.hpp): in-process pieces (worker rates, the
// metrics text, --http parsing and refusal), then dem-server and dem-worker as real processes on
// loopback, read over HTTP with httplib::Client and compared with the gRPC view; last the page in
// headless Chromium (tests/dashboard_browser.py). Every process is killed and reaped by its guard,
// every wait has a deadline.
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <httplib.h>
#include <sys/stat.h>

#include <chrono>
#include <map>
#include <regex>
#include <set>

#include "dem/v1/dem.grpc.pb.h"
#include "listen_address.hpp"
#include "metrics.hpp"
#include "service_fixture.hpp"
#include "worker_rates.hpp"

using namespace service_test;
namespace v1 = dem::v1;
using dem::server::WorkerRates;
using test_support::Clock;

namespace {

// ---------------------------------------------------------------------------------------------
// In-process

TEST(WorkerRates, SphereStepsPerSecondFromConsecutiveReports) {
  WorkerRates rates(std::chrono::seconds(60));
  const auto t0 = WorkerRates::Clock::now();
  rates.begin("lease-a", "w1", 1000);
  rates.observe("lease-a", 100, t0);                               // the baseline
  EXPECT_TRUE(rates.rates(t0).empty());                            // one report says nothing of speed
  rates.observe("lease-a", 600, t0 + std::chrono::seconds(2));     // 500 steps x 1000 spheres / 2 s
  auto r = rates.rates(t0 + std::chrono::seconds(2));
  ASSERT_EQ(r.size(), 1u);
  EXPECT_DOUBLE_EQ(r.at("w1"), 250000.0);
  // A burst closer than kMinInterval is folded into the next report.
  rates.observe("lease-a", 610, t0 + std::chrono::milliseconds(2050));
  EXPECT_DOUBLE_EQ(rates.rates(t0 + std::chrono::seconds(3)).at("w1"), 250000.0);
  rates.observe("lease-a", 1600, t0 + std::chrono::seconds(4));    // 1000 steps in 2 s
  EXPECT_DOUBLE_EQ(rates.rates(t0 + std::chrono::seconds(4)).at("w1"), 500000.0);
  // A step count that goes back (a new stage counting anew) starts over without a rate of its own.
  rates.observe("lease-a", 10, t0 + std::chrono::seconds(5));
  EXPECT_DOUBLE_EQ(rates.rates(t0 + std::chrono::seconds(5)).at("w1"), 500000.0);
  // Step 0 (a stage's first report) and unknown leases are ignored.
  rates.observe("lease-a", 0, t0 + std::chrono::seconds(6));
  rates.observe("nobody", 5000, t0 + std::chrono::seconds(6));
  EXPECT_EQ(rates.rates(t0 + std::chrono::seconds(6)).size(), 1u);
}

TEST(WorkerRates, LatestLeasePerWorkerAndForgetting) {
  WorkerRates rates(std::chrono::seconds(10));
  const auto t0 = WorkerRates::Clock::now();
  rates.begin("a", "w1", 10);
  rates.begin("b", "w1", 20);
  rates.begin("c", "w2", 1);
  rates.observe("a", 1, t0);
  rates.observe("a", 11, t0 + std::chrono::seconds(1));  // 100/s
  rates.observe("b", 1, t0);
  rates.observe("b", 2, t0 + std::chrono::seconds(2));   // 10/s, later: w1's current rate
  rates.observe("c", 1, t0);
  rates.observe("c", 5, t0 + std::chrono::seconds(1));   // 4/s
  auto r = rates.rates(t0 + std::chrono::seconds(2));
  EXPECT_DOUBLE_EQ(r.at("w1"), 10.0);
  EXPECT_DOUBLE_EQ(r.at("w2"), 4.0);
  rates.end("b");
  EXPECT_DOUBLE_EQ(rates.rates(t0 + std::chrono::seconds(2)).at("w1"), 100.0);
  // Not heard of within forget_after: not shown, and dropped at the next report.
  EXPECT_TRUE(rates.rates(t0 + std::chrono::seconds(30)).empty());
  rates.observe("c", 9, t0 + std::chrono::seconds(30));
  EXPECT_FALSE(rates.knows("a"));
  EXPECT_FALSE(rates.knows("c"));
}

TEST(WorkerRates, SphereCountOfASpecAndOfAPacking) {
  v1::JobSpec spec;
  spec.mutable_sample()->set_elements(300);
  spec.mutable_sample()->set_spheres_per_element(3);
  EXPECT_EQ(dem::server::sphere_count(spec), 900);
  spec.set_packing("# box 0 0 0 1 1 1\n0.1 0.1 0.1 0.05 -1\n\n  # comment\n0.2 0.2 0.2 0.05 4\n0.3 0.2 0.2 0.05 4");
  EXPECT_EQ(dem::server::sphere_count(spec), 3);
}

/// One parsed sample line of the text format.
struct MetricLine {
  std::string name, labels;
  double value;
};

/// Parses the Prometheus text format strictly enough to catch malformed output: every sample's metric
/// has # HELP and # TYPE before it, names and label sets are well formed, values are numbers.
std::vector<MetricLine> parse_prometheus(const std::string& text, std::map<std::string, std::string>* types = nullptr) {
  static const std::regex help(R"(# HELP ([a-zA-Z_:][a-zA-Z0-9_:]*) .+)");
  static const std::regex type(R"(# TYPE ([a-zA-Z_:][a-zA-Z0-9_:]*) (gauge|counter|histogram|summary|untyped))");
  static const std::regex sample(
      R"(([a-zA-Z_:][a-zA-Z0-9_:]*)(\{((?:[a-zA-Z_][a-zA-Z0-9_]*="(?:[^"\\]|\\.)*",?)*)\})? (\S+))");
  std::set<std::string> helped;
  std::map<std::string, std::string> typed;
  std::vector<MetricLine> out;
  for (const std::string& line : lines_of(text)) {
    std::smatch m;
    if (std::regex_match(line, m, help)) {
      helped.insert(m[1]);
    } else if (std::regex_match(line, m, type)) {
      EXPECT_TRUE(helped.count(m[1])) << "TYPE before HELP: " << line;
      typed[m[1]] = m[2];
    } else if (std::regex_match(line, m, sample)) {
      EXPECT_TRUE(typed.count(m[1])) << "sample without # TYPE: " << line;
      std::size_t used = 0;
      const double v = std::stod(m[4].str(), &used);
      EXPECT_EQ(used, m[4].str().size()) << line;
      out.push_back({m[1], m[3], v});
    } else {
      ADD_FAILURE() << "not a line of the text format: '" << line << "'";
    }
  }
  EXPECT_TRUE(!text.empty() && text.back() == '\n');
  if (types) *types = typed;
  return out;
}

double metric(const std::vector<MetricLine>& lines, const std::string& name, const std::string& labels = "") {
  for (const MetricLine& l : lines)
    if (l.name == name && l.labels == labels) return l.value;
  throw std::runtime_error("no metric " + name + "{" + labels + "}");
}

TEST(Metrics, TextFormatParsesBackWithEveryStateAndEscapedLabels) {
  dem::server::MetricsSnapshot m;
  m.jobs = {{v1::JOB_STATE_WAITING, 1}, {v1::JOB_STATE_QUEUED, 4}, {v1::JOB_STATE_RUNNING, 2},
            {v1::JOB_STATE_SUCCEEDED, 10}, {v1::JOB_STATE_FAILED, 0}, {v1::JOB_STATE_CANCELLED, 0}};
  m.campaigns = {{v1::CAMPAIGN_STATE_RUNNING, 1}, {v1::CAMPAIGN_STATE_SUCCEEDED, 0}};
  m.worker_sphere_steps_per_second = {{"host:1", 1.5e6}, {"we\"ird\\name\n", 2}};
  m.leases_expired_total = 3;
  m.samples_received_total = 1234;
  m.start_time_seconds = 1765000000.25;
  std::map<std::string, std::string> types;
  const auto lines = parse_prometheus(dem::server::prometheus_text(m), &types);
  EXPECT_EQ(metric(lines, "dem_jobs", "state=\"queued\""), 4);
  EXPECT_EQ(metric(lines, "dem_jobs", "state=\"failed\""), 0);
  EXPECT_EQ(metric(lines, "dem_queue_depth"), 4);
  EXPECT_EQ(metric(lines, "dem_queue_waiting"), 1);
  EXPECT_EQ(metric(lines, "dem_campaigns", "state=\"running\""), 1);
  EXPECT_EQ(metric(lines, "dem_worker_sphere_steps_per_second", "worker=\"host:1\""), 1.5e6);
  EXPECT_EQ(metric(lines, "dem_worker_sphere_steps_per_second", "worker=\"we\\\"ird\\\\name\\n\""), 2);
  EXPECT_EQ(metric(lines, "dem_leases_expired_total"), 3);
  EXPECT_EQ(metric(lines, "dem_samples_received_total"), 1234);
  EXPECT_EQ(metric(lines, "dem_server_start_time_seconds"), 1765000000.25);
  EXPECT_EQ(types.at("dem_jobs"), "gauge");
  EXPECT_EQ(types.at("dem_leases_expired_total"), "counter");
  EXPECT_EQ(types.at("dem_samples_received_total"), "counter");
}

TEST(HttpAddress, ParsesHostPortAndBarePorts) {
  using dem::server::parse_http_address;
  EXPECT_EQ(parse_http_address("8080").host, "127.0.0.1");
  EXPECT_EQ(parse_http_address("8080").port, 8080);
  EXPECT_EQ(parse_http_address(":0").host, "127.0.0.1");
  EXPECT_EQ(parse_http_address(":0").port, 0);
  EXPECT_EQ(parse_http_address("0.0.0.0:9000").host, "0.0.0.0");
  EXPECT_EQ(parse_http_address("[::1]:81").host, "::1");
  EXPECT_EQ(parse_http_address("[::1]:81").text(), "[::1]:81");
  EXPECT_EQ(parse_http_address("localhost:5").text(), "localhost:5");
  for (const std::string bad : {"", "host:", "65536", "12ab", "-1", "::1:80", "[::1:80", "1.2.3.4:123456"}) {
    try {
      parse_http_address(bad);
      ADD_FAILURE() << "accepted --http " << bad;
    } catch (const std::invalid_argument& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find("--http = \"" + bad + "\""), std::string::npos) << what;
      EXPECT_NE(what.find("PORT 0..65535"), std::string::npos) << what;
    }
  }
}

TEST(HttpAddress, OpenServersStayOnLoopback) {
  using dem::server::open_listener_refusal;
  EXPECT_FALSE(open_listener_refusal("--http", "127.0.0.1:0", false, false));
  EXPECT_FALSE(open_listener_refusal("--http", "[::1]:0", false, false));
  EXPECT_FALSE(open_listener_refusal("--http", "0.0.0.0:0", true, false));  // tokens
  EXPECT_FALSE(open_listener_refusal("--http", "0.0.0.0:0", false, true));  // --allow-unauthenticated
  const auto refusal = open_listener_refusal("--http", "0.0.0.0:8080", false, false);
  ASSERT_TRUE(refusal);
  EXPECT_NE(refusal->find("0.0.0.0:8080 without --tokens (--http)"), std::string::npos) << *refusal;
  EXPECT_NE(refusal->find("--allow-unauthenticated"), std::string::npos) << *refusal;
}

// ---------------------------------------------------------------------------------------------
// Real processes

const std::string kReadToken = "read-0123456789abcdef0123456789abcdef01";
const std::string kWorkerToken = "worker-0123456789abcdef0123456789abcdef";
const std::string kSubmitToken = "submit-0123456789abcdef0123456789abcdef";
const std::string kOtherSubmitToken = "bob-0123456789abcdef0123456789abcdef0123";
const std::string kAdminToken = "admin-0123456789abcdef0123456789abcdef0";

bool is_ended(const std::string& state) { return state == "succeeded" || state == "failed" || state == "cancelled"; }

/// A packing in ../shared/bench's format as YADE writes it (10 digits): one clump of `per_clump`
/// tangent spheres in a row along x in each of cells^3 cells of [0,1]^3, apart from the other
/// clumps and the walls. 20 cells of 3: 8,000 elements, 24,000 lines, ~1.7 MB (clu24k.txt's size).
std::string clump_packing(int cells, int per_clump) {
  const double cell = 1.0 / cells;
  const double r = 0.9 * cell / (2 * per_clump);
  std::string p = "# box 0 0 0 1 1 1\n";
  char line[128];
  int clump = 0;
  for (int i = 0; i < cells; ++i)
    for (int j = 0; j < cells; ++j)
      for (int k = 0; k < cells; ++k, ++clump)
        for (int s = 0; s < per_clump; ++s) {
          const double x = (i + 0.5) * cell + (2 * s - (per_clump - 1)) * r;
          std::snprintf(line, sizeof line, "%.9e %.9e %.9e %.9e %d\n", x, (j + 0.5) * cell, (k + 0.5) * cell, r,
                        per_clump > 1 ? clump : -1);
          p += line;
        }
  return p;
}

class DashboardTest : public ServiceTest {
 protected:
  /// dem-server with --http 127.0.0.1:0 (and `extra`); waits for both lines on stdout.
  void start_dashboard_server(const std::vector<std::string>& extra = {}) { start_with(extra, "http"); }
  void start_dashboard_server_tls(const std::vector<std::string>& extra) { start_with(extra, "https"); }
  void start_with(const std::vector<std::string>& extra, const std::string& scheme) {
    const fs::path out = file("server.out");
    server_ = Process(cat({DEM_SERVER_PATH, "--listen", "127.0.0.1:0", "--db", db_.string(), "--http", "127.0.0.1:0"},
                          extra),
                      out, file("server.err"));
    const std::string dash = "dem-server dashboard on " + scheme + "://";
    const bool up = poll_until(
        [&] { return read_text(out).find(dash) != std::string::npos || server_.exited(); }, 30s);
    const std::string text = read_text(out);
    if (!up || text.find(dash) == std::string::npos)
      throw std::runtime_error("dem-server did not start: " + text + server_.err());
    const std::string listening = "dem-server listening on ";
    address_ = text.substr(listening.size(), text.find('\n') - listening.size());
    const std::size_t at = text.find(dash) + dash.size();
    const std::string hostport = text.substr(at, text.find('/', at) - at);
    http_port_ = std::stoi(hostport.substr(hostport.rfind(':') + 1));
  }
  std::unique_ptr<httplib::Client> client(std::chrono::seconds timeout = 40s) {
    auto c = std::make_unique<httplib::Client>("127.0.0.1", http_port_);
    c->set_read_timeout(timeout.count(), 0);
    c->set_connection_timeout(5, 0);
    return c;
  }
  /// GET `path` (with a bearer token when given): status and body; throws when no answer came.
  std::pair<int, std::string> get(const std::string& path, const std::string& token = {}) {
    return answer("GET " + path, client()->Get(path.c_str(), bearer(token)));
  }
  /// POST `path` without a body (the API's actions): status and body; throws when no answer came.
  std::pair<int, std::string> post(const std::string& path, const std::string& token = {}) {
    return answer("POST " + path, client()->Post(path.c_str(), bearer(token), "", "application/json"));
  }
  static httplib::Headers bearer(const std::string& token) {
    httplib::Headers headers;
    if (!token.empty()) headers.emplace("Authorization", "Bearer " + token);
    return headers;
  }
  static std::pair<int, std::string> answer(const std::string& request, const httplib::Result& res) {
    if (!res) throw std::runtime_error(request + ": " + httplib::to_string(res.error()));
    return {res->status, res->body};
  }
  /// GET that must answer 200 with JSON.
  json get_json(const std::string& path, const std::string& token = {}) {
    const auto [status, body] = get(path, token);
    if (status != 200) throw std::runtime_error("GET " + path + ": HTTP " + std::to_string(status) + " " + body);
    return json::parse(body);
  }
  std::unique_ptr<v1::JobService::Stub> stub() {
    return v1::JobService::NewStub(grpc::CreateChannel(address_, grpc::InsecureChannelCredentials()));
  }
  static std::unique_ptr<grpc::ClientContext> context() {
    auto c = std::make_unique<grpc::ClientContext>();
    c->set_deadline(std::chrono::system_clock::now() + 30s);
    return c;
  }
  /// ListJobs over gRPC (with a bearer token when given).
  v1::ListJobsResponse grpc_jobs(const std::string& token = {}) {
    v1::ListJobsRequest req;
    req.set_page_size(1000);
    v1::ListJobsResponse resp;
    auto c = context();
    if (!token.empty()) c->AddMetadata("authorization", "Bearer " + token);
    const grpc::Status s = stub()->ListJobs(c.get(), req, &resp);
    if (!s.ok()) throw std::runtime_error("ListJobs: " + s.error_message());
    return resp;
  }
  std::vector<MetricLine> metrics(const std::string& token = {}) {
    const auto [status, body] = get("/metrics", token);
    if (status != 200) throw std::runtime_error("/metrics: HTTP " + std::to_string(status) + " " + body);
    return parse_prometheus(body);
  }
  /// Polls /api/jobs/ID until its state (lower case) satisfies `done`.
  json wait_http_job(long id, const std::function<bool(const std::string&)>& done, std::chrono::seconds timeout) {
    json j;
    const bool ok = poll_until(
        [&] {
          j = get_json("/api/jobs/" + std::to_string(id));
          return done(state_of(j));
        },
        timeout);
    if (!ok) throw std::runtime_error("job " + std::to_string(id) + " not there in time: " + j.dump());
    return j;
  }
  static std::string state_of(const json& job) {
    std::string s = job.at("state").get<std::string>().substr(std::string("JOB_STATE_").size());
    for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return s;
  }
  fs::path write_tokens() {
    const fs::path p = root_ / "tokens";
    std::ofstream(p) << "viewer read " << kReadToken << "\nw1 worker " << kWorkerToken << "\nalice submit "
                     << kSubmitToken << "\nbob submit " << kOtherSubmitToken << "\nroot admin " << kAdminToken << "\n";
    ::chmod(p.c_str(), 0600);
    return p;
  }
  // A hyperbolic q-eps1 curve with a contracting-then-dilating eps_v, imported with demctl as NAME
  // (sigma3 20 kPa, RD 50 %) through the submit token.
  void import_experiment(const std::string& name, const std::string& sigma3_kpa = "20") {
    {
      std::ofstream csv(root_ / "exp.csv");
      csv << "eps1,q,eps_v\n";
      for (int i = 0; i <= 60; ++i) {
        const double e = 0.05 * i;  // percent
        csv << e << "," << 60.0 * e / (0.4 + e) << "," << -0.3 * e + 0.1 * e * e << "\n";
      }
    }
    Process imp({DEMCTL_PATH, "experiment", "import", (root_ / "exp.csv").string(), "--sigma3", sigma3_kpa, "--rd", "50",
                 "--name", name},
                file("import.out"), file("import.err"), {"DEMCTL_SERVER=" + address_, "DEMCTL_TOKEN=" + kSubmitToken});
    ASSERT_EQ(imp.wait_or_kill(60s), 0) << imp.err();
  }
  /// Where a browser test's screenshot NAME goes: $DEM_DASHBOARD_SHOTS (a folder to keep them in)
  /// if set, else the test's own folder; created.
  fs::path shot_path(const std::string& name) {
    const char* keep = std::getenv("DEM_DASHBOARD_SHOTS");
    const fs::path dir = keep ? fs::path(keep) : root_;
    fs::create_directories(dir);
    return dir / name;
  }
  /// Runs tests/dashboard_browser.py on this server's dashboard with `args` (the script's own deadline
  /// 240 s, killed at 300 s) and expects it to succeed; its account of what it did goes to the log.
  void run_browser(const std::vector<std::string>& args) {
    Process browser(cat({"/usr/bin/python3", DASHBOARD_BROWSER_SCRIPT, "--url",
                         "http://127.0.0.1:" + std::to_string(http_port_) + "/", "--timeout", "240"},
                        args),
                    file("browser.out"), file("browser.err"));
    const int code = browser.wait_or_kill(300s);
    EXPECT_EQ(code, 0) << browser.out() << browser.err();
    std::cerr << browser.out();
  }

  int http_port_ = 0;
};

TEST_F(DashboardTest, RefusesAnOpenNonLoopbackDashboardAndABadAddress) {
  const auto run = [&](const std::vector<std::string>& http) {
    Process p(cat({DEM_SERVER_PATH, "--listen", "127.0.0.1:0", "--db", db_.string()}, http), file("out"), file("err"));
    Result r;
    r.code = p.wait_or_kill(30s);
    r.err = p.err();
    return r;
  };
  Result r = run({"--http", "0.0.0.0:0"});
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_NE(r.err.find("refusing to listen on 0.0.0.0:0 without --tokens (--http)"), std::string::npos) << r.err;
  r = run({"--http", "localhost:99999"});
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_NE(r.err.find("--http = \"localhost:99999\""), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(db_)) << "refused before the database was touched";
}

TEST_F(DashboardTest, TokensAndRolesOfTheApiTheStaticPageIsOpen) {
  start_dashboard_server({"--tokens", write_tokens().string()});
  // The page and its scripts: no token (they hold no data).
  for (const char* path : {"/", "/index.html", "/app.js", "/style.css"}) {
    const auto [status, body] = get(path);
    EXPECT_EQ(status, 200) << path;
    EXPECT_FALSE(body.empty()) << path;
  }
  EXPECT_NE(get("/").second.find("<script src=\"/app.js\">"), std::string::npos);
  for (const char* path : {"/api/jobs", "/api/jobs/1", "/api/jobs/1/samples", "/api/sweeps", "/api/sweeps/x",
                           "/api/campaigns", "/api/campaigns/1", "/api/experiments", "/api/experiments/x", "/api/defaults",
                           "/api/session", "/metrics"}) {
    auto [status, body] = get(path);
    EXPECT_EQ(status, 401) << path << " " << body;
    EXPECT_NE(json::parse(body).at("error").get<std::string>().find("Authorization: Bearer"), std::string::npos);
    std::tie(status, body) = get(path, "not-a-token-0123456789abcdef0123456789");
    EXPECT_EQ(status, 401) << path;
    EXPECT_EQ(json::parse(body).at("error"), "invalid token");
    std::tie(status, body) = get(path, kWorkerToken);  // a worker token has no read role
    EXPECT_EQ(status, 403) << path << " " << body;
    EXPECT_NE(json::parse(body).at("error").get<std::string>().find("needs role read"), std::string::npos) << body;
    std::tie(status, body) = get(path, kReadToken);
    // Authorized: 200, or 404 for the ids and names that do not exist.
    EXPECT_TRUE(status == 200 || status == 404) << path << " " << status << " " << body;
    if (status == 404) {
      EXPECT_TRUE(json::parse(body).contains("error")) << body;
    }
    std::tie(status, body) = get(path, kSubmitToken);  // submit implies read
    EXPECT_TRUE(status == 200 || status == 404) << path << " " << status;
  }
  // No token in any log.
  server_.signal(SIGTERM);
  ASSERT_EQ(server_.wait_or_kill(30s), 0) << server_.err();
  const std::string err = server_.err();
  for (const std::string& t : {kReadToken, kWorkerToken, kSubmitToken}) EXPECT_EQ(err.find(t), std::string::npos);
  EXPECT_NE(err.find("ListJobs refused"), std::string::npos) << err;
}

// The API's cancel actions (issue 23): the role of CancelJob / CancelCampaign, then the owner rule:
// alice cancels her job, bob (submit) may not, the admin token cancels anyone's; errors are JSON.
TEST_F(DashboardTest, CancelThroughTheApiActsOnlyOnWhatTheTokenOwns) {
  start_dashboard_server({"--tokens", write_tokens().string()});
  const fs::path alice = root_ / "alice.token";
  std::ofstream(alice) << kSubmitToken << "\n";
  for (const char* elements : {"100", "101"}) {
    const Result r = demctl({"submit", "porosity-bounds", "--model", "1R", "--elements", elements, "--token-file",
                             alice.string()});
    ASSERT_EQ(r.code, 0) << r.err;
  }
  const auto error_of = [](const std::string& body) { return json::parse(body).at("error").get<std::string>(); };
  auto [status, body] = post("/api/jobs/1/cancel");
  EXPECT_EQ(status, 401) << body;
  std::tie(status, body) = post("/api/jobs/1/cancel", kReadToken);
  EXPECT_EQ(status, 403) << body;
  EXPECT_NE(error_of(body).find("needs role submit"), std::string::npos) << body;
  std::tie(status, body) = post("/api/jobs/1/cancel", kOtherSubmitToken);
  EXPECT_EQ(status, 403) << body;
  EXPECT_NE(error_of(body).find("job 1 belongs to token 'alice': token 'bob' may act only on what it owns"),
            std::string::npos)
      << body;
  EXPECT_EQ(state_of(get_json("/api/jobs/1", kReadToken)), "queued");
  std::tie(status, body) = post("/api/jobs/1/cancel", kSubmitToken);
  ASSERT_EQ(status, 200) << body;
  EXPECT_EQ(state_of(json::parse(body)), "cancelled");
  EXPECT_EQ(json::parse(body).at("spec").value("packing", ""), "");  // left out, as GET /api/jobs/{id} does
  std::tie(status, body) = post("/api/jobs/1/cancel", kSubmitToken);
  EXPECT_EQ(status, 409) << body;
  EXPECT_NE(error_of(body).find("already been cancelled"), std::string::npos) << body;
  std::tie(status, body) = post("/api/jobs/2/cancel", kAdminToken);
  EXPECT_EQ(status, 200) << body;
  EXPECT_EQ(state_of(get_json("/api/jobs/2", kReadToken)), "cancelled");
  std::tie(status, body) = post("/api/jobs/99/cancel", kSubmitToken);
  EXPECT_EQ(status, 404) << body;
  std::tie(status, body) = post("/api/jobs/x/cancel", kSubmitToken);
  EXPECT_EQ(status, 400) << body;
  std::tie(status, body) = post("/api/campaigns/1/cancel", kSubmitToken);
  EXPECT_EQ(status, 404) << body;
  EXPECT_NE(error_of(body).find("campaign 1 not found"), std::string::npos) << body;
  std::tie(status, body) = post("/api/campaigns/1/cancel", kReadToken);
  EXPECT_EQ(status, 403) << body;
}

// Issue 22: the dashboard acts. POST /api/jobs, /api/sweeps and /api/campaigns run SubmitJob's and
// StartCampaign's code with their roles; a refusal names its wire field as data; POSTs are JSON from
// this origin only (CSRF); /api/session says what a token may do; /api/jobs lists newest first.
TEST_F(DashboardTest, SubmitsJobsSweepsAndCampaignsThroughTheApiWithRolesAndFieldRefusals) {
  start_dashboard_server({"--tokens", write_tokens().string()});
  const auto error_of = [](const std::string& body) { return json::parse(body).at("error").get<std::string>(); };
  const auto post_json = [&](const std::string& path, const json& body, const std::string& token,
                             const std::string& type = "application/json", const std::string& origin = {}) {
    httplib::Headers headers = bearer(token);
    if (!origin.empty()) headers.emplace("Origin", origin);
    return answer("POST " + path, client()->Post(path.c_str(), headers, body.dump(), type.c_str()));
  };
  // The defaults are GetDefaults' (the same as demctl's flags).
  const json defaults = get_json("/api/defaults?kind=triaxial", kReadToken);
  v1::GetDefaultsRequest gd;
  gd.set_kind(v1::JOB_KIND_TRIAXIAL);
  v1::Defaults wire_defaults;
  {
    auto c = context();
    c->AddMetadata("authorization", "Bearer " + kReadToken);
    ASSERT_TRUE(stub()->GetDefaults(c.get(), gd, &wire_defaults).ok());
  }
  EXPECT_EQ(defaults.at("job").at("sample").at("elements"), wire_defaults.job().sample().elements());
  EXPECT_EQ(defaults.at("campaign").at("settings").at("budget"), wire_defaults.campaign().settings().budget());
  EXPECT_EQ(get("/api/defaults?kind=x", kReadToken).first, 400);

  // What each token may do.
  json session = get_json("/api/session", kReadToken);
  EXPECT_EQ(session.at("name"), "viewer");
  EXPECT_EQ(session.at("may").at("submitJob"), false);
  EXPECT_EQ(session.at("may").at("startCampaign"), false);
  session = get_json("/api/session", kSubmitToken);
  EXPECT_EQ(session.at("name"), "alice");
  EXPECT_EQ(session.at("may").at("submitJob"), true);
  EXPECT_EQ(session.at("may").at("cancelCampaign"), true);
  EXPECT_EQ(get("/api/session", kWorkerToken).first, 403);

  json spec = defaults.at("job");
  spec["sample"]["spheresPerElement"] = 1;
  spec["sample"]["angularity"] = 0;
  spec["sample"]["elements"] = 100;
  spec["rd"] = 0.5;
  spec["sigma3Pa"] = 20e3;
  // Roles: read may not submit; the body must be JSON from this origin.
  auto [status, body] = post_json("/api/jobs", {{"spec", spec}}, kReadToken);
  EXPECT_EQ(status, 403) << body;
  EXPECT_NE(json::parse(body).at("error").get<std::string>().find("needs role submit"), std::string::npos) << body;
  std::tie(status, body) = post_json("/api/jobs", {{"spec", spec}}, "");
  EXPECT_EQ(status, 401) << body;
  std::tie(status, body) = post_json("/api/jobs", {{"spec", spec}}, kSubmitToken, "text/plain");
  EXPECT_EQ(status, 403) << body;
  EXPECT_NE(error_of(body).find("Content-Type: application/json"), std::string::npos) << body;
  std::tie(status, body) = post_json("/api/jobs", {{"spec", spec}}, kSubmitToken, "application/json", "http://evil.example");
  EXPECT_EQ(status, 403) << body;
  EXPECT_NE(error_of(body).find("cross-site"), std::string::npos) << body;
  std::tie(status, body) = post("/api/jobs/1/cancel", kSubmitToken);  // the existing actions too: no job yet
  EXPECT_EQ(status, 404) << body;
  EXPECT_EQ(grpc_jobs(kReadToken).jobs_size(), 0) << "nothing refused was stored";

  // A job: validate_only stores nothing; then it is stored, owned by the token.
  std::tie(status, body) = post_json("/api/jobs", {{"spec", spec}, {"validateOnly", true}}, kSubmitToken);
  ASSERT_EQ(status, 200) << body;
  EXPECT_FALSE(json::parse(body).contains("job")) << body;
  std::tie(status, body) = post_json("/api/jobs", {{"spec", spec}}, kSubmitToken,
                                     "application/json", "http://127.0.0.1:" + std::to_string(http_port_));
  ASSERT_EQ(status, 200) << body;
  const json job = json::parse(body).at("job");
  EXPECT_EQ(job.at("owner"), "alice");
  EXPECT_EQ(job.at("spec").at("sigma3Pa"), 20e3);
  // A refusal names its field as data (the wire name), as the gRPC status details do.
  json bad = spec;
  bad["sigma3Pa"] = -5e3;
  std::tie(status, body) = post_json("/api/jobs", {{"spec", bad}}, kSubmitToken);
  ASSERT_EQ(status, 400) << body;
  json refusal = json::parse(body);
  EXPECT_EQ(refusal.at("field"), "sigma3_pa") << body;
  EXPECT_FALSE(refusal.at("allowed").get<std::string>().empty()) << body;
  EXPECT_EQ(refusal.at("message"), refusal.at("error"));
  std::tie(status, body) = post_json("/api/jobs", {{"spec", spec}, {"nonsense", 1}}, kSubmitToken);
  EXPECT_EQ(status, 400) << body;

  // A sweep: the lists by wire field (SI), expanded as demctl sweep does (the names in order, the last
  // varying fastest); every combination checked before any is submitted.
  json lists = {{"sigma3_pa", {20e3, 30e3}}, {"rd", {0.5, 0.6}}};
  const int jobs_before = grpc_jobs(kReadToken).jobs_size();  // the job, its bounds and preparation jobs
  json refused_lists = lists;
  refused_lists["sigma3_pa"] = {20e3, -1.0};
  std::tie(status, body) = post_json("/api/sweeps", {{"name", "api-sweep"}, {"spec", spec}, {"lists", refused_lists}},
                                     kSubmitToken);
  ASSERT_EQ(status, 400) << body;
  EXPECT_EQ(json::parse(body).at("field"), "sigma3_pa") << body;
  EXPECT_NE(error_of(body).find("sweep job 2 of 4"), std::string::npos) << body;
  EXPECT_EQ(grpc_jobs(kReadToken).jobs_size(), jobs_before) << "no job of a refused sweep";
  std::tie(status, body) = post_json("/api/sweeps", {{"name", "api-sweep"}, {"spec", spec}, {"lists", {{"sample", {1}}}}},
                                     kSubmitToken);
  EXPECT_EQ(status, 400) << body;
  EXPECT_EQ(json::parse(body).at("field"), "sample") << body;
  std::tie(status, body) = post_json("/api/sweeps", {{"name", "api-sweep"}, {"spec", spec}, {"lists", lists}}, kReadToken);
  EXPECT_EQ(status, 403) << body;
  std::tie(status, body) = post_json("/api/sweeps", {{"name", "api-sweep"}, {"spec", spec}, {"lists", lists}}, kSubmitToken);
  ASSERT_EQ(status, 200) << body;
  const json sweep = json::parse(body);
  EXPECT_EQ(sweep.at("sweep"), "api-sweep");
  ASSERT_EQ(sweep.at("jobIds").size(), 4u) << body;
  const json swept = get_json("/api/sweeps/api-sweep", kReadToken).at("jobs");
  ASSERT_EQ(swept.size(), 4u);
  const std::vector<std::pair<double, double>> expected = {{0.5, 20e3}, {0.5, 30e3}, {0.6, 20e3}, {0.6, 30e3}};
  for (std::size_t k = 0; k < 4; ++k) {
    EXPECT_EQ(swept[k].at("id"), sweep["jobIds"][k]);
    EXPECT_EQ(swept[k].at("spec").at("rd"), expected[k].first) << k;
    EXPECT_EQ(swept[k].at("spec").at("sigma3Pa"), expected[k].second) << k;
  }

  // Newest first, in pages going to older jobs (the sweep's last job is the newest); the default
  // order is unchanged.
  std::vector<std::string> ascending, descending;
  const json listed = get_json("/api/jobs?page_size=1000", kReadToken);
  for (const json& j : listed.at("jobs")) ascending.push_back(j.at("id"));
  std::string page_token;
  do {
    const json page = get_json("/api/jobs?newest_first=1&page_size=2" +
                                   (page_token.empty() ? std::string() : "&page_token=" + page_token),
                               kReadToken);
    EXPECT_LE(page.at("jobs").size(), 2u);
    for (const json& j : page.at("jobs")) descending.push_back(j.at("id"));
    page_token = page.at("nextPageToken");
  } while (!page_token.empty() && descending.size() < 100);
  ASSERT_GE(ascending.size(), 5u);
  EXPECT_EQ(ascending.front(), "1");
  EXPECT_EQ(descending, std::vector<std::string>(ascending.rbegin(), ascending.rend()));
  EXPECT_EQ(descending.front(), sweep["jobIds"][3].get<std::string>());
  EXPECT_EQ(get("/api/jobs?newest_first=2", kReadToken).first, 400);

  // A campaign on an imported experiment: StartCampaign's code, role and refusals.
  ASSERT_NO_FATAL_FAILURE(import_experiment("exp-1"));
  json campaign = defaults.at("campaign");
  campaign["experiment"] = "exp-1";
  campaign["base"]["sample"]["elements"] = 100;
  campaign["settings"]["budget"] = 2;
  campaign["settings"]["candidatesPerRound"] = 1;
  std::tie(status, body) = post_json("/api/campaigns", {{"spec", campaign}}, kReadToken);
  EXPECT_EQ(status, 403) << body;
  json bad_campaign = campaign;
  bad_campaign["settings"]["candidatesPerRound"] = -3;
  std::tie(status, body) = post_json("/api/campaigns", {{"spec", bad_campaign}}, kSubmitToken);
  ASSERT_EQ(status, 400) << body;
  EXPECT_EQ(json::parse(body).value("field", ""), "settings.candidates_per_round") << body;
  std::tie(status, body) = post_json("/api/campaigns", {{"spec", campaign}}, kSubmitToken);
  ASSERT_EQ(status, 200) << body;
  const json started = json::parse(body);
  EXPECT_EQ(started.at("state"), "CAMPAIGN_STATE_RUNNING");
  EXPECT_EQ(started.at("owner"), "alice");
  EXPECT_EQ(started.at("spec").at("base").at("sigma3Pa"), 20e3);  // the experiment's
  std::tie(status, body) = post("/api/campaigns/" + started.at("id").get<std::string>() + "/cancel", kSubmitToken);
  EXPECT_EQ(status, 200) << body;
}

// Issue 22: a job from the page may carry a packing as big as one sent over gRPC: the body limit of
// POST /api/jobs and /api/sweeps is dem-server --max-message-bytes (here its least, 2 MiB), the other
// POSTs keep 1 MiB. A body over its limit gets a 413 naming its size and the limit (for a job, as the
// packing's refusal, the field the page shows it at), also a chunked one, and the server goes on.
TEST_F(DashboardTest, JobBodiesMayCarryAPackingUpToTheGrpcLimitOtherBodiesOneMebibyte) {
  const std::size_t limit = 2u << 20;
  start_dashboard_server({"--max-message-bytes", std::to_string(limit)});
  const auto post_body = [&](const std::string& path, const std::string& body) {
    return answer("POST " + path, client()->Post(path.c_str(), body, "application/json"));
  };
  json spec = get_json("/api/defaults?kind=triaxial").at("job");
  spec["sigma3Pa"] = 20e3;  // no rd: the packing is sheared as it is

  // 8,000 clumps of 3 (clu24k.txt's size): over the old 1 MiB, within 2 MiB. Stored as sent.
  const std::string packing = clump_packing(20, 3);
  ASSERT_GT(packing.size(), 1u << 20);
  spec["packing"] = packing;
  spec["packingName"] = "clumps8k.txt";
  auto [status, body] = post_body("/api/jobs", json{{"spec", spec}}.dump());
  ASSERT_EQ(status, 200) << body.substr(0, 2000);
  const std::string id = json::parse(body).at("job").at("id");
  EXPECT_EQ(json::parse(body).at("job").at("spec").at("packing"), "") << "the API shows no packings";
  v1::GetJobRequest gj;
  gj.set_id(std::stol(id));
  v1::Job stored;
  ASSERT_TRUE(stub()->GetJob(context().get(), gj, &stored).ok());
  EXPECT_TRUE(stored.spec().packing() == packing) << stored.spec().packing().size() << " bytes stored";
  EXPECT_EQ(stored.spec().packing_name(), "clumps8k.txt");
  EXPECT_EQ(post("/api/jobs/" + id + "/cancel").first, 200);

  // Over the limit: refused with the packing's field, value and allowed; nothing stored.
  const int jobs_before = grpc_jobs().jobs_size();
  spec["packing"] = packing + "# padding\n" + std::string(limit - packing.size(), '#') + "\n";
  const std::string too_big = json{{"spec", spec}}.dump();
  for (const std::string path : {"/api/jobs", "/api/sweeps"}) {
    std::tie(status, body) = post_body(path, too_big);
    ASSERT_EQ(status, 413) << path << " " << body;
    const json refusal = json::parse(body);
    EXPECT_EQ(refusal.at("field"), "packing") << body;
    EXPECT_EQ(refusal.at("value"), "a request of " + std::to_string(too_big.size()) + " bytes") << body;
    EXPECT_NE(refusal.at("allowed").get<std::string>().find("at most " + std::to_string(limit) + " bytes"),
              std::string::npos) << body;
    EXPECT_NE(refusal.at("allowed").get<std::string>().find("--max-message-bytes"), std::string::npos) << body;
  }
  EXPECT_EQ(grpc_jobs().jobs_size(), jobs_before);

  // The other POSTs keep 1 MiB: with a length, and chunked (no length, which httplib alone lets through).
  const std::string campaign = json{{"spec", {{"experiment", std::string(1u << 20, 'x')}}}}.dump();
  std::tie(status, body) = post_body("/api/campaigns", campaign);
  ASSERT_EQ(status, 413) << body;
  EXPECT_EQ(json::parse(body).at("error"), "the body = " + std::to_string(campaign.size()) +
                                               " bytes: allowed at most 1048576 bytes (POST /api/campaigns carries no job)");
  std::size_t sent = 0;
  const httplib::Result chunked = client()->Post(
      "/api/campaigns", {},
      [&](std::size_t, httplib::DataSink& sink) {
        const std::string piece(64 << 10, ' ');
        sink.write(piece.data(), piece.size());
        sent += piece.size();
        if (sent >= (3u << 19)) sink.done();  // 1.5 MiB: past the route's limit, read to its end
        return true;
      },
      "application/json");
  std::tie(status, body) = answer("POST /api/campaigns (chunked)", chunked);
  EXPECT_EQ(status, 413) << body;
  EXPECT_NE(json::parse(body).at("error").get<std::string>().find("more than 1048576 bytes"), std::string::npos) << body;
  std::tie(status, body) = post_body("/api/jobs/1/cancel", std::string((1u << 20) + 1, ' '));
  EXPECT_EQ(status, 413) << body;
  // Still serving, and a small POST as before.
  EXPECT_EQ(get("/api/session").first, 200);
  std::tie(status, body) = post("/api/jobs/" + id + "/cancel");
  EXPECT_EQ(status, 409) << body;  // already cancelled
}

TEST_F(DashboardTest, EveryEndpointReturnsJsonMatchingTheGrpcView) {
  start_dashboard_server();
  start_workers(1);
  std::vector<std::string> other = kSmall;  // another material: --phi 25 instead of kSmall's 30
  *(std::find(other.begin(), other.end(), "--phi") + 1) = "25";
  const std::vector<std::string> where = {"--rd", "50", "--sigma3", "20", "--sweep", "dash-sweep"};
  const long a = submit(cat(cat({"triaxial"}, kSmall), where));
  const long b = submit(cat(cat({"triaxial"}, other), where));
  wait_job(b, [](const json& j) { return is_ended(j["state"]); }, 300s);
  wait_job(a, [](const json& j) { return is_ended(j["state"]); }, 300s);

  // Jobs: the same ids and states as ListJobs.
  const v1::ListJobsResponse grpc = grpc_jobs();
  const json jobs = get_json("/api/jobs?page_size=1000");
  ASSERT_EQ(jobs.at("jobs").size(), static_cast<std::size_t>(grpc.jobs_size()));
  for (int i = 0; i < grpc.jobs_size(); ++i) {
    EXPECT_EQ(jobs["jobs"][i].at("id"), std::to_string(grpc.jobs(i).id()));  // int64: a string in the JSON mapping
    EXPECT_EQ(jobs["jobs"][i].at("state"), v1::JobState_Name(grpc.jobs(i).state()));
    EXPECT_EQ(jobs["jobs"][i].at("sweep"), grpc.jobs(i).sweep());
  }
  EXPECT_EQ(get_json("/api/jobs?state=succeeded&kind=triaxial").at("jobs").size(), 2u);
  EXPECT_EQ(get_json("/api/jobs?sweep=dash-sweep").at("jobs").size(), 2u);
  // Paged like ListJobs.
  const json page = get_json("/api/jobs?page_size=1");
  ASSERT_EQ(page.at("jobs").size(), 1u);
  const json next = get_json("/api/jobs?page_size=1&page_token=" + page.at("nextPageToken").get<std::string>());
  EXPECT_EQ(next.at("jobs")[0].at("id"), std::to_string(grpc.jobs(1).id()));

  const json job = get_json("/api/jobs/" + std::to_string(a));
  EXPECT_EQ(job.at("state"), "JOB_STATE_SUCCEEDED");
  EXPECT_GT(job.at("macro").at("e0Pa").get<double>(), 0);
  const json samples = get_json("/api/jobs/" + std::to_string(a) + "/samples?after=0");
  const long count = std::stol(job.at("sampleCount").get<std::string>());
  ASSERT_EQ(samples.at("samples").size(), static_cast<std::size_t>(count));
  EXPECT_EQ(samples.at("lastSeq"), count);
  EXPECT_EQ(samples.at("more"), false);
  EXPECT_EQ(samples.at("samples")[0].at("seq"), "1");
  const json tail = get_json("/api/jobs/" + std::to_string(a) + "/samples?after=" + std::to_string(count - 2) + "&limit=1");
  EXPECT_EQ(tail.at("samples").size(), 1u);
  EXPECT_EQ(tail.at("more"), true);

  const json sweeps = get_json("/api/sweeps");
  ASSERT_EQ(sweeps.at("sweeps").size(), 1u);
  EXPECT_EQ(sweeps["sweeps"][0].at("name"), "dash-sweep");
  EXPECT_EQ(sweeps["sweeps"][0].at("jobs"), 2);
  const json sweep = get_json("/api/sweeps/dash-sweep");
  ASSERT_EQ(sweep.at("jobs").size(), 2u);
  EXPECT_EQ(sweep["jobs"][0].at("id"), std::to_string(a));

  // An experiment and a campaign (cancelled at once: its view is what matters here).
  v1::ImportExperimentRequest imp;
  v1::Experiment* e = imp.mutable_experiment();
  e->set_name("dash-exp");
  e->set_sigma3_pa(20e3);
  e->set_rd(0.5);
  for (int i = 0; i <= 100; ++i) {
    const double eps = 0.04 * i / 100;
    v1::ExperimentPoint* p = e->add_points();
    p->set_eps1(eps);
    p->set_q_pa(22e3 * eps / (0.004 + eps));
    p->set_eps_v(-0.4 * eps + 12.0 * eps * eps);
  }
  v1::Experiment stored;
  ASSERT_TRUE(stub()->ImportExperiment(context().get(), imp, &stored).ok());
  v1::GetJobRequest gj;
  gj.set_id(a);
  v1::Job base;
  ASSERT_TRUE(stub()->GetJob(context().get(), gj, &base).ok());
  v1::StartCampaignRequest sc;
  sc.mutable_spec()->set_experiment("dash-exp");
  *sc.mutable_spec()->mutable_base() = base.spec();
  sc.mutable_spec()->mutable_base()->clear_bounds();
  sc.mutable_spec()->mutable_base()->mutable_sample()->set_spheres_per_element(2);  // campaigns calibrate 2R/3R
  sc.mutable_spec()->mutable_base()->mutable_sample()->set_angularity(0.8);
  sc.mutable_spec()->mutable_base()->mutable_triaxial()->set_final_strain(0);      // the experiment's
  sc.mutable_spec()->mutable_settings()->set_budget(2);
  v1::Campaign campaign;
  const grpc::Status started = stub()->StartCampaign(context().get(), sc, &campaign);
  ASSERT_TRUE(started.ok()) << started.error_message();
  v1::CancelCampaignRequest cc;
  cc.set_id(campaign.id());
  v1::Campaign cancelled;
  ASSERT_TRUE(stub()->CancelCampaign(context().get(), cc, &cancelled).ok());
  const json campaigns = get_json("/api/campaigns");
  ASSERT_EQ(campaigns.at("campaigns").size(), 1u);
  EXPECT_EQ(campaigns["campaigns"][0].at("id"), std::to_string(campaign.id()));
  EXPECT_EQ(campaigns["campaigns"][0].at("state"), "CAMPAIGN_STATE_CANCELLED");
  v1::GetCampaignRequest gc;
  gc.set_id(campaign.id());
  v1::Campaign view;
  ASSERT_TRUE(stub()->GetCampaign(context().get(), gc, &view).ok());
  const json c = get_json("/api/campaigns/" + std::to_string(campaign.id()));
  EXPECT_EQ(c.at("candidates").size(), static_cast<std::size_t>(view.candidates_size()));
  EXPECT_EQ(c.at("spec").at("experiment"), "dash-exp");
  const json exp = get_json("/api/experiments/dash-exp");
  EXPECT_EQ(exp.at("points").size(), 101u);
  EXPECT_EQ(get_json("/api/experiments").at("experiments").size(), 1u);

  // Bad parameters: 400 naming the parameter, the value and the range; unknown: 404.
  const auto expect_error = [&](const std::string& path, int status, const std::string& part) {
    const auto [code, body] = get(path);
    EXPECT_EQ(code, status) << path << " " << body;
    const json j = json::parse(body);
    EXPECT_NE(j.at("error").get<std::string>().find(part), std::string::npos) << path << ": " << body;
  };
  expect_error("/api/jobs/abc", 400, "job id = \"abc\": allowed an integer 1 to 9223372036854775807");
  expect_error("/api/jobs/0", 400, "job id = \"0\"");
  expect_error("/api/jobs/99999", 404, "99999");
  expect_error("/api/jobs/99999/samples", 404, "99999");
  expect_error("/api/jobs/1/samples?wait_ms=30001", 400, "wait_ms = \"30001\": allowed an integer 0 to 30000");
  expect_error("/api/jobs/1/samples?after=-1", 400, "after = \"-1\"");
  expect_error("/api/jobs?state=bogus", 400, "state = \"bogus\": allowed waiting, queued");
  expect_error("/api/jobs?kind=x", 400, "kind = \"x\": allowed porosity-bounds");
  expect_error("/api/jobs?page_size=5000", 400, "page_size = \"5000\": allowed an integer 0 to 1000");
  expect_error("/api/jobs?page_token=zz", 400, "page_token");
  expect_error("/api/sweeps/no-such", 404, "no-such");
  expect_error("/api/sweeps/bad%20name", 400, "sweep = \"bad name\"");
  expect_error("/api/campaigns/x", 400, "campaign id");
  expect_error("/api/campaigns/77", 404, "77");
  expect_error("/api/experiments/nope", 404, "nope");
  expect_error("/api/nothing", 404, "no such path");
}

TEST_F(DashboardTest, LongPollReturnsNewSamplesAsTheyStreamAndWaitsNoLongerThanAsked) {
  // The default lease: a 2 s lease leaves a heartbeat (1 s) one second of slack, which a loaded
  // machine can eat (this test failed once under load with it; lease expiry is not its subject).
  start_dashboard_server();
  const long id = submit(cat({"triaxial"}, kLong));
  // Queued, no worker: nothing new, so the poll returns empty after about wait_ms.
  auto t0 = Clock::now();
  json r = get_json("/api/jobs/" + std::to_string(id) + "/samples?after=0&wait_ms=700");
  double waited = std::chrono::duration<double>(Clock::now() - t0).count();
  EXPECT_TRUE(r.at("samples").empty());
  EXPECT_EQ(r.at("job").at("state"), "JOB_STATE_QUEUED");
  EXPECT_GE(waited, 0.65);
  EXPECT_LT(waited, 3.0);
  std::cerr << "empty long poll (wait_ms 700) returned after " << waited << " s" << std::endl;

  start_workers(1);
  // Samples stream: each poll with after = the last seq seen returns new ones (or the job's end).
  long last = 0, polls_with_samples = 0;
  double slowest = 0;
  const auto deadline = Clock::now() + 300s;
  bool running_rate_seen = false;
  while (Clock::now() < deadline) {
    t0 = Clock::now();
    r = get_json("/api/jobs/" + std::to_string(id) + "/samples?after=" + std::to_string(last) + "&wait_ms=20000");
    const double took = std::chrono::duration<double>(Clock::now() - t0).count();
    for (const json& s : r.at("samples")) {
      EXPECT_EQ(std::stol(s.at("seq").get<std::string>()), last + 1);
      last = std::stol(s.at("seq").get<std::string>());
    }
    if (!r.at("samples").empty()) {
      ++polls_with_samples;
      slowest = std::max(slowest, took);
      // While it runs: /metrics shows its worker's rate.
      if (!running_rate_seen && polls_with_samples >= 2 && !is_ended(state_of(r.at("job")))) {
        const auto m = metrics();
        for (const MetricLine& l : m)
          running_rate_seen |= l.name == "dem_worker_sphere_steps_per_second" && l.labels == "worker=\"w1\"" && l.value > 0;
        EXPECT_GE(metric(m, "dem_samples_received_total"), static_cast<double>(last));
      }
    }
    EXPECT_LT(took, 21.0);
    if (is_ended(state_of(r.at("job"))) && !r.at("more").get<bool>()) break;
  }
  EXPECT_EQ(state_of(r.at("job")), "succeeded") << r.at("job").dump();
  EXPECT_EQ(last, std::stol(r.at("job").at("sampleCount").get<std::string>()));
  EXPECT_GE(polls_with_samples, 5) << "samples came in a few big batches only";
  EXPECT_TRUE(running_rate_seen);
  std::cerr << polls_with_samples << " polls brought " << last << " samples; slowest " << slowest << " s" << std::endl;
  // An ended job's poll returns at once.
  t0 = Clock::now();
  r = get_json("/api/jobs/" + std::to_string(id) + "/samples?after=" + std::to_string(last) + "&wait_ms=20000");
  EXPECT_LT(std::chrono::duration<double>(Clock::now() - t0).count(), 2.0);
  EXPECT_TRUE(r.at("samples").empty());
}

TEST_F(DashboardTest, MetricsCountJobsByStateAndExpiredLeases) {
  start_dashboard_server({"--lease-timeout-ms", "2000"});
  auto m = metrics();
  for (const char* s : {"waiting", "queued", "running", "succeeded", "failed", "cancelled"})
    EXPECT_EQ(metric(m, "dem_jobs", std::string("state=\"") + s + "\""), 0) << s;
  EXPECT_EQ(metric(m, "dem_leases_expired_total"), 0);
  EXPECT_EQ(metric(m, "dem_queue_depth"), 0);
  const long running = submit(cat({"triaxial"}, kLong));
  const long queued = submit(cat({"triaxial"}, kLong));
  const long cancelled = submit(cat({"triaxial"}, kLong));
  ASSERT_EQ(demctl({"cancel", std::to_string(cancelled)}).code, 0);
  m = metrics();
  EXPECT_EQ(metric(m, "dem_queue_depth"), 2);
  EXPECT_EQ(metric(m, "dem_jobs", "state=\"cancelled\""), 1);
  start_workers(1);
  wait_http_job(running, [](const std::string& s) { return s == "running"; }, 60s);
  // The counts match the jobs by state, one scrape against one listing.
  std::map<std::string, int> by_state;
  const json listing = get_json("/api/jobs");
  for (const json& j : listing.at("jobs")) ++by_state[state_of(j)];
  m = metrics();
  for (const char* s : {"waiting", "queued", "running", "succeeded", "failed", "cancelled"})
    EXPECT_EQ(metric(m, "dem_jobs", std::string("state=\"") + s + "\""), by_state[s]) << s;
  EXPECT_EQ(metric(m, "dem_queue_depth"), 1);
  // A worker SIGKILLed mid-job: its lease expires (2 s) and the counter says so.
  ASSERT_TRUE(poll_until([&] { return std::stol(get_json("/api/jobs/" + std::to_string(running)).at("sampleCount").get<std::string>()) > 0; }, 120s));
  workers_[0].kill_and_reap();
  ASSERT_TRUE(poll_until([&] { return metric(metrics(), "dem_leases_expired_total") >= 1; }, 30s));
  m = metrics();
  EXPECT_EQ(metric(m, "dem_leases_expired_total"), 1);
  EXPECT_EQ(metric(m, "dem_queue_depth"), 2);  // queued again
  // Scrape time, for the record.
  const auto t0 = Clock::now();
  for (int i = 0; i < 20; ++i) metrics();
  std::cerr << "/metrics scrape: " << std::chrono::duration<double, std::milli>(Clock::now() - t0).count() / 20
            << " ms each" << std::endl;
  (void)queued;
}

TEST_F(DashboardTest, SigtermEndsOpenLongPollsAndExitsCleanly) {
  start_dashboard_server();
  const long id = submit(cat({"triaxial"}, kLong));  // queued: its poll waits
  std::atomic<int> answered{0};
  std::vector<std::thread> polls;
  for (int i = 0; i < 3; ++i) {
    polls.emplace_back([&, port = http_port_] {
      httplib::Client c("127.0.0.1", port);
      c.set_read_timeout(40, 0);
      auto res = c.Get(("/api/jobs/" + std::to_string(id) + "/samples?after=0&wait_ms=30000").c_str());
      if (res) ++answered;
    });
  }
  std::this_thread::sleep_for(500ms);  // the polls are in (a bound, not a condition: they answer either way)
  const auto t0 = Clock::now();
  server_.signal(SIGTERM);
  const int code = server_.wait_or_kill(20s);
  const double took = std::chrono::duration<double>(Clock::now() - t0).count();
  for (std::thread& t : polls) t.join();
  EXPECT_EQ(code, 0) << server_.err();
  EXPECT_LT(took, 10.0);
  std::cerr << "SIGTERM with 3 open long polls: exit after " << took << " s, " << answered << " answered" << std::endl;
}

TEST_F(DashboardTest, ServesHttpsWithTheServersCertificate) {
  const fs::path cert = root_ / "cert.pem", key = root_ / "key.pem";
  const std::string openssl = "openssl req -x509 -newkey rsa:2048 -nodes -days 1 -subj /CN=127.0.0.1 -addext "
                              "subjectAltName=IP:127.0.0.1 -keyout " + key.string() + " -out " + cert.string() +
                              " > /dev/null 2>&1";
  ASSERT_EQ(std::system(openssl.c_str()), 0) << "openssl CLI";
  start_dashboard_server_tls({"--tls-cert", cert.string(), "--tls-key", key.string()});
  httplib::SSLClient https("127.0.0.1", http_port_);
  https.set_ca_cert_path(cert.c_str());
  https.enable_server_certificate_verification(true);
  https.set_read_timeout(20, 0);
  auto res = https.Get("/api/jobs");
  ASSERT_TRUE(res) << httplib::to_string(res.error());
  EXPECT_EQ(res->status, 200);
  EXPECT_EQ(json::parse(res->body).at("jobs").size(), 0u);
  // Plain HTTP on the TLS port gets no answer.
  EXPECT_FALSE(client()->Get("/api/jobs"));
}

// ---------------------------------------------------------------------------------------------
// The page in headless Chromium

bool is_png_of_size(const fs::path& p, unsigned* w, unsigned* h) {
  const std::string data = read_text(p);
  const std::string signature = "\x89PNG\r\n\x1a\n";
  if (data.size() < 33 || data.compare(0, 8, signature) != 0 || data.compare(12, 4, "IHDR") != 0) return false;
  const auto be32 = [&](std::size_t at) {
    return (static_cast<unsigned>(static_cast<unsigned char>(data[at])) << 24) |
           (static_cast<unsigned>(static_cast<unsigned char>(data[at + 1])) << 16) |
           (static_cast<unsigned>(static_cast<unsigned char>(data[at + 2])) << 8) |
           static_cast<unsigned>(static_cast<unsigned char>(data[at + 3]));
  };
  *w = be32(16);
  *h = be32(20);
  return *w > 0 && *h > 0;
}

TEST_F(DashboardTest, BrowserWatchesARunningJobsPlotGrow) {
  // Never skipped: a machine without the browser is not set up (deploy/bootstrap.sh installs it).
  const bool chromium = std::system("command -v chromium > /dev/null 2>&1") == 0;
  // Debian's python3 (a python3 earlier on PATH, e.g. pyenv's, may lack Debian's packages).
  const bool websocket = std::system("/usr/bin/python3 -c 'import websocket' > /dev/null 2>&1") == 0;
  ASSERT_TRUE(chromium && websocket) << "the browser test needs chromium and python3-websocket: run deploy/bootstrap.sh"
                                     << (chromium ? "" : " (chromium missing)")
                                     << (websocket ? "" : " (python3-websocket missing)");
  start_dashboard_server({"--tokens", write_tokens().string()});
  // Workers need their token. The jobs shear to 50 % (kLong stops at 5 %): ten times the samples at the
  // same rate, so they are still running when the browser looks, on a machine many times faster than
  // today's (kLong's shear took ~5 s in 2026). The test ends with the browser; teardown stops the jobs.
  workers_.emplace_back(cat({DEM_WORKER_PATH, "--server", address_, "--threads", "1", "--name", "w1"}, {}),
                        file("w1.out"), file("w1.err"), std::vector<std::string>{"DEM_WORKER_TOKEN=" + kWorkerToken});
  // Two workers and two jobs of one sweep (sigma3 20 and 30 kPa): the sweep view overlays both.
  workers_.emplace_back(cat({DEM_WORKER_PATH, "--server", address_, "--threads", "1", "--name", "w2"}, {}),
                        file("w2.out"), file("w2.err"), std::vector<std::string>{"DEM_WORKER_TOKEN=" + kWorkerToken});
  const auto submit_with_token = [&](const std::vector<std::string>& args) {
    Process sub(cat({DEMCTL_PATH, "submit", "triaxial"}, args), file("submit.out"), file("submit.err"),
                {"DEMCTL_SERVER=" + address_, "DEMCTL_TOKEN=" + kSubmitToken});
    if (sub.wait_or_kill(60s) != 0) throw std::runtime_error("submit failed: " + sub.err());
    return std::stol(lines_of(sub.out()).back());
  };
  std::vector<std::string> watched = kLong;
  *(std::find(watched.begin(), watched.end(), "--final-strain") + 1) = "50";
  std::vector<std::string> at30 = watched;
  *(std::find(at30.begin(), at30.end(), "--sigma3") + 1) = "30";
  const long id = submit_with_token(cat(watched, {"--sweep", "browser-sweep"}));
  submit_with_token(cat(at30, {"--sweep", "browser-sweep"}));

  const fs::path job_png = shot_path("dashboard-job.png");
  const fs::path sweep_png = shot_path("dashboard-sweep.png");
  run_browser({"--token", kReadToken, "--job", std::to_string(id), "--sweep", "browser-sweep", "--screenshot",
               job_png.string(), "--sweep-screenshot", sweep_png.string(), "--sweep-curves", "2"});
  unsigned w = 0, h = 0;
  ASSERT_TRUE(is_png_of_size(job_png, &w, &h)) << job_png;
  EXPECT_GE(w, 800u);
  EXPECT_GE(h, 600u);
  ASSERT_TRUE(is_png_of_size(sweep_png, &w, &h)) << sweep_png;
  // The token stays out of the server's log (the page sent it on every call).
  EXPECT_EQ(server_.err().find(kReadToken), std::string::npos);
}

/// The browser (chromium and Debian's python3-websocket): never skipped, a machine without it is not set up.
void require_browser() {
  const bool chromium = std::system("command -v chromium > /dev/null 2>&1") == 0;
  const bool websocket = std::system("/usr/bin/python3 -c 'import websocket' > /dev/null 2>&1") == 0;
  ASSERT_TRUE(chromium && websocket) << "the browser test needs chromium and python3-websocket: run deploy/bootstrap.sh"
                                     << (chromium ? "" : " (chromium missing)")
                                     << (websocket ? "" : " (python3-websocket missing)");
}

// Issue 22: the dashboard acts, in the browser. No worker: every job stays queued, so the test waits
// on nothing that computes (the script polls with deadlines; 240 s for everything). The server takes
// messages of 2 MiB (--max-message-bytes' least), so a packing file of 2.2 MB is over its body limit.
TEST_F(DashboardTest, BrowserSubmitsAJobAndASweepShowsRefusalsAndCancelsWithRolesEnforced) {
  require_browser();
  start_dashboard_server({"--tokens", write_tokens().string(), "--max-message-bytes", std::to_string(2u << 20)});
  const fs::path shot = shot_path("dashboard-act.png");
  // Eight spheres apart from each other and the walls; and one over the limit.
  const fs::path packing = root_ / "tiny-packing.txt", too_big = root_ / "too-big-packing.txt";
  const std::string packing_text =
      "# 8 free spheres, box [0,1]^3\n# columns: x y z r clumpId(-1 if none)\n" + clump_packing(2, 1);
  std::ofstream(packing) << packing_text;
  std::ofstream(too_big) << packing_text << std::string(2200 * 1000, '#') << "\n";
  run_browser({"--mode", "act", "--token", kSubmitToken, "--read-token", kReadToken, "--form-sweep", "form-sweep",
               "--packing-file", packing.string(), "--too-big-packing-file", too_big.string(), "--screenshot",
               shot.string()});
  // What the browser did is what the store holds: the job (cancelled), the one with cycles and
  // snapshots, the sweep's two and the packing's, alice's; the packing as the file has it.
  const v1::ListJobsResponse all = grpc_jobs(kReadToken);
  int triaxial = 0, cancelled = 0, from_packing = 0;
  for (const v1::Job& j : all.jobs()) {
    if (j.spec().kind() != v1::JOB_KIND_TRIAXIAL) continue;
    ++triaxial;
    EXPECT_EQ(j.owner(), "alice");
    if (j.state() == v1::JOB_STATE_CANCELLED) ++cancelled;
    if (j.spec().packing_name().empty()) continue;
    ++from_packing;
    v1::GetJobRequest gj;
    gj.set_id(j.id());
    v1::Job stored;
    auto c = context();
    c->AddMetadata("authorization", "Bearer " + kReadToken);
    ASSERT_TRUE(stub()->GetJob(c.get(), gj, &stored).ok());
    EXPECT_EQ(stored.spec().packing_name(), "tiny-packing.txt");
    EXPECT_EQ(stored.spec().packing(), packing_text);
    EXPECT_EQ(stored.spec().rd(), 0.0);
  }
  EXPECT_EQ(triaxial, 5);
  EXPECT_EQ(cancelled, 1);
  EXPECT_EQ(from_packing, 1);
  for (const std::string& t : {kReadToken, kSubmitToken}) EXPECT_EQ(server_.err().find(t), std::string::npos);
}

// Issue 22: the campaign view's own browser test: an experiment imported with demctl, a campaign
// started on it from the browser (its form's refusal first), its view (state, candidates, the
// experiment's curve), cancelled from there; a read token sees it without actions.
TEST_F(DashboardTest, BrowserStartsACampaignOnAnImportedExperimentAndFollowsItsView) {
  require_browser();
  start_dashboard_server({"--tokens", write_tokens().string()});
  ASSERT_NO_FATAL_FAILURE(import_experiment("exp-browser"));
  // Issue 21 part 6: a campaign on two experiments (started with demctl; no worker, so it stays in
  // its first round), whose view the browser checks too.
  ASSERT_NO_FATAL_FAILURE(import_experiment("exp-browser-40", "40"));
  Process cal({DEMCTL_PATH, "calibrate", "--experiment", "exp-browser,exp-browser-40", "--budget", "4", "--elements", "100"},
              file("calibrate.out"), file("calibrate.err"), {"DEMCTL_SERVER=" + address_, "DEMCTL_TOKEN=" + kSubmitToken});
  ASSERT_EQ(cal.wait_or_kill(60s), 0) << cal.err();
  const std::string several = lines_of(cal.out()).back();
  const fs::path shot = shot_path("dashboard-campaign.png");
  run_browser({"--mode", "campaign", "--token", kSubmitToken, "--read-token", kReadToken, "--experiment",
               "exp-browser", "--screenshot", shot.string(), "--several-campaign", several});
  unsigned w = 0, h = 0;
  EXPECT_TRUE(is_png_of_size(shot, &w, &h)) << shot;
  v1::ListCampaignsResponse campaigns;
  {
    auto c = context();
    c->AddMetadata("authorization", "Bearer " + kReadToken);
    ASSERT_TRUE(stub()->ListCampaigns(c.get(), v1::ListCampaignsRequest(), &campaigns).ok());
  }
  ASSERT_EQ(campaigns.campaigns_size(), 2) << "the browser's and demctl's: the refused form stored none";
  int from_form = 0;
  for (const v1::Campaign& c : campaigns.campaigns()) {
    EXPECT_EQ(c.owner(), "alice");
    if (std::to_string(c.id()) == several) continue;
    ++from_form;
    EXPECT_EQ(c.state(), v1::CAMPAIGN_STATE_CANCELLED);
  }
  EXPECT_EQ(from_form, 1);
}

}  // namespace
