#pragma once
// The connection to dem-server (JobService) and what its answers mean for demctl: a gRPC status
// becomes one message line and an exit code.
//
// Exit codes of the service commands: 0 done; 1 the job failed / was cancelled / has no results yet,
// or another server-side error; 2 bad input (demctl's own checks or the server's INVALID_ARGUMENT);
// 3 the server cannot be reached; 4 no such job.
#include <grpcpp/grpcpp.h>

#include <chrono>
#include <memory>
#include <stdexcept>
#include <string>

#include "dem/v1/dem.grpc.pb.h"
#include "server_address.hpp"

namespace demctl {

inline constexpr int kExitFailed = 1;
inline constexpr int kExitUsage = 2;
inline constexpr int kExitUnreachable = 3;
inline constexpr int kExitNotFound = 4;

/// A service command cannot go on: what() is one line without "demctl: ", exit_code() the exit status.
class ServiceError : public std::runtime_error {
 public:
  ServiceError(int exit_code, const std::string& what) : std::runtime_error(what), exit_code_(exit_code) {}
  int exit_code() const { return exit_code_; }

 private:
  int exit_code_;
};

class ServiceClient {
 public:
  /// How long connecting may take before "cannot reach the server".
  static constexpr std::chrono::seconds kConnectTimeout{5};
  /// Deadline of a unary call.
  static constexpr std::chrono::seconds kCallTimeout{60};

  /// Connects to `address` (HOST:PORT) with `security` (TLS, and the token on every call); throws
  /// ServiceError(3) when no connection is made within kConnectTimeout; failed attempts (refused, a
  /// TLS handshake) are retried until then, and the error says why the last one failed.
  explicit ServiceClient(std::string address, const ChannelSecurity& security = {});

  const std::string& address() const { return address_; }
  dem::v1::JobService::Stub& stub() { return *stub_; }
  /// Waits again for the channel (after a dropped stream); false when not connected within `timeout`.
  bool reconnect(std::chrono::milliseconds timeout);

  /// A context for one unary call (kCallTimeout).
  static std::unique_ptr<grpc::ClientContext> call_context();

  /// OK: returns. Otherwise throws ServiceError with the status as demctl reports it: UNAVAILABLE /
  /// DEADLINE_EXCEEDED "cannot reach the server at ADDRESS (...)" (3), NOT_FOUND the server's message
  /// "job 42 not found" (4), INVALID_ARGUMENT its message (2), UNAUTHENTICATED / PERMISSION_DENIED
  /// "not allowed: ..." (1), anything else its message (1).
  void check(const grpc::Status& status) const;

  /// "cannot reach the server at ADDRESS (why)".
  std::string unreachable(const std::string& why) const;

 private:
  std::string address_;
  bool tls_ = false;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<dem::v1::JobService::Stub> stub_;
};

}  // namespace demctl
