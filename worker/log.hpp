#pragma once
// One line per event on stderr: "2026-12-13T17:02:03Z dem-worker: ...". Thread-safe.
#include <grpcpp/support/status.h>

#include <string>

namespace dem::worker {

/// Writes "<UTC time> dem-worker: <line>\n" to stderr in one write.
void log_line(const std::string& line);

/// "UNAVAILABLE: failed to connect ..." for a log line.
std::string status_text(const grpc::Status& status);

/// Silences log_line (tests).
void set_log_enabled(bool enabled);

}  // namespace dem::worker
