#pragma once
// The fixture of the real-process service tests (test_service, test_faults): dem-server on
// 127.0.0.1 (port 0 or a given one, a temporary database), dem-worker processes and the demctl
// binary, each a subprocess with a deadline, killed and reaped by RAII guards (process_support.hpp)
// whatever happens; the temporary folder is removed. Conditions are polled with deadlines.
// Needs DEMCTL_PATH, DEM_SERVER_PATH and DEM_WORKER_PATH defined by the build.
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <iostream>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>
#include <vector>

#include "process_support.hpp"

namespace service_test {

namespace fs = std::filesystem;
using nlohmann::json;
using test_support::poll_until;
using test_support::Process;
using test_support::read_text;
using namespace std::chrono_literals;

// About a second per job on one thread (the bounds are found by a porosity-bounds job).
inline const std::vector<std::string> kSmall = {"--model", "1R", "--ang", "0", "--elements", "100", "--ec", "10", "--phi", "30",
                                         "--growth-rate", "1e-3", "--final-strain", "0.5", "--inertial-number", "5e-3"};
// Some 15 s of shear with ~140 samples, bounds given (queued at once): long enough to watch and cancel.
// I = 6.7e-5: the steps (and so the wall time) I = 1e-4 took at the shear's earlier time step (safety
// 0.3; TriaxialParams::kShearTimeStepSafety is 0.45), so that the tests that act while it runs keep
// their margin.
inline const std::vector<std::string> kLong = {"--model", "1R", "--ang", "0", "--elements", "1000", "--ec", "10", "--phi",
                                        "30", "--growth-rate", "1e-3", "--rd", "50", "--sigma3", "20", "--n-min", "0.42",
                                        "--n-max", "0.47", "--final-strain", "5", "--inertial-number", "6.7e-5"};

inline std::vector<std::string> cat(std::vector<std::string> a, const std::vector<std::string>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

inline std::vector<std::string> lines_of(const std::string& s) {
  std::vector<std::string> out;
  std::size_t start = 0;
  for (std::size_t nl; (nl = s.find('\n', start)) != std::string::npos; start = nl + 1)
    out.push_back(s.substr(start, nl - start));
  return out;  // an unterminated last line (a process killed mid-write) is left out
}

/// The seq of every sample event in `watch --format json` output, in order.
inline std::vector<long> sample_seqs(const std::string& out) {
  std::vector<long> seqs;
  for (const std::string& line : lines_of(out)) {
    const json j = json::parse(line);
    if (j.at("event") == "sample") seqs.push_back(j.at("seq").get<long>());
  }
  return seqs;
}

inline std::vector<long> one_to(long n) {
  std::vector<long> v;
  for (long i = 1; i <= n; ++i) v.push_back(i);
  return v;
}

/// A loopback port nothing listens on (bound, then released).
inline int closed_port() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = 0;
  socklen_t len = sizeof a;
  if (fd < 0 || ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0 ||
      ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len) != 0) {
    throw std::runtime_error("cannot find a free port");
  }
  const int port = ntohs(a.sin_port);
  ::close(fd);
  return port;
}

struct Result {
  int code = -1;  // -1: killed (deadline) or by a signal
  std::string out, err;
};

class ServiceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string tmpl = (fs::temp_directory_path() / "test_service.XXXXXX").string();
    ASSERT_NE(::mkdtemp(tmpl.data()), nullptr);
    root_ = tmpl;
    db_ = root_ / "dem.db";
  }
  void TearDown() override {
    if (HasFailure()) std::cerr << "logs of the test's processes:\n" << test_support::logs_of(root_);
    watchers_.clear();
    workers_.clear();
    server_ = Process();
    std::error_code ec;
    fs::remove_all(root_, ec);
  }

  fs::path file(const std::string& stem) { return root_ / (stem + "." + std::to_string(++files_)); }

  /// Starts dem-server on the database; `port` 0: any free port. Waits for its "listening" line.
  void start_server(int port = 0, const std::vector<std::string>& extra = {}) {
    const fs::path out = file("server.out");
    server_ = Process(cat({DEM_SERVER_PATH, "--listen", "127.0.0.1:" + std::to_string(port), "--db", db_.string()}, extra),
                      out, file("server.err"));
    const std::string prefix = "dem-server listening on ";
    const bool up = poll_until(
        [&] { return read_text(out).find('\n') != std::string::npos || server_.exited(); }, 30s);
    const std::string line = read_text(out);
    if (!up || line.rfind(prefix, 0) != 0) throw std::runtime_error("dem-server did not start: " + line + server_.err());
    address_ = line.substr(prefix.size(), line.find('\n') - prefix.size());
  }
  /// SIGTERM; dem-server must exit 0 within the deadline.
  void stop_server() {
    server_.signal(SIGTERM);
    ASSERT_EQ(server_.wait_or_kill(30s), 0) << server_.err();
  }
  /// Workers named w1, w2, ... (in workers_), one thread each, with `extra` flags.
  void start_workers(int n, const std::vector<std::string>& extra = {}) {
    for (int i = 0; i < n; ++i) {
      const std::string name = "w" + std::to_string(workers_.size() + 1);
      workers_.emplace_back(
          cat({DEM_WORKER_PATH, "--server", address_, "--threads", "1", "--name", name}, extra),
          file(name + ".out"), file(name + ".err"));
    }
  }
  /// demctl with DEMCTL_SERVER set to the server, in the background.
  Process start_demctl(const std::vector<std::string>& args) {
    return Process(cat({DEMCTL_PATH}, args), file("demctl.out"), file("demctl.err"), {"DEMCTL_SERVER=" + address_});
  }
  /// demctl run to its end (killed after `timeout`).
  Result demctl(const std::vector<std::string>& args, std::chrono::duration<double> timeout = 60s) {
    Process p = start_demctl(args);
    Result r;
    r.code = p.wait_or_kill(timeout);
    r.out = p.out();
    r.err = p.err();
    return r;
  }
  json show(long id) {
    const Result r = demctl({"show", std::to_string(id), "--format", "json"});
    if (r.code != 0) throw std::runtime_error("show failed: " + r.err);
    return json::parse(r.out);
  }
  json jobs(const std::vector<std::string>& filter = {}) {
    const Result r = demctl(cat({"jobs", "--format", "json"}, filter));
    if (r.code != 0) throw std::runtime_error("jobs failed: " + r.err);
    return json::parse(r.out);
  }
  long submit(const std::vector<std::string>& args) {
    const Result r = demctl(cat({"submit"}, args));
    if (r.code != 0) throw std::runtime_error("submit failed: " + r.err);
    return std::stol(lines_of(r.out).back());
  }
  /// Polls `show ID` until `done(job)`; fails after the deadline.
  json wait_job(long id, const std::function<bool(const json&)>& done, std::chrono::duration<double> timeout) {
    json job;
    const bool ok = poll_until(
        [&] {
          job = show(id);
          return done(job);
        },
        timeout);
    if (!ok) throw std::runtime_error("job " + std::to_string(id) + " did not get there in time: " + job.dump());
    return job;
  }

  fs::path root_, db_;
  std::string address_;
  Process server_;
  std::vector<Process> workers_, watchers_;
  int files_ = 0;
};

}  // namespace service_test
