#pragma once
// Bearer tokens with roles for dem-server (dem-server --tokens FILE).
//
// Token file: one token per line, `NAME ROLES TOKEN`, fields separated by spaces or tabs:
//   NAME   1..64 characters of [A-Za-z0-9._-], unique; the caller's identity in logs and the owner of
//          the jobs it submits (per-owner quotas). The token itself is never logged, only NAME.
//   ROLES  a comma list (no spaces) of submit, read, worker, admin.
//   TOKEN  32..1024 printable ASCII characters without spaces, unique (e.g. `openssl rand -hex 32`).
// Blank lines and lines starting with # (after optional blanks) are ignored. Any other line is an
// error naming FILE:LINE (and never the token). A file writable by group or others is refused; one
// readable by them is accepted with a warning (chmod 600 it).
//
// Roles (DEM_RPC_METHODS is the one table; the README's is checked against it by test_auth): submit
// (SubmitJob, CancelJob, ImportExperiment, StartCampaign, CancelCampaign; implies read, a submitter
// follows its jobs), read (GetJob, ListJobs, WatchJob, GetResults, GetDefaults, ...), worker (every
// WorkerService method), admin (every method, also any method not in the table). A method missing from the table
// needs admin, so a new RPC is never open by accident. Owners (caller.hpp): a submit token cancels
// only its own jobs and campaigns and adds jobs only to its own sweeps; admin acts on everything.
//
// Clients send `authorization: Bearer TOKEN` metadata on every call. Without a token file the
// Authorizer is open: every call is allowed and the caller is "".
#include <grpcpp/grpcpp.h>

#include <cstdint>
#include <functional>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

#include "caller.hpp"

namespace dem::server {

enum Role : std::uint8_t { kRoleSubmit = 1, kRoleRead = 2, kRoleWorker = 4, kRoleAdmin = 8 };
using RoleSet = std::uint8_t;

/// "submit,read" (in the order submit, read, worker, admin).
std::string role_names(RoleSet roles);

struct TokenEntry {
  std::string name;
  RoleSet roles = 0;
  std::string token;
};

/// A bad token file; what() is "FILE:LINE: why" (never the token).
class TokenFileError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Parses the text of a token file; `source` names it in errors. Throws TokenFileError.
std::vector<TokenEntry> parse_tokens(const std::string& text, const std::string& source);

/// Reads and parses FILE, checking its permissions; `warn` gets warnings (group/other readable).
/// Throws TokenFileError.
std::vector<TokenEntry> load_token_file(const std::string& path, const std::function<void(const std::string&)>& warn);

/// The role table: each gRPC method (service, method) and the role it needs. The one source of
/// roles: method_roles() and the rpc:: constant of each method are made from it, and the README's
/// table is checked against it (test_auth).
#define DEM_RPC_METHODS(X)                         \
  X(JobService, SubmitJob, kRoleSubmit)            \
  X(JobService, CancelJob, kRoleSubmit)            \
  X(JobService, GetJob, kRoleRead)                 \
  X(JobService, ListJobs, kRoleRead)               \
  X(JobService, WatchJob, kRoleRead)               \
  X(JobService, GetResults, kRoleRead)             \
  X(JobService, ListSweeps, kRoleRead)             \
  X(JobService, ImportExperiment, kRoleSubmit)     \
  X(JobService, GetExperiment, kRoleRead)          \
  X(JobService, ListExperiments, kRoleRead)        \
  X(JobService, StartCampaign, kRoleSubmit)        \
  X(JobService, GetCampaign, kRoleRead)            \
  X(JobService, ListCampaigns, kRoleRead)          \
  X(JobService, CancelCampaign, kRoleSubmit)       \
  X(JobService, GetSnapshots, kRoleRead)           \
  X(JobService, GetDefaults, kRoleRead)            \
  X(WorkerService, Lease, kRoleWorker)             \
  X(WorkerService, Report, kRoleWorker)            \
  X(WorkerService, Complete, kRoleWorker)          \
  X(WorkerService, Fail, kRoleWorker)              \
  X(WorkerService, PutCheckpoint, kRoleWorker)     \
  X(WorkerService, GetCheckpoint, kRoleWorker)     \
  X(WorkerService, ReleaseJob, kRoleWorker)        \
  X(WorkerService, PutSnapshot, kRoleWorker)       \
  X(WorkerService, PutPreparedSample, kRoleWorker) \
  X(WorkerService, GetPreparedSample, kRoleWorker)

/// A method of the role table, as a handler names it when it authorizes a call.
struct RpcMethod {
  const char* path;  ///< the full name, "/dem.v1.JobService/SubmitJob"
  const char* name;  ///< "SubmitJob", for log lines
  Role role;
};

/// One constant a method: rpc::kSubmitJob, ... (a method missing from the table has none).
namespace rpc {
#define DEM_RPC_CONSTANT(service, method, needed) \
  inline constexpr RpcMethod k##method{"/dem.v1." #service "/" #method, #method, needed};
DEM_RPC_METHODS(DEM_RPC_CONSTANT)
#undef DEM_RPC_CONSTANT
}  // namespace rpc

/// The role each method needs, keyed by the full method name ("/dem.v1.JobService/SubmitJob").
const std::map<std::string, Role>& method_roles();

/// True when `a` equals `b`; its time depends on a's length only (no exit on the first mismatching
/// byte or on a length mismatch).
bool constant_time_equal(const std::string& a, const std::string& b);

class Authorizer {
 public:
  /// Open: no tokens, every call allowed.
  Authorizer() = default;
  /// `log` (optional) gets one line per refused call: the method, why, the token's name (never the
  /// token) and the peer.
  explicit Authorizer(std::vector<TokenEntry> tokens, std::function<void(const std::string&)> log = {});

  bool open() const { return tokens_.empty(); }

  /// OK when the call carries a known token whose roles allow `method` (a full method name);
  /// UNAUTHENTICATED without a token or with an unknown one, PERMISSION_DENIED for a wrong role.
  /// `caller` (if given) gets who calls: the token's name, and whether it acts on everything (admin;
  /// always when open). Refused: a caller that owns nothing.
  grpc::Status check(const grpc::ServerContext& context, const char* method, Caller* caller = nullptr) const;
  /// The same on a raw metadata value (the `authorization` header, nullptr when absent).
  grpc::Status check_header(const std::string* authorization, const char* method, Caller* caller = nullptr,
                            const std::string& peer = {}) const;
  /// Whether a call with this `authorization` header value (nullptr: none) would be allowed `method`,
  /// without logging anything: what the dashboard asks to show only the actions a token may take
  /// (the calls themselves are still checked by check_header). Always true when open.
  bool permits(const std::string* authorization, const char* method) const;

 private:
  /// The entry whose token matches (compared against every token), or nullptr.
  const TokenEntry* find(const std::string* authorization) const;
  std::vector<TokenEntry> tokens_;
  std::function<void(const std::string&)> log_;
};

/// Runs the check of `auth` (nullptr: open) for the handler of `method`.
inline grpc::Status authorize(const Authorizer* auth, const grpc::ServerContext* context, const RpcMethod& method,
                              Caller* caller = nullptr) {
  if (auth == nullptr || auth->open()) {
    if (caller) *caller = Caller{};
    return grpc::Status::OK;
  }
  if (context == nullptr) return {grpc::StatusCode::UNAUTHENTICATED, "no call context"};
  return auth->check(*context, method.path, caller);
}

}  // namespace dem::server
