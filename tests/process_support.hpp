#pragma once
// Child processes for tests that run the real binaries: started with stdout/stderr to files, waited
// for with a deadline, and killed (SIGKILL) and reaped by the destructor whatever happens, so no test
// leaves a process behind. Polling helpers wait for a condition with a deadline (no sleeps for
// correctness).
#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <functional>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <utility>
#include <vector>

namespace test_support {

using Clock = std::chrono::steady_clock;

inline std::string read_text(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

/// Polls `done` every 50 ms until it returns true or `timeout` passes; returns its last value.
inline bool poll_until(const std::function<bool()>& done, std::chrono::duration<double> timeout) {
  const auto deadline = Clock::now() + std::chrono::duration_cast<Clock::duration>(timeout);
  for (;;) {
    if (done()) return true;
    if (Clock::now() >= deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
}

/// The stderr logs (every *.err file) of the processes a failed test started in `folder`, newest
/// last, each cut to its last `max_bytes`: what the server and the workers said, printed with the
/// failure so that a lost server or a worker's refusal can be read from the CI log.
inline std::string logs_of(const std::filesystem::path& folder, std::size_t max_bytes = 6000) {
  std::vector<std::filesystem::path> files;
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(folder, ec))
    if (entry.path().filename().string().find(".err") != std::string::npos) files.push_back(entry.path());
  std::sort(files.begin(), files.end(), [](const auto& a, const auto& b) {
    std::error_code e;
    return std::filesystem::last_write_time(a, e) < std::filesystem::last_write_time(b, e);
  });
  std::string out;
  for (const auto& f : files) {
    std::string text = read_text(f);
    if (text.size() > max_bytes) text = "[...]" + text.substr(text.size() - max_bytes);
    out += "---- " + f.filename().string() + " ----\n" + text + (text.empty() || text.back() == '\n' ? "" : "\n");
  }
  return out;
}

class Process {
 public:
  Process() = default;
  /// Starts argv[0] with `argv`, stdout/stderr appended to the two files, stdin from /dev/null,
  /// `env` (NAME=VALUE) added to the environment, in folder `cwd` (empty: this process's).
  Process(const std::vector<std::string>& argv, const std::filesystem::path& out, const std::filesystem::path& err,
          const std::vector<std::string>& env = {}, const std::filesystem::path& cwd = {})
      : out_(out), err_(err) {
    std::vector<std::string> args = argv;
    std::vector<char*> cargv;
    for (std::string& a : args) cargv.push_back(a.data());
    cargv.push_back(nullptr);
    pid_ = ::fork();
    if (pid_ < 0) throw std::runtime_error("fork failed");
    if (pid_ == 0) {
      const int o = ::open(out.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
      const int e = ::open(err.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
      const int in = ::open("/dev/null", O_RDONLY);
      if (o < 0 || e < 0 || in < 0) ::_exit(126);
      ::dup2(in, 0);
      ::dup2(o, 1);
      ::dup2(e, 2);
      for (const std::string& kv : env) ::putenv(const_cast<char*>(kv.c_str()));
      if (!cwd.empty() && ::chdir(cwd.c_str()) != 0) ::_exit(126);
      ::execv(cargv[0], cargv.data());
      ::_exit(127);
    }
  }
  Process(const Process&) = delete;
  Process& operator=(const Process&) = delete;
  Process(Process&& o) noexcept { *this = std::move(o); }
  Process& operator=(Process&& o) noexcept {
    if (this != &o) {
      kill_and_reap();
      pid_ = std::exchange(o.pid_, -1);
      status_ = o.status_;
      out_ = std::move(o.out_);
      err_ = std::move(o.err_);
    }
    return *this;
  }
  ~Process() { kill_and_reap(); }

  pid_t pid() const { return pid_; }
  bool started() const { return pid_ > 0; }
  void signal(int sig) const {
    if (pid_ > 0 && !status_) ::kill(pid_, sig);
  }
  /// Reaps the process if it has exited; true when it has.
  bool exited() {
    if (status_) return true;
    if (pid_ <= 0) return false;
    int st = 0;
    if (::waitpid(pid_, &st, WNOHANG) == pid_) status_ = st;
    return status_.has_value();
  }
  /// Exit status (-1 when killed by a signal); nullopt when still running after `timeout`.
  std::optional<int> wait_for(std::chrono::duration<double> timeout) {
    if (!poll_until([this] { return exited(); }, timeout)) return std::nullopt;
    return WIFEXITED(*status_) ? WEXITSTATUS(*status_) : -1;
  }
  /// Waits up to `timeout`; kills it when it has not exited by then (exit status -1 then).
  int wait_or_kill(std::chrono::duration<double> timeout) {
    if (auto code = wait_for(timeout)) return *code;
    kill_and_reap();
    return -1;
  }
  std::string out() const { return read_text(out_); }
  std::string err() const { return read_text(err_); }

  void kill_and_reap() {
    if (pid_ > 0 && !status_) {
      ::kill(pid_, SIGKILL);
      int st = 0;
      while (::waitpid(pid_, &st, 0) < 0 && errno == EINTR) {
      }
      status_ = st;
    }
  }

 private:
  pid_t pid_ = -1;
  std::optional<int> status_;
  std::filesystem::path out_, err_;
};

}  // namespace test_support
