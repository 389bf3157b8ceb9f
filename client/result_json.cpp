#include "result_json.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <stdexcept>

#include "dem/job_report.hpp"
#include "file_write.hpp"

namespace demctl {

nlohmann::json run_result_json(const RunOptions& o, const dem::JobOutcome& outcome, const nlohmann::json& snapshots,
                               const std::string& snapshots_pvd) {
  const dem::RunRecord record{"demctl", std::string("run ") + dem::job_kind_name(o.job.kind), o.argv};
  nlohmann::json j = dem::job_result_json(o.job.spec, outcome, record);
  j["inputs"]["out"] = o.out.string();
  if (!snapshots.is_null()) {
    j["snapshots"] = snapshots;
    j["snapshots_pvd"] = snapshots_pvd;
    dem::add_units(j);  // the units of the snapshot fields too
  }
  return j;
}

void write_file_atomically(const std::filesystem::path& dir, const std::string& name, const std::string& text) {
  const auto sys_error = [](const std::string& what, const std::string& path) {
    return std::runtime_error(what + " " + path + ": " + std::strerror(errno));
  };
  std::string tmp = (dir / ("." + name + ".tmp.XXXXXX")).string();
  const int fd = ::mkstemp(tmp.data());
  if (fd < 0) throw sys_error("cannot create a temporary file", tmp);
  const auto fail = [&](const std::string& what) {
    const std::runtime_error e = sys_error(what, tmp);
    ::close(fd);
    ::unlink(tmp.c_str());
    return e;
  };
  ::fchmod(fd, 0644);  // mkstemp makes it 0600; results are for everyone who may read DIR
  try {
    write_all(fd, text, tmp);
  } catch (...) {
    ::close(fd);
    ::unlink(tmp.c_str());
    throw;
  }
  if (::fsync(fd) != 0) throw fail("cannot flush");
  if (::close(fd) != 0) {
    const std::runtime_error e = sys_error("cannot close", tmp);
    ::unlink(tmp.c_str());
    throw e;
  }
  const std::string final_path = (dir / name).string();
  if (::rename(tmp.c_str(), final_path.c_str()) != 0) {
    const std::runtime_error e = sys_error("cannot rename to " + final_path + ":", tmp);
    ::unlink(tmp.c_str());
    throw e;
  }
  // Make the rename itself durable.
  const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY);
  if (dfd >= 0) {
    ::fsync(dfd);
    ::close(dfd);
  }
}

}  // namespace demctl
