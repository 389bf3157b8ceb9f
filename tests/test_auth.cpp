// Security of dem-server (issue 6): the token file parser and the role table in-process; then real
// processes on loopback (process_support.hpp: every process killed and reaped, every wait bounded):
// the auth matrix over every method of dem.v1.JobService and dem.v1.WorkerService (enumerated from
// the generated descriptors, so a new method is covered without touching this file) × {no token,
// invalid token, submit, read, worker, admin}; no token in the server's log; TLS and mutual TLS with
// certificates made by the openssl CLI; the non-loopback rule.
#include <google/protobuf/descriptor.h>
#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <sys/stat.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "auth.hpp"
#include "dem/v1/dem.grpc.pb.h"
#include "process_support.hpp"

namespace fs = std::filesystem;
using dem::server::Authorizer;
using dem::server::parse_tokens;
using dem::server::TokenFileError;
using test_support::poll_until;
using test_support::Process;
using test_support::read_text;
using namespace std::chrono_literals;

namespace {

const std::string kSubmitToken = "submit-0123456789abcdef0123456789abcdef";
const std::string kReadToken = "read-0123456789abcdef0123456789abcdef01";
const std::string kWorkerToken = "worker-0123456789abcdef0123456789abcdef";
const std::string kAdminToken = "admin-0123456789abcdef0123456789abcdef0";
const std::string kInvalidToken = "nobody-0123456789abcdef0123456789abcdef";
const std::string kOtherSubmitToken = "bob-0123456789abcdef0123456789abcdef0123";

std::string token_file_text() {
  return "# test tokens\n"
         "\n"
         "alice  submit " + kSubmitToken + "\n"
         "   # an indented comment\n"
         "viewer\tread\t" + kReadToken + "\n"
         "w1 worker " + kWorkerToken + "\n"
         "root admin " + kAdminToken + "\n"
         "bob submit " + kOtherSubmitToken + "\n";
}

/// The error of parsing `text`, or "" when it parses.
std::string parse_error(const std::string& text) {
  try {
    parse_tokens(text, "tokens.txt");
  } catch (const TokenFileError& e) {
    return e.what();
  }
  return "";
}

/// "/dem.v1.JobService/SubmitJob", ... for every method of both services, from the descriptors.
std::vector<const google::protobuf::MethodDescriptor*> all_methods() {
  // Touch the generated code so that its descriptors are in the pool.
  (void)dem::v1::SubmitJobRequest::descriptor();
  const auto* pool = google::protobuf::DescriptorPool::generated_pool();
  std::vector<const google::protobuf::MethodDescriptor*> out;
  for (const char* name : {dem::v1::JobService::service_full_name(), dem::v1::WorkerService::service_full_name()}) {
    const google::protobuf::ServiceDescriptor* service = pool->FindServiceByName(name);
    if (service == nullptr) throw std::runtime_error(std::string("no descriptor for ") + name);
    for (int i = 0; i < service->method_count(); ++i) out.push_back(service->method(i));
  }
  return out;
}

std::string path_of(const google::protobuf::MethodDescriptor* m) {
  return "/" + m->service()->full_name() + "/" + m->name();
}

TEST(TokenFile, GoodFileParses) {
  const auto tokens = parse_tokens(token_file_text(), "tokens.txt");
  ASSERT_EQ(tokens.size(), 5u);
  EXPECT_EQ(tokens[0].name, "alice");
  EXPECT_EQ(tokens[0].roles, dem::server::kRoleSubmit);
  EXPECT_EQ(tokens[0].token, kSubmitToken);
  EXPECT_EQ(tokens[1].name, "viewer");
  EXPECT_EQ(tokens[1].roles, dem::server::kRoleRead);
  EXPECT_EQ(tokens[2].roles, dem::server::kRoleWorker);
  EXPECT_EQ(tokens[3].roles, dem::server::kRoleAdmin);
  EXPECT_EQ(tokens[4].name, "bob");
  const auto multi = parse_tokens("ci submit,read,worker " + kAdminToken + "\r\n", "t");
  ASSERT_EQ(multi.size(), 1u);
  EXPECT_EQ(multi[0].roles, dem::server::kRoleSubmit | dem::server::kRoleRead | dem::server::kRoleWorker);
  EXPECT_EQ(multi[0].token, kAdminToken);  // the \r is not part of the token
}

TEST(TokenFile, TheShippedExampleParses) {
  const std::string text = read_text(fs::path(DEM_SOURCE_DIR) / "deploy" / "tokens.example");
  ASSERT_FALSE(text.empty());
  EXPECT_EQ(parse_tokens(text, "tokens.example").size(), 4u);
}

TEST(TokenFile, EveryBadLineIsNamedAndNoTokenIsShown) {
  const std::string good = "a submit " + kSubmitToken + "\n";
  struct Case {
    std::string text;
    std::string expected;  // part of the message, after "tokens.txt:LINE: "
  };
  const std::vector<Case> cases = {
      {good + "b read\n", "tokens.txt:2: 2 fields"},
      {good + "b read " + kReadToken + " extra\n", "tokens.txt:2: 4 fields"},
      {"# c\n" + std::string("b read short-token\n"), "tokens.txt:2: token 'b': 11 characters: allowed 32"},
      {good + "\n" + "b reader " + kReadToken + "\n", "tokens.txt:3: token 'b': unknown role 'reader'"},
      {good + "b read,,worker " + kReadToken + "\n", "tokens.txt:2: token 'b': unknown role"},
      {good + "a read " + kReadToken + "\n", "tokens.txt:2: name 'a' already used on line 1"},
      {good + "b read " + kSubmitToken + "\n", "tokens.txt:2: token 'b' is the same as token 'a'"},
      {good + "b/c read " + kReadToken + "\n", "tokens.txt:2: name: allowed 1 to 64"},
      {good + std::string(65, 'n') + " read " + kReadToken + "\n", "tokens.txt:2: name: allowed 1 to 64"},
      {good + "b read " + std::string(1025, 'x') + "\n", "tokens.txt:2: token 'b': 1025 characters"},
      {good + "b read " + kReadToken + "\x01" + "\n", "tokens.txt:2: token 'b': allowed only printable"},
      {"# only comments\n\n", "tokens.txt: no tokens"},
  };
  for (const Case& c : cases) {
    const std::string e = parse_error(c.text);
    EXPECT_NE(e.find(c.expected), std::string::npos) << "text:\n" << c.text << "error: " << e;
    for (const std::string& t : {kSubmitToken, kReadToken, std::string(1025, 'x')})
      EXPECT_EQ(e.find(t), std::string::npos) << "the error shows a token: " << e;
  }
  // A token in the role field (fields swapped) is not echoed either.
  const std::string swapped = parse_error("b " + kReadToken + " read\n");
  EXPECT_NE(swapped.find("tokens.txt:1: token 'b': unknown role:"), std::string::npos) << swapped;
  EXPECT_EQ(swapped.find(kReadToken), std::string::npos) << swapped;
}

TEST(TokenFile, PermissionsAreChecked) {
  std::string tmpl = (fs::temp_directory_path() / "test_auth.XXXXXX").string();
  ASSERT_NE(::mkdtemp(tmpl.data()), nullptr);
  const fs::path dir = tmpl;
  const fs::path file = dir / "tokens";
  std::ofstream(file) << token_file_text();
  std::vector<std::string> warnings;
  const auto warn = [&](const std::string& w) { warnings.push_back(w); };

  ::chmod(file.c_str(), 0600);
  EXPECT_EQ(dem::server::load_token_file(file, warn).size(), 5u);
  EXPECT_TRUE(warnings.empty());

  ::chmod(file.c_str(), 0644);
  EXPECT_EQ(dem::server::load_token_file(file, warn).size(), 5u);
  ASSERT_EQ(warnings.size(), 1u);
  EXPECT_NE(warnings[0].find("readable by group or others"), std::string::npos) << warnings[0];

  ::chmod(file.c_str(), 0620);
  try {
    dem::server::load_token_file(file, warn);
    ADD_FAILURE() << "a group-writable token file was accepted";
  } catch (const TokenFileError& e) {
    EXPECT_NE(std::string(e.what()).find("writable by group or others"), std::string::npos) << e.what();
  }
  EXPECT_THROW(dem::server::load_token_file(dir / "missing", warn), TokenFileError);
  fs::remove_all(dir);
}

TEST(Authorization, ConstantTimeCompare) {
  using dem::server::constant_time_equal;
  EXPECT_TRUE(constant_time_equal(kAdminToken, kAdminToken));
  EXPECT_FALSE(constant_time_equal(kAdminToken, kAdminToken + "x"));
  EXPECT_FALSE(constant_time_equal(kAdminToken + "x", kAdminToken));
  EXPECT_FALSE(constant_time_equal(kAdminToken.substr(1), kAdminToken));
  EXPECT_FALSE(constant_time_equal("", kAdminToken));
  EXPECT_FALSE(constant_time_equal(kAdminToken, ""));
  EXPECT_TRUE(constant_time_equal("", ""));
  std::string flipped = kAdminToken;
  flipped.back() ^= 1;
  EXPECT_FALSE(constant_time_equal(flipped, kAdminToken));
}

TEST(Authorization, TableCoversEveryMethodOfBothServices) {
  const auto& table = dem::server::method_roles();
  std::set<std::string> described;
  for (const auto* m : all_methods()) {
    described.insert(path_of(m));
    EXPECT_EQ(table.count(path_of(m)), 1u) << path_of(m) << " has no role: only admin may call it";
  }
  for (const auto& [method, role] : table) EXPECT_EQ(described.count(method), 1u) << method << " is not in dem.proto";
}

TEST(Authorization, HeaderChecksInProcess) {
  const Authorizer auth(parse_tokens(token_file_text(), "t"));
  const auto code = [&](const std::string* header, const char* method) {
    return auth.check_header(header, method).error_code();
  };
  const std::string submit = "Bearer " + kSubmitToken, worker = "Bearer " + kWorkerToken,
                    admin = "Bearer " + kAdminToken, bare = kSubmitToken, basic = "Basic " + kSubmitToken;
  EXPECT_EQ(code(nullptr, "/dem.v1.JobService/GetJob"), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(code(&bare, "/dem.v1.JobService/GetJob"), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(code(&basic, "/dem.v1.JobService/GetJob"), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(code(&submit, "/dem.v1.JobService/GetJob"), grpc::StatusCode::OK);  // submit implies read
  EXPECT_EQ(code(&submit, "/dem.v1.WorkerService/Lease"), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_EQ(code(&worker, "/dem.v1.JobService/SubmitJob"), grpc::StatusCode::PERMISSION_DENIED);
  // A method missing from the table: admin only.
  EXPECT_EQ(code(&worker, "/dem.v1.WorkerService/NewMethod"), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_EQ(code(&admin, "/dem.v1.WorkerService/NewMethod"), grpc::StatusCode::OK);
  const std::string lower = "bearer " + kWorkerToken;
  EXPECT_EQ(code(&lower, "/dem.v1.WorkerService/Lease"), grpc::StatusCode::OK);
  // Who calls, for the owner rule: the token's name; only admin acts on what others own.
  dem::server::Caller caller;
  EXPECT_TRUE(auth.check_header(&worker, "/dem.v1.WorkerService/Lease", &caller).ok());
  EXPECT_EQ(caller.name, "w1");
  EXPECT_FALSE(caller.acts_on_all);
  EXPECT_TRUE(auth.check_header(&submit, "/dem.v1.JobService/CancelJob", &caller).ok());
  EXPECT_EQ(caller.name, "alice");
  EXPECT_TRUE(caller.may_act_on("alice"));
  EXPECT_FALSE(caller.may_act_on("bob"));
  EXPECT_FALSE(caller.may_act_on(""));
  EXPECT_TRUE(auth.check_header(&admin, "/dem.v1.JobService/CancelJob", &caller).ok());
  EXPECT_EQ(caller.name, "root");
  EXPECT_TRUE(caller.may_act_on("alice"));
  // Refused: a caller that owns nothing.
  EXPECT_FALSE(auth.check_header(&worker, "/dem.v1.JobService/CancelJob", &caller).ok());
  EXPECT_FALSE(caller.acts_on_all);
  EXPECT_FALSE(caller.may_act_on("alice"));
  // Open (no tokens): everything allowed, no name, acts on everything.
  const Authorizer open;
  EXPECT_TRUE(open.check_header(nullptr, "/dem.v1.JobService/SubmitJob", &caller).ok());
  EXPECT_EQ(caller.name, "");
  EXPECT_TRUE(caller.may_act_on("alice"));
}

// The README's role table (section "Tokens and roles") lists, for each role, exactly the methods
// method_roles() gives it: the code's table is the one source, the README is checked against it.
TEST(Authorization, TheReadmeRoleTableIsTheCodes) {
  const std::string readme = read_text(fs::path(DEM_SOURCE_DIR) / "README.md");
  std::map<std::string, std::set<std::string>> in_readme, in_code;
  for (const auto& [method, role] : dem::server::method_roles())
    in_code[dem::server::role_names(role)].insert(method.substr(method.rfind('/') + 1));
  for (const std::string role : {"read", "submit", "worker"}) {
    const std::string head = "| `" + role + "` | ";
    const std::size_t at = readme.find(head);
    ASSERT_NE(at, std::string::npos) << "README.md has no role table row for " << role;
    const std::size_t end = readme.find(" |", at + head.size());
    std::string cell = readme.substr(at + head.size(), end - at - head.size());
    for (char& c : cell)
      if (c == ',') c = ' ';
    std::istringstream words(cell);
    for (std::string w; words >> w;) in_readme[role].insert(w);
    EXPECT_EQ(in_readme[role], in_code[role]) << "README.md's row for " << role << ": " << cell;
  }
  EXPECT_EQ(in_code.size(), 3u) << "a role the README's table does not have";
}

// --- real processes ------------------------------------------------------------------------------

class AuthProcessTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string tmpl = (fs::temp_directory_path() / "test_auth.XXXXXX").string();
    ASSERT_NE(::mkdtemp(tmpl.data()), nullptr);
    root_ = tmpl;
    tokens_ = root_ / "tokens";
    std::ofstream(tokens_) << token_file_text();
    ::chmod(tokens_.c_str(), 0600);
    for (const auto& [name, token] : std::map<std::string, std::string>{
             {"submit", kSubmitToken}, {"read", kReadToken}, {"worker", kWorkerToken}, {"admin", kAdminToken}}) {
      std::ofstream(root_ / (name + ".token")) << token << "\n";
    }
  }
  void TearDown() override {
    if (HasFailure()) std::cerr << "logs of the test's processes:\n" << test_support::logs_of(root_);
    server_ = Process();
    std::error_code ec;
    fs::remove_all(root_, ec);
  }

  fs::path file(const std::string& stem) { return root_ / (stem + "." + std::to_string(++files_)); }

  /// Starts dem-server with `args` (after --db); waits for its "listening" line. False when it exited.
  bool start_server(const std::vector<std::string>& args, const std::string& listen = "127.0.0.1:0") {
    server_out_ = file("server.out");
    server_err_ = file("server.err");
    std::vector<std::string> argv = {DEM_SERVER_PATH, "--listen", listen, "--db", (root_ / "dem.db").string()};
    argv.insert(argv.end(), args.begin(), args.end());
    server_ = Process(argv, server_out_, server_err_);
    const std::string prefix = "dem-server listening on ";
    poll_until([&] { return read_text(server_out_).find('\n') != std::string::npos || server_.exited(); }, 30s);
    const std::string line = read_text(server_out_);
    if (line.rfind(prefix, 0) != 0) return false;
    address_ = line.substr(prefix.size(), line.find('\n') - prefix.size());
    port_ = address_.substr(address_.rfind(':') + 1);
    return true;
  }

  struct Result {
    int code = -1;
    std::string out, err;
  };
  Result run(const std::vector<std::string>& argv, const std::vector<std::string>& env = {},
             std::chrono::duration<double> timeout = 60s) {
    const fs::path out = file("run.out"), err = file("run.err");
    Process p(argv, out, err, env);
    Result r;
    r.code = p.wait_or_kill(timeout);
    r.out = read_text(out);
    r.err = read_text(err);
    return r;
  }

  /// Makes a CA, a server certificate for 127.0.0.1 / localhost and a client certificate (openssl CLI).
  void make_certificates() {
    const fs::path script = root_ / "certs.sh";
    std::ofstream(script) << "set -e\n"
                             "cd \"$1\"\n"
                             "K='-newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes'\n"
                             "openssl req -x509 $K -keyout ca.key -out ca.crt -days 2 -subj '/CN=dem test CA' "
                             "-addext basicConstraints=critical,CA:TRUE -addext keyUsage=critical,keyCertSign,cRLSign\n"
                             "openssl req $K -keyout server.key -out server.csr -subj '/CN=localhost'\n"
                             "printf 'subjectAltName=IP:127.0.0.1,DNS:localhost\\nextendedKeyUsage=serverAuth\\n' > server.ext\n"
                             "openssl x509 -req -in server.csr -CA ca.crt -CAkey ca.key -CAcreateserial -days 2 "
                             "-out server.crt -extfile server.ext\n"
                             "openssl req $K -keyout client.key -out client.csr -subj '/CN=dem test worker'\n"
                             "printf 'extendedKeyUsage=clientAuth\\n' > client.ext\n"
                             "openssl x509 -req -in client.csr -CA ca.crt -CAkey ca.key -CAcreateserial -days 2 "
                             "-out client.crt -extfile client.ext\n"
                             "openssl req -x509 $K -keyout other.key -out other.crt -days 2 -subj '/CN=other CA'\n";
    const Result r = run({"/bin/sh", script.string(), root_.string()}, {}, 60s);
    ASSERT_EQ(r.code, 0) << "openssl failed (is the openssl CLI installed? deploy/bootstrap.sh installs it): " << r.err;
  }
  std::string cert(const std::string& name) const { return (root_ / name).string(); }

  fs::path root_, tokens_, server_out_, server_err_;
  Process server_;
  std::string address_, port_;
  int files_ = 0;
};

/// One call of `method` with an empty request (the empty serialization of its input type) through a
/// generic stub, streaming or not; `token` empty: no authorization metadata. Returns the final status.
grpc::Status call_method(const std::shared_ptr<grpc::Channel>& channel, const std::string& method,
                         const std::string& token, const std::string& payload = {}) {
  grpc::GenericStub stub(channel);
  grpc::CompletionQueue cq;
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + 20s);
  if (!token.empty()) ctx.AddMetadata("authorization", "Bearer " + token);
  std::unique_ptr<grpc::GenericClientAsyncReaderWriter> call = stub.PrepareCall(&ctx, method, &cq);
  void* tag = nullptr;
  bool ok = false;
  const auto step = [&](int id) {
    EXPECT_TRUE(cq.Next(&tag, &ok));
    EXPECT_EQ(tag, reinterpret_cast<void*>(static_cast<std::intptr_t>(id)));
    return ok;
  };
  const auto t = [](int id) { return reinterpret_cast<void*>(static_cast<std::intptr_t>(id)); };
  call->StartCall(t(1));
  if (step(1)) {
    grpc::Slice bytes(payload);
    grpc::ByteBuffer request(&bytes, 1);
    call->Write(request, t(2));
    if (step(2)) {
      call->WritesDone(t(3));
      step(3);
    }
    grpc::ByteBuffer response;
    for (int reads = 0; reads < 1000; ++reads) {
      call->Read(&response, t(4));
      if (!step(4)) break;
    }
  }
  grpc::Status status;
  call->Finish(&status, t(5));
  step(5);
  cq.Shutdown();
  while (cq.Next(&tag, &ok)) {
  }
  return status;
}

TEST_F(AuthProcessTest, EveryMethodTimesEveryCaller) {
  ASSERT_TRUE(start_server({"--tokens", tokens_.string()})) << server_.err();
  auto channel = grpc::CreateChannel(address_, grpc::InsecureChannelCredentials());
  ASSERT_TRUE(channel->WaitForConnected(std::chrono::system_clock::now() + 10s));
  const auto& table = dem::server::method_roles();
  struct Caller {
    std::string label, token;
    dem::server::RoleSet roles;  // 0: not authenticated
  };
  const std::vector<Caller> callers = {
      {"no token", "", 0},
      {"invalid token", kInvalidToken, 0},
      {"submit", kSubmitToken, dem::server::kRoleSubmit | dem::server::kRoleRead},  // submit implies read
      {"read", kReadToken, dem::server::kRoleRead},
      {"worker", kWorkerToken, dem::server::kRoleWorker},
      {"admin", kAdminToken, 0xff},
  };
  const auto methods = all_methods();
  ASSERT_GE(methods.size(), 11u);
  for (const auto* m : methods) {
    const std::string path = path_of(m);
    const auto it = table.find(path);
    const dem::server::RoleSet needed = it == table.end() ? dem::server::kRoleAdmin : it->second;
    std::string row = path + ":";
    for (const Caller& c : callers) {
      const grpc::Status s = call_method(channel, path, c.token);
      row += ' ';
      row += std::to_string(s.error_code());
      const std::string what = path + " with " + c.label + ": code " + std::to_string(s.error_code()) + " " +
                               s.error_message();
      if (c.roles == 0) {
        EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAUTHENTICATED) << what;
      } else if ((c.roles & needed) == 0) {
        EXPECT_EQ(s.error_code(), grpc::StatusCode::PERMISSION_DENIED) << what;
      } else {
        EXPECT_NE(s.error_code(), grpc::StatusCode::UNAUTHENTICATED) << what;
        EXPECT_NE(s.error_code(), grpc::StatusCode::PERMISSION_DENIED) << what;
        EXPECT_NE(s.error_code(), grpc::StatusCode::UNIMPLEMENTED) << what << " (no handler: is the check called?)";
        EXPECT_NE(s.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED) << what;
      }
    }
    std::printf("%s\n", row.c_str());  // status codes for: no token, invalid, submit, read, worker, admin
  }
  // Refusals are logged with the token's name, never the token.
  server_.signal(SIGTERM);
  EXPECT_EQ(server_.wait_or_kill(30s), 0);
  const std::string log = read_text(server_err_);
  EXPECT_NE(log.find("refused"), std::string::npos) << log;
  EXPECT_NE(log.find("token 'w1'"), std::string::npos) << log;
  for (const std::string& t : {kSubmitToken, kReadToken, kWorkerToken, kAdminToken, kInvalidToken})
    EXPECT_EQ(log.find(t), std::string::npos) << "the server log shows a token:\n" << log;
}

// Request bytes that do not decode as the method's request type (issue 23: INTERNAL with an empty
// message) get INVALID_ARGUMENT naming the method, for every method whose request is one message.
// In a client stream (Report, PutCheckpoint, PutPreparedSample) gRPC's sync API reads an undecodable
// message as the stream's end, so the handler answers as for an ended stream ("no chunk", or an
// empty report): never INTERNAL.
TEST_F(AuthProcessTest, UndecodableRequestBytesAreRefusedNamingTheMethod) {
  ASSERT_TRUE(start_server({"--tokens", tokens_.string()})) << server_.err();
  auto channel = grpc::CreateChannel(address_, grpc::InsecureChannelCredentials());
  ASSERT_TRUE(channel->WaitForConnected(std::chrono::system_clock::now() + 10s));
  const std::string garbage("\x0f\x01\x02", 3);  // field 1 with wire type 7: no such wire type
  for (const auto* m : all_methods()) {
    const std::string path = path_of(m);
    const grpc::Status s = call_method(channel, path, kAdminToken, garbage);
    EXPECT_NE(s.error_code(), grpc::StatusCode::INTERNAL) << path << ": " << s.error_message();
    if (m->client_streaming()) continue;
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << path << ": " << s.error_message();
    EXPECT_EQ(s.error_message(), path + ": the request's bytes are not a message of its request type (protobuf "
                                        "decoding failed): allowed a message serialized from proto/dem/v1/dem.proto");
  }
}

TEST_F(AuthProcessTest, DemctlSendsItsTokenFromAFileOrTheEnvironment) {
  ASSERT_TRUE(start_server({"--tokens", tokens_.string()})) << server_.err();
  const std::string server = "--server=" + address_;
  // No token: refused, exit 1 with the server's reason.
  Result r = run({DEMCTL_PATH, "jobs", server});
  EXPECT_EQ(r.code, 1) << r.err;
  EXPECT_NE(r.err.find("not allowed"), std::string::npos) << r.err;
  // A read token from the environment lists; from a file too.
  r = run({DEMCTL_PATH, "jobs", server}, {"DEMCTL_TOKEN=" + kReadToken});
  EXPECT_EQ(r.code, 0) << r.err;
  r = run({DEMCTL_PATH, "jobs", server, "--token-file", cert("read.token")});
  EXPECT_EQ(r.code, 0) << r.err;
  // The read token may not cancel; the error names the role, not the token.
  r = run({DEMCTL_PATH, "cancel", "1", server, "--token-file", cert("read.token")});
  EXPECT_EQ(r.code, 1) << r.err;
  EXPECT_NE(r.err.find("needs role submit"), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find(kReadToken), std::string::npos) << r.err;
  // The worker token may not submit.
  r = run({DEMCTL_PATH, "submit", "porosity-bounds", "--model", "1R", "--elements", "100", server},
          {"DEMCTL_TOKEN=" + kWorkerToken});
  EXPECT_EQ(r.code, 1) << r.err;
  EXPECT_NE(r.err.find("needs role submit"), std::string::npos) << r.err;
  // --token-file wins over the environment; a missing file is a usage error naming the flag.
  r = run({DEMCTL_PATH, "jobs", server, "--token-file", cert("admin.token")}, {"DEMCTL_TOKEN=" + kInvalidToken});
  EXPECT_EQ(r.code, 0) << r.err;
  r = run({DEMCTL_PATH, "jobs", server, "--token-file", cert("missing.token")});
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_NE(r.err.find("--token-file"), std::string::npos) << r.err;
  // A submit token submits (and so may watch: submit implies read).
  r = run({DEMCTL_PATH, "submit", "porosity-bounds", "--model", "1R", "--elements", "100", server},
          {"DEMCTL_TOKEN=" + kSubmitToken});
  EXPECT_EQ(r.code, 0) << r.err;
  r = run({DEMCTL_PATH, "show", "1", server}, {"DEMCTL_TOKEN=" + kSubmitToken});
  EXPECT_EQ(r.code, 0) << r.err;
  server_.signal(SIGTERM);
  EXPECT_EQ(server_.wait_or_kill(30s), 0);
  const std::string log = read_text(server_err_);
  for (const std::string& t : {kSubmitToken, kReadToken, kWorkerToken, kAdminToken, kInvalidToken})
    EXPECT_EQ(log.find(t), std::string::npos) << "the server log shows a token:\n" << log;
}

TEST_F(AuthProcessTest, DemWorkerSendsItsTokenAndIsRefusedWithoutTheWorkerRole) {
  ASSERT_TRUE(start_server({"--tokens", tokens_.string()})) << server_.err();
  // A worker with a read token: every Lease is refused (it keeps retrying, logging why).
  const fs::path err = file("worker.err");
  Process worker({DEM_WORKER_PATH, "--server", address_, "--threads", "1", "--name", "wrong-role", "--lease-wait-ms",
                  "0", "--token-file", cert("read.token")},
                 file("worker.out"), err);
  EXPECT_TRUE(poll_until([&] { return read_text(err).find("PERMISSION_DENIED") != std::string::npos; }, 30s))
      << read_text(err);
  EXPECT_NE(read_text(err).find("needs role worker"), std::string::npos) << read_text(err);
  worker.kill_and_reap();
  // With the worker token (from a file) it leases: an empty queue answers at once, no refusal logged.
  const fs::path err2 = file("worker.err");
  Process good({DEM_WORKER_PATH, "--server", address_, "--threads", "1", "--name", "right-role", "--lease-wait-ms",
                "200", "--token-file", cert("worker.token")},
               file("worker.out"), err2);
  EXPECT_TRUE(poll_until([&] { return read_text(err2).find("started") != std::string::npos; }, 30s));
  std::this_thread::sleep_for(1s);  // a few polls (not needed for correctness: checks the absence of errors)
  EXPECT_EQ(read_text(err2).find("Lease failed"), std::string::npos) << read_text(err2);
  good.kill_and_reap();
  const std::string log = read_text(server_err_) + read_text(err) + read_text(err2);
  for (const std::string& t : {kReadToken, kWorkerToken}) EXPECT_EQ(log.find(t), std::string::npos) << log;
  EXPECT_NE(read_text(server_err_).find("token 'viewer'"), std::string::npos);

  // Flag errors: exit 2 naming the flag.
  Result r = run({DEM_WORKER_PATH, "--server", address_, "--token-file", cert("missing.token")});
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_NE(r.err.find("--token-file"), std::string::npos) << r.err;
  r = run({DEM_WORKER_PATH, "--server", address_, "--tls-key", cert("read.token")});
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_NE(r.err.find("--tls-key alone"), std::string::npos) << r.err;
  std::ofstream(root_ / "blank.token") << " \n";
  r = run({DEM_WORKER_PATH, "--server", address_, "--token-file", cert("blank.token")});
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_NE(r.err.find("no token"), std::string::npos) << r.err;
}

TEST_F(AuthProcessTest, SubmissionLimitsCountPerTokenName) {
  ASSERT_TRUE(start_server({"--tokens", tokens_.string(), "--max-unfinished-per-token", "2", "--max-elements", "150"}))
      << server_.err();
  const auto submit = [&](const std::string& token, const std::string& elements) {
    return run({DEMCTL_PATH, "submit", "porosity-bounds", "--model", "1R", "--elements", elements, "--server", address_},
               {"DEMCTL_TOKEN=" + token});
  };
  EXPECT_EQ(submit(kSubmitToken, "100").code, 0);
  EXPECT_EQ(submit(kSubmitToken, "101").code, 0);
  Result r = submit(kSubmitToken, "102");  // alice has 2 unfinished jobs (no worker runs them)
  EXPECT_EQ(r.code, 1) << r.err;
  EXPECT_NE(r.err.find("token alice"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("--max-unfinished-per-token"), std::string::npos) << r.err;
  r = submit(kAdminToken, "103");  // another token's count is its own
  EXPECT_EQ(r.code, 0) << r.err;
  r = submit(kAdminToken, "151");
  EXPECT_EQ(r.code, 2) << r.err;  // INVALID_ARGUMENT: over --max-elements
  EXPECT_NE(r.err.find("150"), std::string::npos) << r.err;
}

// Owners over gRPC (issue 23), through demctl as a user runs it: bob (submit) may neither cancel
// alice's job nor add to her sweep; alice may; the admin token may do both; read sees everyone's jobs.
TEST_F(AuthProcessTest, ASubmitTokenActsOnlyOnWhatItOwns) {
  ASSERT_TRUE(start_server({"--tokens", tokens_.string()})) << server_.err();
  const auto demctl = [&](const std::string& token, const std::vector<std::string>& args) {
    std::vector<std::string> argv = {DEMCTL_PATH};
    argv.insert(argv.end(), args.begin(), args.end());
    argv.push_back("--server=" + address_);
    return run(argv, {"DEMCTL_TOKEN=" + token});
  };
  const auto bounds = [](const std::string& elements, const std::string& sweep) {
    std::vector<std::string> a = {"submit", "porosity-bounds", "--model", "1R", "--elements", elements};
    if (!sweep.empty()) a.insert(a.end(), {"--sweep", sweep});
    return a;
  };
  Result r = demctl(kSubmitToken, bounds("100", "alices"));  // job 1: alice's, in her sweep
  ASSERT_EQ(r.code, 0) << r.err;
  r = demctl(kOtherSubmitToken, bounds("101", ""));  // job 2: bob's
  ASSERT_EQ(r.code, 0) << r.err;

  r = demctl(kOtherSubmitToken, {"cancel", "1"});
  EXPECT_EQ(r.code, 1) << r.err;
  EXPECT_NE(r.err.find("job 1 belongs to token 'alice': token 'bob' may act only on what it owns"), std::string::npos)
      << r.err;
  r = demctl(kOtherSubmitToken, bounds("102", "alices"));
  EXPECT_EQ(r.code, 1) << r.err;
  EXPECT_NE(r.err.find("sweep \"alices\" belongs to token 'alice'"), std::string::npos) << r.err;

  // Read sees both, and nothing the refusals touched changed.
  auto stub = dem::v1::JobService::NewStub(grpc::CreateChannel(address_, grpc::InsecureChannelCredentials()));
  const auto jobs = [&] {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + 20s);
    ctx.AddMetadata("authorization", "Bearer " + kReadToken);
    dem::v1::ListJobsRequest req;
    dem::v1::ListJobsResponse resp;
    EXPECT_TRUE(stub->ListJobs(&ctx, req, &resp).ok());
    std::map<std::string, std::string> out;  // "id" -> "owner state"
    for (const auto& j : resp.jobs())
      out[std::to_string(j.id())] = j.owner() + " " + dem::v1::JobState_Name(j.state());
    return out;
  };
  EXPECT_EQ(jobs(), (std::map<std::string, std::string>{{"1", "alice JOB_STATE_QUEUED"}, {"2", "bob JOB_STATE_QUEUED"}}));

  r = demctl(kSubmitToken, bounds("103", "alices"));  // job 3: her own sweep
  EXPECT_EQ(r.code, 0) << r.err;
  r = demctl(kAdminToken, bounds("104", "alices"));  // job 4: admin adds anywhere
  EXPECT_EQ(r.code, 0) << r.err;
  r = demctl(kAdminToken, {"cancel", "2"});  // and cancels anyone's
  EXPECT_EQ(r.code, 0) << r.err;
  r = demctl(kSubmitToken, {"cancel", "1"});
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(jobs(), (std::map<std::string, std::string>{{"1", "alice JOB_STATE_CANCELLED"},
                                                        {"2", "bob JOB_STATE_CANCELLED"},
                                                        {"3", "alice JOB_STATE_QUEUED"},
                                                        {"4", "root JOB_STATE_QUEUED"}}));
}

TEST_F(AuthProcessTest, MessagesOverMaxMessageBytesAreRefused) {
  ASSERT_TRUE(start_server({"--tokens", tokens_.string(), "--max-message-bytes", std::to_string(2 << 20)}))
      << server_.err();
  grpc::ChannelArguments args;
  args.SetMaxSendMessageSize(-1);
  auto channel = grpc::CreateCustomChannel(address_, grpc::InsecureChannelCredentials(), args);
  const auto request = [](std::size_t packing_bytes) {
    dem::v1::SubmitJobRequest r;
    r.mutable_spec()->set_packing(std::string(packing_bytes, '#'));
    return r.SerializeAsString();
  };
  // Just under the limit: the handler sees it (and refuses the spec); just over: gRPC refuses it.
  grpc::Status s = call_method(channel, "/dem.v1.JobService/SubmitJob", kAdminToken, request((2 << 20) - 1024));
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << s.error_message();
  s = call_method(channel, "/dem.v1.JobService/SubmitJob", kAdminToken, request((2 << 20) + 1024));
  EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << s.error_message();
}

TEST_F(AuthProcessTest, NonLoopbackNeedsTokensOrAllowUnauthenticated) {
  EXPECT_FALSE(start_server({}, "0.0.0.0:0"));
  EXPECT_EQ(server_.wait_or_kill(30s), 2);
  const std::string err = read_text(server_err_);
  EXPECT_NE(err.find("refusing to listen on 0.0.0.0:0 without --tokens"), std::string::npos) << err;
  EXPECT_NE(err.find("--allow-unauthenticated"), std::string::npos) << err;
  EXPECT_FALSE(fs::exists(root_ / "dem.db")) << "the database was touched before the refusal";

  EXPECT_TRUE(start_server({"--allow-unauthenticated"}, "0.0.0.0:0")) << read_text(server_err_);
  server_.signal(SIGTERM);
  EXPECT_EQ(server_.wait_or_kill(30s), 0);
  EXPECT_TRUE(start_server({"--tokens", tokens_.string()}, "0.0.0.0:0")) << read_text(server_err_);
  server_.signal(SIGTERM);
  EXPECT_EQ(server_.wait_or_kill(30s), 0);
  // Loopback stays open without tokens, as before.
  EXPECT_TRUE(start_server({}, "127.0.0.1:0")) << read_text(server_err_);
}

TEST_F(AuthProcessTest, BadSecurityFlagsAreRefusedAtStart) {
  ::chmod(tokens_.c_str(), 0666);
  EXPECT_FALSE(start_server({"--tokens", tokens_.string()}));
  EXPECT_EQ(server_.wait_or_kill(30s), 2);
  EXPECT_NE(read_text(server_err_).find("writable by group or others"), std::string::npos) << read_text(server_err_);
  ::chmod(tokens_.c_str(), 0600);
  std::ofstream(root_ / "bad-tokens") << "a submit " << kSubmitToken << "\nb reed " << kReadToken << "\n";
  ::chmod((root_ / "bad-tokens").c_str(), 0600);
  EXPECT_FALSE(start_server({"--tokens", (root_ / "bad-tokens").string()}));
  EXPECT_EQ(server_.wait_or_kill(30s), 2);
  EXPECT_NE(read_text(server_err_).find(":2: token 'b': unknown role 'reed'"), std::string::npos)
      << read_text(server_err_);
  EXPECT_EQ(read_text(server_err_).find(kReadToken), std::string::npos);
  EXPECT_FALSE(start_server({"--tls-cert", tokens_.string()}));
  EXPECT_EQ(server_.wait_or_kill(30s), 2);
  EXPECT_NE(read_text(server_err_).find("--tls-cert and --tls-key go together"), std::string::npos);
  EXPECT_FALSE(start_server({"--max-message-bytes", "1000"}));
  EXPECT_NE(server_.wait_or_kill(30s), 0);
}

TEST_F(AuthProcessTest, TlsAndMutualTls) {
  make_certificates();
  if (HasFatalFailure()) return;
  ASSERT_TRUE(start_server({"--tls-cert", cert("server.crt"), "--tls-key", cert("server.key")})) << server_.err();
  // Via TLS to 127.0.0.1 (the certificate's IP SAN) with the CA: works; without TLS, or with another
  // CA: the server cannot be reached (exit 3).
  Result r = run({DEMCTL_PATH, "jobs", "--server", address_, "--tls-ca", cert("ca.crt")});
  EXPECT_EQ(r.code, 0) << r.err;
  r = run({DEMCTL_PATH, "jobs", "--server", address_});
  EXPECT_EQ(r.code, 3) << r.err;
  EXPECT_NE(r.err.find("cannot reach the server"), std::string::npos) << r.err;
  r = run({DEMCTL_PATH, "jobs", "--server", address_, "--tls-ca", cert("other.crt")});
  EXPECT_EQ(r.code, 3) << r.err;
  server_.signal(SIGTERM);
  EXPECT_EQ(server_.wait_or_kill(30s), 0);

  // Mutual TLS with tokens: a client without a certificate is refused at the handshake; with one
  // (signed by --tls-client-ca) it gets in, and then the token decides.
  ASSERT_TRUE(start_server({"--tls-cert", cert("server.crt"), "--tls-key", cert("server.key"), "--tls-client-ca",
                            cert("ca.crt"), "--tokens", tokens_.string()}))
      << server_.err();
  r = run({DEMCTL_PATH, "jobs", "--server", address_, "--tls-ca", cert("ca.crt"), "--token-file", cert("read.token")});
  EXPECT_EQ(r.code, 3) << r.err;
  r = run({DEMCTL_PATH, "jobs", "--server", address_, "--tls-ca", cert("ca.crt"), "--tls-cert", cert("other.crt"),
           "--tls-key", cert("other.key"), "--token-file", cert("read.token")});
  EXPECT_EQ(r.code, 3) << "a certificate from another CA got in: " << r.err;
  r = run({DEMCTL_PATH, "jobs", "--server", address_, "--tls-ca", cert("ca.crt"), "--tls-cert", cert("client.crt"),
           "--tls-key", cert("client.key"), "--token-file", cert("read.token")});
  EXPECT_EQ(r.code, 0) << r.err;
  r = run({DEMCTL_PATH, "jobs", "--server", address_, "--tls-ca", cert("ca.crt"), "--tls-cert", cert("client.crt"),
           "--tls-key", cert("client.key")});
  EXPECT_EQ(r.code, 1) << r.err;  // in through TLS, but no token
  r = run({DEMCTL_PATH, "jobs", "--server", address_, "--tls-cert", cert("client.crt")});
  EXPECT_EQ(r.code, 2) << r.err;  // --tls-cert without --tls-key

  // A whole job over mutual TLS with tokens: demctl submits with the submit token, a dem-worker with
  // the client certificate and the worker token (from $DEM_WORKER_TOKEN) runs it.
  Process worker({DEM_WORKER_PATH, "--server", address_, "--threads", "1", "--name", "tls-worker", "--max-jobs", "1",
                  "--lease-wait-ms", "1000", "--tls-ca", cert("ca.crt"), "--tls-cert", cert("client.crt"),
                  "--tls-key", cert("client.key")},
                 file("worker.out"), file("worker.err"), {"DEM_WORKER_TOKEN=" + kWorkerToken});
  r = run({DEMCTL_PATH, "submit", "porosity-bounds", "--model", "1R", "--ang", "0", "--elements", "100", "--ec", "10",
           "--phi", "30", "--growth-rate", "1e-3", "--watch", "--server", address_, "--tls-ca", cert("ca.crt"),
           "--tls-cert", cert("client.crt"), "--tls-key", cert("client.key"), "--token-file", cert("submit.token")},
          {}, 300s);
  EXPECT_EQ(r.code, 0) << r.out << r.err;
  EXPECT_EQ(worker.wait_or_kill(60s), 0) << worker.err();
  EXPECT_EQ(worker.err().find(kWorkerToken), std::string::npos) << worker.err();
}

}  // namespace
