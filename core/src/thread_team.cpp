#include "dem/thread_team.hpp"
#include "dem/thread_team_slot.hpp"

#include <sched.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <string>

namespace dem {

namespace {

inline void cpu_relax() {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_ia32_pause();
#endif
}

/// This thread's spin before it sleeps, adapted by wait_while_equal (see thread_team.hpp).
thread_local std::chrono::nanoseconds spin_budget = ThreadTeam::kSpinMin;

/// Waits until `a` differs from `old` (spinning for spin_budget, then sleeping); returns the new
/// value.
template <class T>
T wait_while_equal(const std::atomic<T>& a, T old) {
  using Clock = std::chrono::steady_clock;
  const Clock::time_point start = Clock::now(), until = start + spin_budget;
  for (;;) {
    for (int k = 0; k < 16; ++k) {
      const T v = a.load(std::memory_order_acquire);
      if (v != old) return v;
      cpu_relax();
    }
    if (Clock::now() >= until) break;
  }
  for (;;) {
    a.wait(old, std::memory_order_acquire);
    const T v = a.load(std::memory_order_acquire);
    if (v != old) {
      const auto waited = Clock::now() - start;
      const std::chrono::nanoseconds lo = ThreadTeam::kSpinMin, hi = ThreadTeam::kSpinMax;
      spin_budget = waited < hi ? std::min<std::chrono::nanoseconds>(hi, std::max(2 * spin_budget, waited + waited / 4))
                                : std::max(lo, spin_budget / 2);
      return v;
    }
  }
}

/// Waits until `a` equals `value`.
void wait_until_equal(const std::atomic<std::uint32_t>& a, std::uint32_t value) {
  for (std::uint32_t v = a.load(std::memory_order_acquire); v != value;) v = wait_while_equal(a, v);
}

}  // namespace

ThreadTeam::ThreadTeam(int threads) : size_(std::max(1, threads)) {
  helpers_.reserve(size_ - 1);
  for (int k = 1; k < size_; ++k) helpers_.emplace_back([this, k] { helper(k); });
}

ThreadTeam::~ThreadTeam() {
  stop_.store(true, std::memory_order_relaxed);
  generation_.fetch_add(1, std::memory_order_release);
  generation_.notify_all();
  for (std::thread& t : helpers_) t.join();
}

void ThreadTeam::begin_run(int n) {
  // The marks are only read after a claim of this run (or on this thread when the team runs alone),
  // so they may grow here. 0 is never a run's number, so fresh marks are unsignalled.
  if (n > mark_capacity_) {
    marks_ = std::make_unique<Mark[]>(n);
    mark_capacity_ = n;
  }
  if (++run_ == 0) run_ = 1;
}

void ThreadTeam::signal(int task) {
  marks_[task].run.store(run_, std::memory_order_release);
  marks_[task].run.notify_all();  // no system call unless a thread sleeps on it
}

void ThreadTeam::wait_for_signal(int task) const { wait_until_equal(marks_[task].run, run_); }

bool ThreadTeam::signalled(int task) const { return marks_[task].run.load(std::memory_order_acquire) == run_; }

void ThreadTeam::dispatch(int n, void* body, Call call) {
  // No batch of the previous loop can be claimed now (its count is 0) and all have finished, so the
  // loop's fields are free to change.
  tasks_ = n;
  // About 8 batches per thread: small enough that a thread that is not scheduled holds back little,
  // large enough that claims are rare next to the work.
  batch_.store(std::max(1, n / (8 * size_)), std::memory_order_relaxed);
  body_ = body;
  call_ = call;
  done_.store(0, std::memory_order_relaxed);
  const std::uint32_t g = generation_.load(std::memory_order_relaxed) + 1;
  state_.store(static_cast<std::uint64_t>(g) << 32 | static_cast<std::uint32_t>(n), std::memory_order_release);
  generation_.store(g, std::memory_order_release);
  generation_.notify_all();  // no system call while every helper is still spinning
  work(g, 0);
  for (int d = done_.load(std::memory_order_acquire); d != n;) d = wait_while_equal(done_, d);
}

void ThreadTeam::work(std::uint32_t generation, int thread) {
  std::uint64_t s = state_.load(std::memory_order_acquire);
  for (;;) {
    const std::uint32_t left = static_cast<std::uint32_t>(s);
    if (static_cast<std::uint32_t>(s >> 32) != generation || left == 0) return;
    const std::uint32_t take = std::min<std::uint32_t>(left, static_cast<std::uint32_t>(batch_.load(std::memory_order_relaxed)));
    if (!state_.compare_exchange_weak(s, s - take, std::memory_order_acq_rel, std::memory_order_acquire)) continue;
    // The claim succeeded, so this loop cannot end before the batch is done: its fields are stable.
    const int begin = tasks_ - static_cast<int>(left), end = begin + static_cast<int>(take);
    call_(body_, begin, end, thread);
    if (done_.fetch_add(static_cast<int>(take), std::memory_order_acq_rel) + static_cast<int>(take) == tasks_)
      done_.notify_one();
    s = state_.load(std::memory_order_acquire);
  }
}

void ThreadTeam::helper(int thread) {
  std::uint32_t seen = 0;
  for (;;) {
    seen = wait_while_equal(generation_, seen);
    if (stop_.load(std::memory_order_relaxed)) return;
    work(seen, thread);
  }
}

ThreadTeamSlot::ThreadTeamSlot() = default;
ThreadTeamSlot::~ThreadTeamSlot() = default;
ThreadTeamSlot::ThreadTeamSlot(const ThreadTeamSlot&) {}
ThreadTeamSlot& ThreadTeamSlot::operator=(const ThreadTeamSlot&) {
  team_.reset();
  return *this;
}
ThreadTeamSlot::ThreadTeamSlot(ThreadTeamSlot&&) noexcept = default;
ThreadTeamSlot& ThreadTeamSlot::operator=(ThreadTeamSlot&&) noexcept = default;

ThreadTeam& ThreadTeamSlot::get(int threads) {
  if (!team_ || team_->size() != threads) team_ = std::make_unique<ThreadTeam>(threads);
  return *team_;
}

// ---------------------------------------------------------------- CPUs this process may use

namespace {

/// The CPU quota of cgroup v2 folder `dir` and its ancestors (the smallest), in CPUs; 0 when none.
double cgroup2_quota(std::string dir) {
  double best = 0.0;
  for (;;) {
    std::ifstream in("/sys/fs/cgroup" + dir + "/cpu.max");
    std::string quota;
    double period = 0.0;
    if (in >> quota >> period && quota != "max" && period > 0.0) {
      const double cpus = std::stod(quota) / period;
      if (cpus > 0.0 && (best == 0.0 || cpus < best)) best = cpus;
    }
    if (dir.empty() || dir == "/") break;
    dir = dir.substr(0, dir.rfind('/'));
  }
  return best;
}

/// cgroup v1: cpu.cfs_quota_us / cpu.cfs_period_us of the cpu controller as mounted; 0 when none.
double cgroup1_quota() {
  for (const char* base : {"/sys/fs/cgroup/cpu", "/sys/fs/cgroup/cpu,cpuacct"}) {
    std::ifstream q(std::string(base) + "/cpu.cfs_quota_us"), p(std::string(base) + "/cpu.cfs_period_us");
    double quota = 0.0, period = 0.0;
    if (q >> quota && p >> period && quota > 0.0 && period > 0.0) return quota / period;
  }
  return 0.0;
}

}  // namespace

int available_cpus() {
  int cpus = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  cpu_set_t set;
  CPU_ZERO(&set);
  if (sched_getaffinity(0, sizeof set, &set) == 0) cpus = std::max(1, CPU_COUNT(&set));
  double quota = 0.0;
  std::ifstream self("/proc/self/cgroup");
  for (std::string line; std::getline(self, line);) {
    if (line.rfind("0::", 0) == 0) quota = cgroup2_quota(line.substr(3));
  }
  if (quota == 0.0) quota = cgroup1_quota();
  if (quota > 0.0) cpus = std::min(cpus, std::max(1, static_cast<int>(std::ceil(quota - 1e-9))));
  return cpus;
}

}  // namespace dem
