#pragma once
// A fixed team of threads for the simulation's parallel loops, whose tasks are claimed in batches
// by whichever threads run, and whose waits give the CPU back.
//
// Why not OpenMP's parallel regions: a step has three or four of them, each ending in a barrier, and
// libgomp's threads spin at a barrier for up to GOMP_SPINCOUNT (300,000 pause iterations by default,
// milliseconds) before they sleep. A process cannot change that for itself: libgomp reads it from
// the environment when it loads. And a barrier needs every thread: on a machine shared with another
// busy process, one team-mate that is not scheduled stops the others. Seen: a 2-thread job beside
// another ran 24x slower, not 2x.
//
// Here the tasks of a loop are claimed in small batches from a shared counter by whichever threads
// are running, so a thread that is not scheduled delays nothing it has not claimed: the caller's
// thread goes on with the rest, and run() returns as soon as every task is done. A waiting thread
// spins and then sleeps on a futex (std::atomic::wait). How long it spins adapts, per thread,
// between kSpinMin and kSpinMax: a wait that ended within kSpinMax after sleeping means a longer spin
// would have saved the wake-up (tens of microseconds on a VM), so the next spins are longer; a wait
// longer than that (a team-mate not scheduled, the machine shared) halves them, so that a loaded
// machine is not given spins that only delay the thread it waits for.
//
// Determinism: which thread runs a task never matters, because every task writes only its own
// output slots (the callers' contract); the thread index passed to the body is for scratch buffers.
#include <atomic>
#include <chrono>
#include <cstdint>
#include <memory>
#include <thread>
#include <vector>

namespace dem {

class ThreadTeam {
 public:
  /// How long a waiting thread spins before it sleeps: adapted between these (see above).
  static constexpr std::chrono::microseconds kSpinMin{30};
  static constexpr std::chrono::microseconds kSpinMax{300};

  /// `threads` >= 1 threads in all: the caller's and threads - 1 helpers, started here.
  explicit ThreadTeam(int threads);
  ~ThreadTeam();
  ThreadTeam(const ThreadTeam&) = delete;
  ThreadTeam& operator=(const ThreadTeam&) = delete;

  int size() const { return size_; }

  /// Runs body(begin, end, thread) over batches [begin, end) that together cover tasks [0, n) once
  /// each, on the threads of the team (thread 0 is the caller's), and returns when all are done.
  /// Not reentrant: the body must not call run().
  template <class Body>
  void run(int n, Body&& body) {
    begin_run(n);
    if (size_ == 1 || n <= 1) {
      if (n > 0) body(0, n, 0);
      return;
    }
    dispatch(n, &body, [](void* b, int begin, int end, int thread) { (*static_cast<Body*>(b))(begin, end, thread); });
  }

  /// Within run(): task `task` has passed a point of its work that later tasks may wait for.
  void signal(int task);
  /// Within run(): waits (spinning, then sleeping) until task `task` of this run has signalled.
  /// Only for a lower task than the caller's: tasks are claimed in ascending order, so a lower task
  /// is done or held by a running thread, and the wait always ends.
  void wait_for_signal(int task) const;
  /// Within run(): whether task `task` of this run has signalled, without waiting.
  bool signalled(int task) const;

 private:
  using Call = void (*)(void*, int, int, int);
  void begin_run(int n);
  void dispatch(int n, void* body, Call call);
  void helper(int thread);
  /// Claims and runs batches of generation `generation` until none is left.
  void work(std::uint32_t generation, int thread);

  int size_;
  // The current loop. Written only while no batch of the previous one can be claimed (state_'s count
  // is 0), read only after a successful claim.
  int tasks_ = 0;
  std::atomic<int> batch_{1};  // read before a claim, so atomic (a stale value only sizes a failing claim)
  void* body_ = nullptr;
  Call call_ = nullptr;
  // generation << 32 | tasks not yet claimed. A claim is a compare-exchange that counts down, so a
  // thread holding an old generation can never claim in a new loop.
  alignas(64) std::atomic<std::uint64_t> state_{0};
  alignas(64) std::atomic<int> done_{0};                 // tasks finished in the current loop
  alignas(64) std::atomic<std::uint32_t> generation_{0};  // helpers wait for it to change
  std::atomic<bool> stop_{false};
  std::vector<std::thread> helpers_;
  // signal()'s marks, one cache line each: a mark equal to run_ means signalled in this run.
  struct alignas(64) Mark {
    std::atomic<std::uint32_t> run{0};
  };
  std::unique_ptr<Mark[]> marks_;
  int mark_capacity_ = 0;
  std::uint32_t run_ = 0;  // counts run() calls; written only between runs
};

/// CPUs this process may run on: the affinity mask (taskset, Slurm cpusets), capped by a cgroup CPU
/// quota (Kubernetes CPU limits, systemd CPUQuota: cgroup v2 cpu.max or v1 cfs_quota_us) rounded up;
/// at least 1. The default thread count of dem-worker and demctl.
int available_cpus();

}  // namespace dem
