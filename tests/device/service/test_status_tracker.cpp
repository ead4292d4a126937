// StatusTracker (device/service/status_tracker.hpp): when the clinic's
// DeviceStatus goes out, what it carries, and no allocation while tracking.
// No DDS: the tracker only decides and fills the message.
#include <gtest/gtest.h>

#include <cstdint>
#include <string>

#include "device/service/status_tracker.hpp"
#include "tests/support/alloc_counter.hpp"

namespace rehab::device {
namespace {

using rehab::testing::allocations;  // every operator new of this binary (tests/support/alloc_counter.hpp)
constexpr std::int64_t kMs = 1'000'000;

// A sample at t_ms (sample time) with sequence number seq.
control::StateSample at(std::int64_t t_ms, std::uint64_t seq) {
  control::StateSample s;
  s.stamp_mono_ns = 1'000'000'000 + t_ms * kMs;
  s.stamp_utc_ns = 1'700'000'000'000'000'000 + t_ms * kMs;
  s.sequence_number = seq;
  return s;
}

StatusTracker make(std::int64_t period_ms = 500) {
  auto t = StatusTracker::create("dev-1", StatusOptions{period_ms * kMs});
  EXPECT_TRUE(t) << t.error().message;
  return std::move(*t);
}

TEST(StatusTracker, FirstSampleThenOnlyEveryPeriod) {
  auto t = make(500);
  ASSERT_TRUE(t.update(at(0, 1), ""));
  EXPECT_EQ(t.status().trigger(), msg::STATUS_TRIGGER_FIRST);
  EXPECT_EQ(t.status().status_sequence(), 1u);
  EXPECT_EQ(t.status().device_id().to_string(), "dev-1");
  int written = 0;
  // 100 Hz for 2 s: a status at 500, 1000, 1500 and 2000 ms, nothing between.
  for (std::uint64_t i = 1; i <= 200; ++i) {
    if (t.update(at(static_cast<std::int64_t>(i) * 10, i + 1), "")) {
      ++written;
      EXPECT_EQ(t.status().trigger(), msg::STATUS_TRIGGER_PERIODIC);
      EXPECT_EQ(t.status().state_sequence_number(), i + 1);
      EXPECT_EQ(t.status().last_sample().mono_ns(), at(static_cast<std::int64_t>(i) * 10, 0).stamp_mono_ns);
    }
  }
  EXPECT_EQ(written, 4);
  EXPECT_EQ(t.periodic(), 4u);
  EXPECT_EQ(t.status().status_sequence(), 5u);
}

TEST(StatusTracker, EachChangeGoesOutWithItsFirstSample) {
  auto t = make(60'000);
  ASSERT_TRUE(t.update(at(0, 1), ""));
  control::StateSample s = at(10, 2);
  EXPECT_FALSE(t.update(s, ""));
  s = at(20, 3);
  s.active_fault = hardware::FaultCode::kEmergencyStop;
  ASSERT_TRUE(t.update(s, ""));
  EXPECT_EQ(t.status().trigger(), msg::STATUS_TRIGGER_CHANGE);
  EXPECT_EQ(t.status().active_fault(), msg::FAULT_EMERGENCY_STOP);
  EXPECT_EQ(t.status().state_sequence_number(), 3u);
  s = at(30, 4);
  s.active_fault = hardware::FaultCode::kEmergencyStop;
  EXPECT_FALSE(t.update(s, "")) << "the same fault again is no change";
  s.safety = control::SafetyStatus::kEmergencyStop;
  EXPECT_TRUE(t.update(s, ""));
  EXPECT_EQ(t.status().safety(), msg::SAFETY_EMERGENCY_STOP);
  s.mode = control::Mode::kProtectiveStop;
  EXPECT_TRUE(t.update(s, ""));
  EXPECT_EQ(t.status().mode(), msg::EXERCISE_MODE_PROTECTIVE_STOP);
  s.session_number = 7;
  EXPECT_TRUE(t.update(s, "dev-1-20260101T000000Z-7"));
  EXPECT_EQ(t.status().session_id().to_string(), "dev-1-20260101T000000Z-7");
  s.block_index = 1;
  EXPECT_TRUE(t.update(s, "dev-1-20260101T000000Z-7"));
  EXPECT_EQ(t.status().block_index(), 1u);
  // A repetition alone is no change; the next status carries the newest one.
  s.repetition = 3;
  EXPECT_FALSE(t.update(s, "dev-1-20260101T000000Z-7"));
  EXPECT_EQ(t.status().repetition(), 3u);
  s.session_number = 0;
  EXPECT_TRUE(t.update(s, ""));
  EXPECT_EQ(t.status().session_id().to_string(), "");
  EXPECT_EQ(t.changes(), 6u);
  EXPECT_EQ(t.periodic(), 0u);
}

TEST(StatusTracker, BadOptionsAreRefused) {
  EXPECT_FALSE(StatusTracker::create("dev-1", StatusOptions{5 * kMs}));
  EXPECT_FALSE(StatusTracker::create("dev-1", StatusOptions{61'000 * kMs}));
  EXPECT_FALSE(StatusTracker::create("", StatusOptions{}));
  EXPECT_FALSE(StatusTracker::create(std::string(32, 'd'), StatusOptions{}));
  EXPECT_TRUE(StatusTracker::create(std::string(31, 'd'), StatusOptions{}));
}

// The publisher thread drains the control loop's queue: tracking there,
// changes and session ids included, allocates nothing.
TEST(StatusTracker, TrackingAllocatesNothing) {
  auto t = make(100);
  const std::string sid(63, 's'), none;
  const auto before = allocations();
  for (std::uint64_t i = 0; i < 5000; ++i) {
    control::StateSample s = at(static_cast<std::int64_t>(i), i + 1);
    s.session_number = i / 1000;
    s.block_index = static_cast<std::uint32_t>(i / 300);
    s.mode = (i / 700) % 2 == 0 ? control::Mode::kHold : control::Mode::kAdmittance;
    (void)t.update(s, s.session_number == 0 ? none : sid);
  }
  EXPECT_EQ(allocations() - before, 0u);
  EXPECT_GT(t.changes(), 10u);
  EXPECT_GT(t.periodic(), 10u);
}

}  // namespace
}  // namespace rehab::device
