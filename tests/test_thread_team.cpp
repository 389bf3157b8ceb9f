// The simulation's thread team (dem/thread_team.hpp): every task of a loop runs exactly once whatever
// the number of threads and tasks, loops follow each other without mixing, a team larger than the
// machine still finishes, and the default thread count follows the affinity mask.
#include <gtest/gtest.h>
#include <sched.h>

#include <atomic>
#include <thread>
#include <vector>

#include "dem/thread_team.hpp"

namespace {

TEST(ThreadTeam, EveryTaskRunsOnceInEveryLoop) {
  for (int threads : {1, 2, 3, 5}) {
    dem::ThreadTeam team(threads);
    EXPECT_EQ(team.size(), threads);
    for (int n : {0, 1, 2, 7, 64, 1000, 4099}) {
      for (int repeat = 0; repeat < 50; ++repeat) {
        std::vector<int> count(n, 0);
        std::vector<std::atomic<int>> by_thread(threads);
        team.run(n, [&](int begin, int end, int thread) {
          ASSERT_LE(0, begin);
          ASSERT_LT(begin, end);
          ASSERT_LE(end, n);
          ASSERT_GE(thread, 0);
          ASSERT_LT(thread, threads);
          for (int t = begin; t < end; ++t) ++count[t];  // tasks are disjoint: no race
          by_thread[thread].fetch_add(end - begin);
        });
        int total = 0;
        for (auto& b : by_thread) total += b.load();
        ASSERT_EQ(total, n) << threads << " threads, " << n << " tasks";
        for (int t = 0; t < n; ++t) ASSERT_EQ(count[t], 1) << "task " << t << " of " << n << ", " << threads << " threads";
      }
    }
  }
}

// More threads than CPUs, each task doing a little work: the loops must still end (threads that are
// not scheduled hold back only what they claimed) and give the same sums as a single thread.
TEST(ThreadTeam, OversubscribedTeamFinishesWithTheSameResults) {
  const int n = 2000;
  std::vector<double> one(n), many(n);
  const auto body = [](std::vector<double>& out) {
    return [&out](int begin, int end, int) {
      for (int t = begin; t < end; ++t) {
        double x = t;
        for (int k = 0; k < 200; ++k) x = x * 0.999 + 1.0 / (k + 1.0);
        out[t] = x;
      }
    };
  };
  dem::ThreadTeam single(1), crowd(4 * static_cast<int>(std::max(1u, std::thread::hardware_concurrency())));
  single.run(n, body(one));
  for (int repeat = 0; repeat < 200; ++repeat) crowd.run(n, body(many));
  EXPECT_EQ(one, many);
}

// signal / wait_for_signal: task t writes its own slot, signals, and then reads the slots of every
// lower task after waiting for it. With more threads than CPUs and tasks claimed in any interleaving,
// every wait must end and see the lower task's write of this loop (not a previous loop's).
TEST(ThreadTeam, AWaitForALowerTaskSeesWhatItWroteBeforeSignalling) {
  const int crowd = 4 * static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  for (int threads : {1, 2, crowd}) {
    dem::ThreadTeam team(threads);
    for (int n : {1, 2, 3, 8, 33}) {
      std::vector<long> slot(n, -1), seen_sum(n, 0);
      for (int loop = 0; loop < 100; ++loop) {
        team.run(n, [&](int begin, int end, int) {
          for (int t = begin; t < end; ++t) {
            slot[t] = static_cast<long>(loop) * 1000 + t;
            team.signal(t);
            long sum = 0;
            for (int h = 0; h < t; ++h) {
              team.wait_for_signal(h);
              sum += slot[h];
            }
            seen_sum[t] = sum;
          }
        });
        for (int t = 0; t < n; ++t)
          ASSERT_EQ(seen_sum[t], static_cast<long>(loop) * 1000 * t + static_cast<long>(t) * (t - 1) / 2)
              << "task " << t << " of " << n << ", loop " << loop << ", " << threads << " threads";
      }
    }
  }
}

TEST(AvailableCpus, FollowsTheAffinityMask) {
  const int all = dem::available_cpus();
  EXPECT_GE(all, 1);
  cpu_set_t saved;
  ASSERT_EQ(sched_getaffinity(0, sizeof saved, &saved), 0);
  EXPECT_LE(all, CPU_COUNT(&saved));
  int first = -1;
  for (int c = 0; c < CPU_SETSIZE && first < 0; ++c)
    if (CPU_ISSET(c, &saved)) first = c;
  cpu_set_t one;
  CPU_ZERO(&one);
  CPU_SET(first, &one);
  ASSERT_EQ(sched_setaffinity(0, sizeof one, &one), 0);
  EXPECT_EQ(dem::available_cpus(), 1);  // as under `taskset -c N` or a one-CPU Slurm cpuset
  ASSERT_EQ(sched_setaffinity(0, sizeof saved, &saved), 0);
  EXPECT_EQ(dem::available_cpus(), all);
}

}  // namespace
