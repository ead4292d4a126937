#include "device/dds/fastdds_log.hpp"

#include <gtest/gtest.h>

#include <string>
#include <thread>

#include <fastdds/dds/log/Log.hpp>

#include "device/core/log.hpp"

namespace rehab::dds {
namespace {

using namespace std::chrono_literals;
using Clock = LogLimiter::Clock;

// --log-level debug lets Fast DDS's warnings through its own filter (its
// default verbosity, Error, drops them before any consumer), into the log.
TEST(FastDdsLog, DebugThresholdShowsFastDdsWarnings) {
  namespace fdds = eprosima::fastdds::dds;
  ASSERT_EQ(fdds::Log::GetVerbosity(), fdds::Log::Kind::Error);
  log::set_threshold(log::Level::kDebug);
  install_fastdds_log();
  EXPECT_EQ(fdds::Log::GetVerbosity(), fdds::Log::Kind::Warning);
  testing::internal::CaptureStderr();
  EPROSIMA_LOG_WARNING(REHAB_TEST, "a warning of Fast DDS");
  fdds::Log::Flush();
  const std::string err = testing::internal::GetCapturedStderr();
  EXPECT_NE(err.find("warning: "), std::string::npos) << err;
  EXPECT_NE(err.find("a warning of Fast DDS"), std::string::npos) << err;
  log::set_threshold(log::Level::kInfo);
  fdds::Log::SetVerbosity(fdds::Log::Kind::Error);
}

TEST(LogLimiter, PrintsABudgetPerCategoryThenCounts) {
  LogLimiter l;
  const auto t0 = Clock::now();
  int printed = 0;
  for (int i = 0; i < 100; ++i) printed += l.consider("RTCP", "noise", t0 + i * 1ms).print ? 1 : 0;
  EXPECT_EQ(printed, LogLimiter::kBudget);
  EXPECT_EQ(l.suppressed_total(), 100u - LogLimiter::kBudget);
  // Another category has a budget of its own.
  EXPECT_TRUE(l.consider("SECURITY", "handshake failed", t0 + 200ms).print);
}

TEST(LogLimiter, TheLastPrintedEntrySaysTheRestIsCounted) {
  LogLimiter l;
  const auto t0 = Clock::now();
  LogLimiter::Decision d;
  for (int i = 0; i < LogLimiter::kBudget; ++i) d = l.consider("RTCP", "noise", t0);
  EXPECT_TRUE(d.print);
  EXPECT_NE(d.preface.find("further ones are counted"), std::string::npos) << d.preface;
}

TEST(LogLimiter, ANewWindowReportsTheSuppressedCountAndPrintsAgain) {
  LogLimiter l;
  const auto t0 = Clock::now();
  for (int i = 0; i < LogLimiter::kBudget + 7; ++i) l.consider("RTCP", "noise", t0);
  const auto d = l.consider("RTCP", "noise", t0 + LogLimiter::kWindow + 1ms);
  EXPECT_TRUE(d.print);
  EXPECT_NE(d.preface.find("7 more Fast DDS log entries of category RTCP suppressed"), std::string::npos)
      << d.preface;
}

TEST(LogLimiter, ManyEmptyTcpReadsWithinASecondMeanAWedgedTransport) {
  LogLimiter l;
  const auto t0 = Clock::now();
  const std::string empty_read = "Bad RTCP body size: 0 (expected: 65500)";
  int wedged_events = 0;
  for (int i = 0; i < LogLimiter::kWedgeRate - 1; ++i)
    wedged_events += l.consider("RTCP", empty_read, t0 + i * 100us).wedged_now ? 1 : 0;
  EXPECT_EQ(wedged_events, 0);
  EXPECT_FALSE(l.wedged());
  EXPECT_TRUE(l.consider("RTCP", empty_read, t0 + 200ms).wedged_now);
  EXPECT_TRUE(l.wedged());
  // Reported once only.
  EXPECT_FALSE(l.consider("RTCP", empty_read, t0 + 201ms).wedged_now);
}

TEST(LogLimiter, OccasionalShortReadsAreNotAWedge) {
  LogLimiter l;
  const auto t0 = Clock::now();
  // 500 per second for 5 s: a bad link, not the endless loop.
  for (int i = 0; i < 2500; ++i) EXPECT_FALSE(l.consider("RTCP", "Bad RTCP body size: 0 (expected: 12)", t0 + i * 2ms).wedged_now);
  // Other errors never count, however many.
  for (int i = 0; i < 5000; ++i) l.consider("RTCP_MSG_IN", "Size of incoming TCP message is bigger", t0 + 6s);
  EXPECT_FALSE(l.wedged());
}

TEST(TeardownDeadline, DisarmedInTimeLetsTheProcessGoOn) {
  { TeardownDeadline d(2s, "quick teardown", 4); }
  SUCCEED();
}

TEST(TeardownDeadlineDeathTest, ATeardownThatHangsEndsTheProcessWithItsCode) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  EXPECT_EXIT(
      {
        TeardownDeadline d(50ms, "stuck teardown", kExitTransportFault);
        std::this_thread::sleep_for(5s);
      },
      ::testing::ExitedWithCode(kExitTransportFault), "stuck teardown did not finish within 50 ms");
}

}  // namespace
}  // namespace rehab::dds
