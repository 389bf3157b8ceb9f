#pragma once
// Low-level file writing shared by demctl's outputs (result.json, snapshots, reports, plots).
#include <string>

namespace demctl {

/// Writes all of `text` to `fd` (retrying short writes and EINTR). Throws std::runtime_error
/// "cannot write PATH: why" (`path` names the file in the message only).
void write_all(int fd, const std::string& text, const std::string& path);

/// Unlinks `path` when it goes out of scope unless `path` was cleared: a temporary file that must
/// not outlive a failure.
struct RemoveOnExit {
  std::string path;
  ~RemoveOnExit();
};

}  // namespace demctl
