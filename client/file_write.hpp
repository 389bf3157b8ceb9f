#pragma once
// Low-level file writing shared by demctl's outputs (result.json, snapshots, reports, plots).
#include <filesystem>
#include <string>

namespace demctl {

/// Writes all of `text` to `fd` (retrying short writes and EINTR). Throws std::runtime_error
/// "cannot write PATH: why" (`path` names the file in the message only).
void write_all(int fd, const std::string& text, const std::string& path);

/// Writes `text` to dir/name atomically: a temporary file in `dir`, flushed to disk, then renamed over
/// dir/name, so a crash leaves either no file or the whole file. Throws std::runtime_error.
void write_file_atomically(const std::filesystem::path& dir, const std::string& name, const std::string& text);

/// Unlinks `path` when it goes out of scope unless `path` was cleared: a temporary file that must
/// not outlive a failure.
struct RemoveOnExit {
  std::string path;
  ~RemoveOnExit();
};

}  // namespace demctl
