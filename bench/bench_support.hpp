#pragma once
// What the service benchmarks (dem-service-bench, dem-fault-load-bench) share: child processes
// (dem-server, dem-worker) that are always stopped and reaped, a free loopback port, gRPC channels,
// percentiles. Header only; not a test.
#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <grpcpp/grpcpp.h>
#include <memory>
#include <mutex>
#include <set>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "channel.hpp"

namespace dem::bench {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

inline double now_s() { return std::chrono::duration<double>(Clock::now().time_since_epoch()).count(); }

inline double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

/// The p-quantile (0..1) of v, nearest rank; 0 for an empty v.
inline double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const std::size_t k = std::min(v.size() - 1, static_cast<std::size_t>(p * (v.size() - 1) + 0.5));
  return v[k];
}

/// One connection per channel (as separate client programs would have), reconnecting as demctl's and
/// dem-worker's channels do (proto/channel.cpp: attempts 0.1 s to kMaxReconnectBackoffMs apart, each
/// allowed 1 s to connect: a 0.1 s connect timeout failed handshakes on the busy machine with
/// "tcp handshaker shutdown" for seconds after a restart).
inline std::shared_ptr<grpc::Channel> channel(const std::string& address) {
  grpc::ChannelArguments args;
  args.SetInt("grpc.use_local_subchannel_pool", 1);
  args.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 100);
  args.SetInt(GRPC_ARG_MIN_RECONNECT_BACKOFF_MS, 1000);
  args.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, dem::wire::kMaxReconnectBackoffMs);
  return grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(), args);
}

/// A free TCP port on 127.0.0.1 (bound to port 0, then released; a server may take it just after).
inline int free_loopback_port() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) throw std::runtime_error("socket() failed");
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = 0;
  socklen_t len = sizeof a;
  if (::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0 ||
      ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len) != 0) {
    ::close(fd);
    throw std::runtime_error("cannot bind a loopback port");
  }
  ::close(fd);
  return ntohs(a.sin_port);
}

/// A program in the build tree relative to this executable's folder's parent (bench/ -> build root),
/// e.g. "server/dem-server"; empty if /proc/self/exe cannot be read.
inline std::string build_tree_binary(const std::string& relative) {
  std::error_code ec;
  const fs::path self = fs::read_symlink("/proc/self/exe", ec);
  if (ec) return {};
  return (self.parent_path().parent_path() / relative).string();
}

/// The last `max_bytes` of a text file (for error messages).
inline std::string file_tail(const fs::path& path, std::size_t max_bytes = 2000) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  std::string t = s.str();
  return t.size() > max_bytes ? "..." + t.substr(t.size() - max_bytes) : t;
}

/// Every live child of this program, so that a watchdog can kill them all on a timeout or a signal.
class ChildRegistry {
 public:
  static ChildRegistry& instance() {
    static ChildRegistry r;
    return r;
  }
  void add(pid_t p) {
    std::lock_guard<std::mutex> lock(mu_);
    pids_.insert(p);
  }
  void remove(pid_t p) {
    std::lock_guard<std::mutex> lock(mu_);
    pids_.erase(p);
  }
  /// SIGKILLs and reaps every registered child (for the watchdog: the program exits right after).
  void kill_all() {
    std::lock_guard<std::mutex> lock(mu_);
    for (pid_t p : pids_) ::kill(p, SIGKILL);
    for (pid_t p : pids_) {
      int status = 0;
      ::waitpid(p, &status, 0);
    }
    pids_.clear();
  }

 private:
  std::mutex mu_;
  std::set<pid_t> pids_;
};

/// A child process with stdout and stderr in files. Every signal unblocked in the child. On
/// destruction: SIGTERM, up to 10 s to exit, then SIGKILL; always reaped.
class ChildProcess {
 public:
  ChildProcess(const std::vector<std::string>& argv, const fs::path& out, const fs::path& err) {
    if (argv.empty()) throw std::invalid_argument("ChildProcess: empty argv");
    // Everything the child needs is made before fork (only async-signal-safe calls after it).
    std::vector<char*> args;
    for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    const std::string out_s = out.string(), err_s = err.string();
    pid_ = ::fork();
    if (pid_ < 0) throw std::runtime_error("fork failed");
    if (pid_ == 0) {
      sigset_t none;
      sigemptyset(&none);
      ::sigprocmask(SIG_SETMASK, &none, nullptr);
      ::signal(SIGPIPE, SIG_DFL);
      const int o = ::open(out_s.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      const int e = ::open(err_s.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      if (o >= 0) ::dup2(o, 1);
      if (e >= 0) ::dup2(e, 2);
      ::execv(args[0], args.data());
      ::_exit(127);
    }
    ChildRegistry::instance().add(pid_);
  }
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;
  ~ChildProcess() { stop(); }

  pid_t pid() const { return pid_; }
  /// True while not reaped.
  bool running() {
    if (pid_ <= 0) return false;
    int status = 0;
    const pid_t r = ::waitpid(pid_, &status, WNOHANG);
    if (r == pid_) {
      reaped(status);
      return false;
    }
    return true;
  }
  void signal(int sig) {
    if (pid_ > 0) ::kill(pid_, sig);
  }
  /// Waits up to `timeout` for the child to exit; true once it is reaped.
  bool wait_for(std::chrono::milliseconds timeout) {
    const auto deadline = Clock::now() + timeout;
    while (running()) {
      if (Clock::now() >= deadline) return false;
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    return true;
  }
  /// SIGKILL now and reap.
  void kill_now() {
    if (pid_ <= 0) return;
    ::kill(pid_, SIGKILL);
    int status = 0;
    if (::waitpid(pid_, &status, 0) == pid_) reaped(status);
  }
  /// SIGTERM, up to `grace` to exit, then SIGKILL; reaped in any case. True if it exited on SIGTERM.
  bool stop(std::chrono::milliseconds grace = std::chrono::seconds(10)) {
    if (pid_ <= 0) return true;
    ::kill(pid_, SIGTERM);
    if (wait_for(grace)) return true;
    kill_now();
    return false;
  }
  /// waitpid status of the reaped child (valid once running() is false).
  int status() const { return status_; }

 private:
  void reaped(int status) {
    status_ = status;
    ChildRegistry::instance().remove(pid_);
    pid_ = -1;
  }
  pid_t pid_ = -1;
  int status_ = 0;
};

/// dem-server as a child process (`--listen LISTEN --db DB` plus `extra`), its stdout in `out`, its
/// stderr in `out`.log. Ready once it printed "dem-server listening on HOST:PORT"; stopped (SIGTERM,
/// then SIGKILL) and reaped on destruction.
class ServerProcess {
 public:
  ServerProcess(const std::string& bin, const std::string& listen, const fs::path& db, const fs::path& out,
                const std::vector<std::string>& extra = {},
                std::chrono::milliseconds timeout = std::chrono::seconds(30))
      : log_(out.string() + ".log"), child_(argv(bin, listen, db, extra), out, log_) {
    const std::string prefix = "dem-server listening on ";
    const auto deadline = Clock::now() + timeout;
    while (Clock::now() < deadline) {
      std::ifstream in(out);
      std::string line;
      if (std::getline(in, line) && line.rfind(prefix, 0) == 0) {
        address_ = line.substr(prefix.size());
        return;
      }
      if (!child_.running())
        throw std::runtime_error("dem-server exited before listening (status " + std::to_string(child_.status()) +
                                 "): " + file_tail(log_));
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    throw std::runtime_error("dem-server did not print its address in time (see " + log_.string() + ")");
  }
  const std::string& address() const { return address_; }
  ChildProcess& process() { return child_; }
  const fs::path& log() const { return log_; }

 private:
  static std::vector<std::string> argv(const std::string& bin, const std::string& listen, const fs::path& db,
                                       const std::vector<std::string>& extra) {
    std::vector<std::string> a{bin, "--listen", listen, "--db", db.string()};
    a.insert(a.end(), extra.begin(), extra.end());
    return a;
  }
  fs::path log_;
  ChildProcess child_;
  std::string address_;
};

/// A temporary folder, removed with everything in it on destruction (unless keep()).
class TempDir {
 public:
  explicit TempDir(const std::string& prefix) {
    std::string tmpl = (fs::temp_directory_path() / (prefix + ".XXXXXX")).string();
    if (::mkdtemp(tmpl.data()) == nullptr) throw std::runtime_error("mkdtemp failed");
    path_ = tmpl;
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  ~TempDir() {
    if (keep_) return;
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  const fs::path& path() const { return path_; }
  void keep() { keep_ = true; }

 private:
  fs::path path_;
  bool keep_ = false;
};

}  // namespace dem::bench
