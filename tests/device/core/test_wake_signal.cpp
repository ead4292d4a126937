#include "device/core/wake_signal.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <thread>

#include "device/core/clock.hpp"

namespace rehab {
namespace {

constexpr std::int64_t kFar = 30'000'000'000;  // 30 s: a lost wake-up fails the test instead of passing late

TEST(WakeSignal, ANotifyBeforeTheWaitIsNotLost) {
  WakeSignal s;
  const std::uint32_t seen = s.generation();
  s.notify();  // after the consumer read the count, before it sleeps
  EXPECT_TRUE(s.wait_until(seen, mono_ns() + kFar));
  EXPECT_TRUE(s.spin_until(seen, mono_ns() + kFar));
  EXPECT_NE(s.generation(), seen);
}

TEST(WakeSignal, WithoutANotifyTheWaitEndsAtTheDeadline) {
  WakeSignal s;
  const std::uint32_t seen = s.generation();
  const std::int64_t deadline = mono_ns() + 20'000'000;
  EXPECT_FALSE(s.wait_until(seen, deadline));
  EXPECT_GE(mono_ns(), deadline);
  const std::int64_t spin_deadline = mono_ns() + 2'000'000;
  EXPECT_FALSE(s.spin_until(seen, spin_deadline));
  EXPECT_GE(mono_ns(), spin_deadline);
  EXPECT_FALSE(s.wait_until(seen, mono_ns() - 1));  // a deadline already passed
}

// Every notify of another thread wakes the sleeping consumer: 2000 hand-offs,
// one item at a time, each waited for with a 30 s deadline.
TEST(WakeSignal, ANotifyFromAnotherThreadWakesTheSleeper) {
  WakeSignal s;
  std::atomic<int> items{0}, acked{0};
  constexpr int kN = 2000;
  std::thread producer([&] {
    for (int i = 1; i <= kN; ++i) {
      while (acked.load() != i - 1) std::this_thread::yield();
      std::this_thread::sleep_for(std::chrono::microseconds(50));  // the consumer is asleep by now (usually)
      items.store(i);
      s.notify();
    }
  });
  int consumed = 0, woken = 0;
  while (consumed < kN) {
    const std::uint32_t seen = s.generation();
    if (items.load() > consumed) {
      consumed = items.load();
      acked.store(consumed);
      continue;
    }
    if (!s.wait_until(seen, mono_ns() + kFar)) break;  // timed out: a notify was lost
    ++woken;
  }
  producer.join();
  EXPECT_EQ(consumed, kN);
  EXPECT_GE(woken, kN / 2);
}

}  // namespace
}  // namespace rehab
