#include "device/control/rt_loop.hpp"

#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>
#include <sys/resource.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <future>

#include "device/core/clock.hpp"
#include "device/core/log.hpp"

namespace rehab::control {

std::string_view to_string(RtPolicy p) noexcept {
  switch (p) {
    case RtPolicy::kRequire: return "require";
    case RtPolicy::kTry: return "try";
    case RtPolicy::kNone: return "none";
  }
  return "none";
}

// ---------------------------------------------------------------- set-up

Result<RtSetupReport> rt_setup(const RtOptions& opt) {
  RtSetupReport r;
  if (opt.policy == RtPolicy::kNone) return r;
  std::string refused;
  auto note = [&](const std::string& what) { refused += (refused.empty() ? "" : "; ") + what; };

  if (opt.lock_memory) {
    if (mlockall(MCL_CURRENT | MCL_FUTURE) == 0) {
      r.memory_locked = true;
    } else {
      rlimit rl{};
      getrlimit(RLIMIT_MEMLOCK, &rl);
      note(std::string("mlockall: ") + std::strerror(errno) + " (RLIMIT_MEMLOCK " + std::to_string(rl.rlim_cur) +
           " bytes; raise it or grant CAP_IPC_LOCK)");
    }
  }
  sched_param sp{};
  sp.sched_priority = opt.priority;
  if (const int e = pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp); e == 0) {
    r.fifo = true;
  } else {
    rlimit rl{};
    getrlimit(RLIMIT_RTPRIO, &rl);
    note(std::string("SCHED_FIFO priority ") + std::to_string(opt.priority) + ": " + std::strerror(e) +
         " (RLIMIT_RTPRIO " + std::to_string(rl.rlim_cur) + "; grant CAP_SYS_NICE or raise rtprio)");
  }
  if (opt.cpu >= 0) {
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(static_cast<unsigned>(opt.cpu), &set);
    if (const int e = pthread_setaffinity_np(pthread_self(), sizeof(set), &set); e == 0)
      r.affinity = true;
    else
      note(std::string("CPU affinity ") + std::to_string(opt.cpu) + ": " + std::strerror(e));
  }
  // Touch the stack the loop will use so that no page fault happens later.
  if (opt.prefault_stack_bytes > 0) {
    volatile unsigned char* buf = static_cast<volatile unsigned char*>(__builtin_alloca(opt.prefault_stack_bytes));
    for (std::size_t i = 0; i < opt.prefault_stack_bytes; i += 4096) buf[i] = 0;
  }
  if (!refused.empty()) {
    if (opt.policy == RtPolicy::kRequire) return error("real-time set-up refused: " + refused);
    r.warning = "real-time set-up partly refused, running without it: " + refused;
  }
  return r;
}

Status reserve_cpu_for_control(int cpu) {
  cpu_set_t now;
  CPU_ZERO(&now);
  if (sched_getaffinity(0, sizeof(now), &now) != 0)
    return error(std::string("CPU affinity: ") + std::strerror(errno));
  if (cpu < 0 || cpu >= CPU_SETSIZE || !CPU_ISSET(static_cast<unsigned>(cpu), &now))
    return error("CPU " + std::to_string(cpu) + " is not available to this process");
  if (CPU_COUNT(&now) < 2) return error("CPU " + std::to_string(cpu) + " is the only CPU of this process: nothing left for the other threads");
  CPU_CLR(static_cast<unsigned>(cpu), &now);
  if (sched_setaffinity(0, sizeof(now), &now) != 0)
    return error("moving the process off CPU " + std::to_string(cpu) + ": " + std::strerror(errno));
  return {};
}

// ---------------------------------------------------------------- histogram

void LatencyHistogram::add(std::int64_t ns) noexcept {
  if (ns < 0) ns = 0;
  std::size_t b;
  if (ns < 1'000'000)
    b = static_cast<std::size_t>(ns / 1000);
  else if (ns < 100'000'000)
    b = kFine + static_cast<std::size_t>((ns - 1'000'000) / 100'000);
  else
    b = kFine + kCoarse;
  ++bins_[b];
  ++count_;
  sum_ += ns;
  if (ns > max_) max_ = ns;
}

void LatencyHistogram::clear() noexcept {
  bins_.fill(0);
  count_ = 0;
  max_ = 0;
  sum_ = 0;
}

std::int64_t LatencyHistogram::quantile_ns(double q) const noexcept {
  if (count_ == 0) return 0;
  const auto want = static_cast<std::uint64_t>(q * static_cast<double>(count_ - 1)) + 1;
  std::uint64_t acc = 0;
  for (std::size_t b = 0; b < bins_.size(); ++b) {
    acc += bins_[b];
    if (acc >= want) {
      std::int64_t upper;
      if (b < kFine)
        upper = static_cast<std::int64_t>(b + 1) * 1000;
      else if (b < kFine + kCoarse)
        upper = 1'000'000 + static_cast<std::int64_t>(b - kFine + 1) * 100'000;
      else
        upper = max_;
      return upper < max_ ? upper : max_;
    }
  }
  return max_;
}

// ---------------------------------------------------------------- loop

Status RtLoop::start(std::int64_t period_ns, const RtOptions& opt, Callback cb) {
  if (running()) return error("control loop already running");
  if (period_ns < 50'000 || period_ns > 1'000'000'000)
    return error("control period must be between 50 us and 1 s");
  if (!cb) return error("control loop needs a cycle callback");
  if (opt.spin_ns < 0 || opt.spin_ns >= period_ns)
    return error("control loop spin margin must be between 0 and the period (" + std::to_string(period_ns / 1000) +
                 " us), got " + std::to_string(opt.spin_ns / 1000) + " us");
  if (thread_.joinable()) thread_.join();
  cb_ = std::move(cb);
  opt_ = opt;
  stop_.store(false);
  overruns_.store(0);
  cycles_.store(0);
  stats_ = LoopStats{};
  std::promise<Result<RtSetupReport>> ready;
  auto fut = ready.get_future();
  running_.store(true, std::memory_order_release);
  thread_ = std::thread([this, period_ns, &ready] {
    auto r = rt_setup(opt_);
    const bool ok = r.has_value();
    ready.set_value(r);
    if (!ok) {
      running_.store(false, std::memory_order_release);
      return;
    }
    run(period_ns);
    running_.store(false, std::memory_order_release);
  });
  auto r = fut.get();
  if (!r) {
    thread_.join();
    return tl::unexpected(r.error());
  }
  report_ = *r;
  // Here, on the starting thread: the control thread never logs.
  if (!report_.warning.empty()) log::warning("%s", report_.warning.c_str());
  return {};
}

void RtLoop::stop() {
  stop_.store(true, std::memory_order_release);
  if (thread_.joinable()) thread_.join();
}

void RtLoop::join() {
  if (thread_.joinable()) thread_.join();
}

LoopStats RtLoop::stats() const { return stats_; }

void RtLoop::run(std::int64_t period_ns) {
  CycleInfo info;
  info.period_ns = period_ns;
  std::int64_t next = mono_ns() + period_ns;
  std::uint32_t streak = 0;
  bool last_overran = false;
  std::uint64_t cycle = 0;
  const std::int64_t spin = opt_.spin_ns;
  while (!stop_.load(std::memory_order_acquire)) {
    const std::int64_t sleep_until = next - spin;
    timespec ts{static_cast<time_t>(sleep_until / 1'000'000'000), static_cast<long>(sleep_until % 1'000'000'000)};
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
    }
    std::int64_t woke = mono_ns();
    // Poll out the rest of the margin (no syscall: vDSO clock).
    while (woke < next) {
      __builtin_ia32_pause();
      woke = mono_ns();
    }
    info.cycle = cycle;
    info.scheduled_ns = next;
    info.woke_ns = woke;
    info.period_error_ns = woke - next;
    info.overruns = overruns_.load(std::memory_order_relaxed);
    info.overrun_streak = streak;
    info.last_overran = last_overran;
    const bool more = cb_(info);
    const std::int64_t done = mono_ns();
    const std::int64_t exec = done - woke;
    stats_.cycles = ++cycle;
    cycles_.store(cycle, std::memory_order_relaxed);
    stats_.wake_error.add(info.period_error_ns);
    stats_.exec_time.add(exec);
    if (exec > stats_.max_cycle_ns) stats_.max_cycle_ns = exec;
    if (info.period_error_ns > stats_.max_period_error_ns) stats_.max_period_error_ns = info.period_error_ns;
    next += period_ns;
    if (done > next) {
      // Overrun: the cycle ended after the next wake-up. Count it and skip
      // the wake-ups already missed.
      overruns_.fetch_add(1, std::memory_order_relaxed);
      stats_.overruns = overruns_.load(std::memory_order_relaxed);
      ++streak;
      if (streak > stats_.longest_streak) stats_.longest_streak = streak;
      last_overran = true;
      while (next < done) {
        next += period_ns;
        ++stats_.skipped_periods;
      }
    } else {
      streak = 0;
      last_overran = false;
    }
    if (!more) break;
  }
}

}  // namespace rehab::control
