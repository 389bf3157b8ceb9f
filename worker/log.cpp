#include "log.hpp"

#include <grpcpp/support/status.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <ctime>
#include <mutex>

namespace dem::worker {

namespace {
std::mutex g_mutex;
std::atomic<bool> g_enabled{true};
}  // namespace

void set_log_enabled(bool enabled) { g_enabled = enabled; }

void log_line(const std::string& line) {
  if (!g_enabled) return;
  const auto now = std::chrono::system_clock::now();
  const std::time_t t = std::chrono::system_clock::to_time_t(now);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char stamp[32];
  std::strftime(stamp, sizeof stamp, "%Y-%m-%dT%H:%M:%SZ", &tm);
  const std::string text = std::string(stamp) + " dem-worker: " + line + "\n";
  std::lock_guard<std::mutex> lock(g_mutex);
  std::fwrite(text.data(), 1, text.size(), stderr);
  std::fflush(stderr);
}

std::string status_text(const grpc::Status& s) {
  static const char* const names[] = {"OK",
                                      "CANCELLED",
                                      "UNKNOWN",
                                      "INVALID_ARGUMENT",
                                      "DEADLINE_EXCEEDED",
                                      "NOT_FOUND",
                                      "ALREADY_EXISTS",
                                      "PERMISSION_DENIED",
                                      "RESOURCE_EXHAUSTED",
                                      "FAILED_PRECONDITION",
                                      "ABORTED",
                                      "OUT_OF_RANGE",
                                      "UNIMPLEMENTED",
                                      "INTERNAL",
                                      "UNAVAILABLE",
                                      "DATA_LOSS",
                                      "UNAUTHENTICATED"};
  const int c = static_cast<int>(s.error_code());
  std::string text = c >= 0 && c <= 16 ? names[c] : "code " + std::to_string(c);
  if (!s.error_message().empty()) text += ": " + s.error_message();
  return text;
}


}  // namespace dem::worker
