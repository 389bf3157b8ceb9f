#include "file_write.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <stdexcept>

namespace demctl {

void write_all(int fd, const std::string& text, const std::string& path) {
  std::size_t done = 0;
  while (done < text.size()) {
    const ssize_t n = ::write(fd, text.data() + done, text.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      throw std::runtime_error("cannot write " + path + ": " + std::strerror(errno));
    }
    done += static_cast<std::size_t>(n);
  }
}

RemoveOnExit::~RemoveOnExit() {
  if (!path.empty()) ::unlink(path.c_str());
}

void write_file_atomically(const std::filesystem::path& dir, const std::string& name, const std::string& text) {
  const auto sys_error = [](const std::string& what, const std::string& path) {
    return std::runtime_error(what + " " + path + ": " + std::strerror(errno));
  };
  std::string tmp = (dir / ("." + name + ".tmp.XXXXXX")).string();
  const int fd = ::mkstemp(tmp.data());
  if (fd < 0) throw sys_error("cannot create a temporary file", tmp);
  RemoveOnExit remove{tmp};  // until it is renamed into place
  ::fchmod(fd, 0644);  // mkstemp makes it 0600; results are for everyone who may read DIR
  try {
    write_all(fd, text, tmp);
  } catch (...) {
    ::close(fd);
    throw;
  }
  if (::fsync(fd) != 0) {
    const std::runtime_error e = sys_error("cannot flush", tmp);  // errno before close() changes it
    ::close(fd);
    throw e;
  }
  if (::close(fd) != 0) throw sys_error("cannot close", tmp);
  const std::string final_path = (dir / name).string();
  if (::rename(tmp.c_str(), final_path.c_str()) != 0) throw sys_error("cannot rename to " + final_path + ":", tmp);
  remove.path.clear();
  // Make the rename itself durable.
  const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY);
  if (dfd >= 0) {
    ::fsync(dfd);
    ::close(dfd);
  }
}

}  // namespace demctl
