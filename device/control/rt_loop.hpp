#pragma once
// The real-time loop: one dedicated thread at a fixed period, absolute-time
// sleeps (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)), and the whole
// real-time set-up (SCHED_FIFO, mlockall, stack prefault, CPU affinity) in
// one place: rt_setup().
//
// Policy when the process may not do real-time (no CAP_SYS_NICE, RLIMIT_RTPRIO
// or RLIMIT_MEMLOCK too small):
//   kRequire  start() fails with the reason;
//   kTry      one clear warning on stderr (at start, from the starting thread)
//             and the loop runs with normal scheduling;
//   kNone     no attempt (tests, CI).
//
// The cycle is a callback over fixed-size values (libfranka style):
//   bool cycle(const CycleInfo&) noexcept;   // false: stop the loop
// It must not allocate, lock, log or block. Overruns (the cycle ends after
// the next period's wake-up time) are counted, reported in CycleInfo and
// LoopStats, never silent; the loop then skips the missed wake-ups rather
// than running a burst of late cycles.
//
// Thread safety: start()/stop() from one owner thread. stats() may be read
// from any thread (atomics; the histogram is copied with relaxed loads and
// is approximate while running).
#include <array>
#include <atomic>
#include <cstdint>
#include <functional>
#include <string>
#include <thread>

#include "device/core/result.hpp"

namespace rehab::control {

enum class RtPolicy : std::uint8_t { kRequire, kTry, kNone };
std::string_view to_string(RtPolicy p) noexcept;

struct RtOptions {
  RtPolicy policy = RtPolicy::kTry;
  int priority = 80;           // SCHED_FIFO priority (1..99)
  int cpu = -1;                // pin to this CPU (-1: no affinity)
  bool lock_memory = true;     // mlockall(MCL_CURRENT | MCL_FUTURE)
  std::size_t prefault_stack_bytes = 256 * 1024;
  // Hybrid wait: sleep until spin_ns before the wake-up time, then poll the
  // clock. On a stock or virtualised kernel the sleep alone wakes late by
  // 50-800 us (timer and vCPU wake-up latency); the poll absorbs whatever
  // part of that lateness falls inside the margin, at a CPU cost of about
  // spin_ns / period. 0: sleep only. Valid: 0 <= spin_ns < period.
  std::int64_t spin_ns = 0;
};

// What rt_setup() managed to do (for the log and DeviceInfo).
struct RtSetupReport {
  bool fifo = false;
  bool memory_locked = false;
  bool affinity = false;
  std::string warning;  // empty when everything asked for was granted
};

// Applies RtOptions to the calling thread. kRequire: an error if anything
// asked for was refused. Not real-time itself (call at thread start).
Result<RtSetupReport> rt_setup(const RtOptions& opt);

// Keeps `cpu` for the control thread: the calling thread, and every thread it
// creates afterwards (DDS, the service's publisher, ...), run on the other
// CPUs. Call at process start, before any thread exists and before the loop's
// rt_setup() pins itself to `cpu`. Without isolcpus the kernel still runs its
// own threads and interrupts there; this only keeps the process's own work
// off the control thread's CPU. An error names the CPU and the reason.
Status reserve_cpu_for_control(int cpu);

struct CycleInfo {
  std::uint64_t cycle = 0;            // 0, 1, 2 ... (skipped periods are not cycles)
  std::int64_t scheduled_ns = 0;      // CLOCK_MONOTONIC wake-up time of this cycle
  std::int64_t woke_ns = 0;           // when the thread actually ran
  std::int64_t period_ns = 0;
  std::int64_t period_error_ns = 0;   // woke - scheduled (>= 0 on a sane kernel)
  std::uint64_t overruns = 0;         // total so far
  std::uint32_t overrun_streak = 0;   // consecutive overrunning cycles up to the previous one
  bool last_overran = false;          // the previous cycle overran
};

// Fixed histogram of wake-up errors: 1 us bins up to 1 ms, then 100 us bins
// up to 100 ms; beyond: the last bin. No allocation.
class LatencyHistogram {
 public:
  static constexpr std::size_t kFine = 1000;   // [0, 1 ms) in 1 us
  static constexpr std::size_t kCoarse = 990;  // [1 ms, 100 ms) in 100 us
  void add(std::int64_t ns) noexcept;
  void clear() noexcept;
  std::uint64_t count() const noexcept { return count_; }
  std::int64_t max_ns() const noexcept { return max_; }
  // q in [0, 1]; upper edge of the bin that holds the quantile.
  std::int64_t quantile_ns(double q) const noexcept;
  double mean_ns() const noexcept { return count_ ? static_cast<double>(sum_) / static_cast<double>(count_) : 0.0; }

 private:
  std::array<std::uint64_t, kFine + kCoarse + 1> bins_{};
  std::uint64_t count_ = 0;
  std::int64_t max_ = 0;
  std::int64_t sum_ = 0;
};

struct LoopStats {
  std::uint64_t cycles = 0;
  std::uint64_t overruns = 0;
  std::uint64_t skipped_periods = 0;
  std::uint32_t longest_streak = 0;    // most consecutive overrunning cycles
  std::int64_t max_cycle_ns = 0;       // longest callback execution
  std::int64_t max_period_error_ns = 0;
  LatencyHistogram wake_error;         // woke - scheduled
  LatencyHistogram exec_time;          // callback duration
};

class RtLoop {
 public:
  using Callback = std::function<bool(const CycleInfo&)>;

  RtLoop() = default;
  ~RtLoop() { stop(); }
  RtLoop(const RtLoop&) = delete;
  RtLoop& operator=(const RtLoop&) = delete;

  // Starts the thread; the first cycle is one period after start.
  // kRequire and a refused set-up: an error, no thread.
  Status start(std::int64_t period_ns, const RtOptions& opt, Callback cb);
  // Asks the loop to end after its current cycle and joins it.
  void stop();
  bool running() const noexcept { return running_.load(std::memory_order_acquire); }
  // Waits until the loop ends by itself (callback returned false) or stop().
  void join();

  const RtSetupReport& setup_report() const noexcept { return report_; }
  // A consistent copy once the loop has ended; approximate while running.
  LoopStats stats() const;
  std::uint64_t overruns() const noexcept { return overruns_.load(std::memory_order_relaxed); }
  std::uint64_t cycles() const noexcept { return cycles_.load(std::memory_order_relaxed); }

 private:
  void run(std::int64_t period_ns);

  Callback cb_;
  std::thread thread_;
  std::atomic<bool> stop_{false};
  std::atomic<bool> running_{false};
  std::atomic<std::uint64_t> overruns_{0};
  std::atomic<std::uint64_t> cycles_{0};
  RtSetupReport report_;
  RtOptions opt_;
  LoopStats stats_;  // written by the loop thread only
};

}  // namespace rehab::control
