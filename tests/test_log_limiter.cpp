// The refusal log's rate limit (issue 23): a burst passes, then one line per interval, and the next
// line that passes counts what was dropped. A fake clock: nothing here depends on timing.
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "log_limiter.hpp"

namespace {

using dem::server::LogLimiter;
using namespace std::chrono_literals;

struct FakeClock {
  LogLimiter::Clock::time_point t{};
  LogLimiter::Clock::time_point operator()() const { return t; }
};

TEST(LogLimiter, ABurstPassesThenOneLinePerIntervalWithTheCountOfTheRest) {
  std::vector<std::string> lines;
  FakeClock clock;
  LogLimiter limit([&](const std::string& l) { lines.push_back(l); }, 3, 1s, [&] { return clock(); });
  for (int i = 0; i < 5; ++i) limit.log("refused " + std::to_string(i));
  ASSERT_EQ(lines, (std::vector<std::string>{"refused 0", "refused 1", "refused 2"}));
  EXPECT_EQ(limit.suppressed_total(), 2);
  clock.t += 500ms;
  limit.log("refused 5");  // half a token: still dropped
  EXPECT_EQ(lines.size(), 3u);
  clock.t += 500ms;
  limit.log("refused 6");
  ASSERT_EQ(lines.size(), 4u);
  EXPECT_EQ(lines.back(), "refused 6 (3 more not logged since the last)");
  clock.t += 10s;  // refills to the burst, not beyond
  for (int i = 0; i < 5; ++i) limit.log("later " + std::to_string(i));
  EXPECT_EQ(lines.size(), 7u);
  EXPECT_EQ(lines.back(), "later 2");
  EXPECT_EQ(limit.suppressed_total(), 5);
}

TEST(LogLimiter, AFloodGrowsTheLogByTheRateNotByTheCalls) {
  std::size_t logged = 0;
  FakeClock clock;
  LogLimiter limit([&](const std::string&) { ++logged; }, 20, 1s, [&] { return clock(); });
  for (int i = 0; i < 100'000; ++i) {  // 100,000 refusals in 100 s
    limit.log("refused");
    clock.t += 1ms;
  }
  EXPECT_LE(logged, 20u + 100u + 1u);
  EXPECT_GE(logged, 100u);
  EXPECT_EQ(limit.suppressed_total(), 100'000 - static_cast<std::int64_t>(logged));
}

TEST(LogLimiter, BadSettingsAreRefused) {
  EXPECT_THROW(LogLimiter([](const std::string&) {}, 0), std::invalid_argument);
  EXPECT_THROW(LogLimiter([](const std::string&) {}, 5, 0s), std::invalid_argument);
}

}  // namespace
