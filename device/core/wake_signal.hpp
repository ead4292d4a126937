#pragma once
// Wakes one sleeping consumer thread from a producer that must not block:
// the real-time control thread tells the DDS publisher thread that a sample
// is in its SPSC queue (an event count on a Linux futex).
//
//   consumer:  for (;;) { auto g = sig.generation(); drain(); sig.wait_until(g, deadline); }
//   producer:  queue.try_push(x); sig.notify();
//
// notify() never allocates, locks or blocks: two atomic operations, and one
// futex wake system call only while the consumer is asleep in wait_until
// (which returns at once when a notify came after it read `generation()`,
// so none is lost). Any number of producers, exactly one consumer.
#include <linux/futex.h>
#include <sys/syscall.h>
#include <time.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdint>

namespace rehab {

class WakeSignal {
 public:
  // Producer side: real-time safe.
  void notify() noexcept {
    count_.fetch_add(1, std::memory_order_seq_cst);
    if (sleeping_.load(std::memory_order_seq_cst)) {
      (void)syscall(SYS_futex, reinterpret_cast<std::uint32_t*>(&count_), FUTEX_WAKE_PRIVATE, 1, nullptr, nullptr, 0);
    }
  }

  // Consumer side: the count to pass to wait_until, read before draining.
  std::uint32_t generation() const noexcept { return count_.load(std::memory_order_acquire); }

  // Consumer side: polls (no system call) until notify() has been called
  // since `seen` was read, or until CLOCK_MONOTONIC reaches deadline_ns. For
  // a notification expected within microseconds: a sleeping thread wakes tens
  // of microseconds late on a virtual machine. True when notified.
  bool spin_until(std::uint32_t seen, std::int64_t deadline_ns) const noexcept {
    for (unsigned k = 0;; ++k) {
      if (count_.load(std::memory_order_acquire) != seen) return true;
      if ((k & 15u) == 0 && now_ns() >= deadline_ns) return count_.load(std::memory_order_acquire) != seen;
#if defined(__x86_64__) || defined(__i386__)
      __builtin_ia32_pause();
#endif
    }
  }

  // Consumer side: sleeps until notify() has been called since `seen` was
  // read, or until CLOCK_MONOTONIC reaches deadline_ns. True when notified.
  bool wait_until(std::uint32_t seen, std::int64_t deadline_ns) noexcept {
    sleeping_.store(true, std::memory_order_seq_cst);
    timespec ts{};
    ts.tv_sec = static_cast<time_t>(deadline_ns / 1'000'000'000);
    ts.tv_nsec = static_cast<long>(deadline_ns % 1'000'000'000);
    while (count_.load(std::memory_order_seq_cst) == seen) {
      // FUTEX_WAIT_BITSET: an absolute CLOCK_MONOTONIC deadline. Returns at
      // once when the count no longer equals `seen` (no lost wake-up).
      const long r = syscall(SYS_futex, reinterpret_cast<std::uint32_t*>(&count_), FUTEX_WAIT_BITSET_PRIVATE, seen,
                             &ts, nullptr, FUTEX_BITSET_MATCH_ANY);
      if (r != 0 && errno == ETIMEDOUT) break;
    }
    sleeping_.store(false, std::memory_order_relaxed);
    return count_.load(std::memory_order_acquire) != seen;
  }

 private:
  static std::int64_t now_ns() noexcept {
    timespec ts{};
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
  }
  static_assert(sizeof(std::atomic<std::uint32_t>) == sizeof(std::uint32_t) &&
                    std::atomic<std::uint32_t>::is_always_lock_free,
                "the futex word is the atomic itself");
  std::atomic<std::uint32_t> count_{0};
  std::atomic<bool> sleeping_{false};
};

}  // namespace rehab
