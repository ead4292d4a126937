// The real-time loop: period, overrun accounting, and no allocation in the
// steady state of the full controller + safety + simulation.
#include <gtest/gtest.h>
#include <sched.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdlib>
#include <limits>
#include <memory>
#include <new>
#include <thread>
#include <vector>

#include "tests/support/alloc_counter.hpp"
#include "device/core/clock.hpp"
#include "tests/device/control/cut_short_circle.hpp"
#include "tests/device/control/rig.hpp"

using rehab::testing::allocations;  // every operator new of this binary (tests/support/alloc_counter.hpp)

using namespace rehab;
using namespace rehab::control;
using rehab::testing::Rig;
using hardware::DeviceModel;

namespace {
// Steps the controller without the rig's bookkeeping (which allocates).
void run_quiet(Rig& r, int cycles) {
  FaultRecord f;
  SessionEventRecord s;
  CommandAck a;
  StateSample x;
  const Plan* p;
  for (int k = 0; k < cycles; ++k) {
    CycleInfo ci;
    ci.cycle = r.cycle;
    ci.period_ns = r.period_ns;
    ci.scheduled_ns = 1'000'000'000 + static_cast<std::int64_t>(r.cycle) * r.period_ns;
    ++r.cycle;
    r.world->plant.patient().set_display_target(r.world->plant.time_s(), r.ctl->task_reference());
    (void)r.ctl->cycle(ci);
    while (r.link.faults.try_pop(f)) {
    }
    while (r.link.sessions.try_pop(s)) {
    }
    while (r.link.acks.try_pop(a)) {
    }
    while (r.link.state.try_pop(x)) {
    }
    while (r.link.retired.try_pop(p)) {
    }
  }
}
}  // namespace

// The zero-allocation checks below mean something only if the counter sees
// allocations at all.
TEST(Realtime, AllocationCounterCounts) {
  const std::uint64_t before = allocations();
  auto p = std::make_unique<int>(1);
  std::vector<double> v(16);
  EXPECT_GE(allocations() - before, 2u);
  EXPECT_EQ(*p + static_cast<int>(v.size()), 17);
}

TEST(Realtime, NoAllocationInSteadyStateOfEveryMode) {
  for (auto m : {DeviceModel::kSpindle, DeviceModel::kUlrr}) {
    auto p = sim::default_sim_params(m);
    p.patient.intent = sim::PatientIntent::kDisplay;
    p.patient.tremor_amplitude_si = m == DeviceModel::kSpindle ? 0.01 : 0.002;
    Rig r(m, p, [](ControlConfig& c) { c.state_rate_hz = 1000.0; });
    ASSERT_TRUE(r.ok) << r.message;
    // A session of every mode, prepared (allocated) up front.
    std::vector<BlockSpec> blocks;
    for (Mode mode : {Mode::kPassiveTrajectory, Mode::kAssistAsNeeded, Mode::kCooperativeSpring, Mode::kAdmittance, Mode::kRomAssessment, Mode::kHold}) {
      BlockSpec b;
      b.mode = mode;
      b.duration_s = 3.5;
      b.rest_s = 0.2;
      b.assist_gain = 0.7;
      b.assist_deadband_si = m == DeviceModel::kSpindle ? 0.03 : 0.005;
      if (m == DeviceModel::kSpindle) {
        b.adl_task = AdlTask::kLadle;
      } else {
        b.trajectory = TrajectoryKind::kCircle;
      }
      blocks.push_back(b);
    }
    const Plan* plan = r.plan(blocks);
    ASSERT_NE(plan, nullptr) << r.message;
    r.prescribe(plan);
    r.command(CommandKind::kStartSession);
    run_quiet(r, 500);  // warm-up: the first cycles may touch lazily initialised state
    const std::uint64_t before = allocations();
    run_quiet(r, 20000);
    const std::uint64_t after = allocations();
    EXPECT_EQ(after - before, 0u) << "allocations in 20000 cycles, model " << static_cast<int>(m);
    EXPECT_GT(r.ctl->state_sequence(), 19000u);
    EXPECT_TRUE(r.ctl->in_session() || r.ctl->mode() == Mode::kHold);
  }
}

// The hold that stops short of the ROM's edge (the IK of where it stops)
// allocates nothing either: a passive circle cut short heading for its
// lowest point, the prescribed ROM 6 mm below it (cut_short_circle.hpp).
TEST(Realtime, NoAllocationWhenTheHoldStopsShortOfTheRom) {
  auto p = sim::default_sim_params(DeviceModel::kUlrr);
  p.patient.behaviour = sim::PatientBehaviour::kPassive;
  const auto s = rehab::testing::cut_short_circle(p);
  ASSERT_TRUE(s.message.empty()) << s.message;
  const std::size_t i_end = s.end_cycle;
  ASSERT_GT(i_end, 600u);

  Rig r(DeviceModel::kUlrr, p);
  ASSERT_TRUE(r.ok) << r.message;
  r.run(0.3);
  const double lo = s.rom_y_lo_m;
  const Plan* plan = r.plan({s.block}, s.limits);
  ASSERT_NE(plan, nullptr) << r.message;
  r.prescribe(plan);
  r.command(CommandKind::kStartSession);
  r.step();
  run_quiet(r, static_cast<int>(i_end) - 500);  // to 0.5 s before the block ends
  ASSERT_FALSE(r.ctl->resting());
  const std::uint64_t before = allocations();
  run_quiet(r, 1500);  // the block's end, the hold's start and 1 s of rest
  const std::uint64_t after = allocations();
  EXPECT_EQ(after - before, 0u);
  EXPECT_TRUE(r.ctl->resting());
  EXPECT_GE(r.ctl->task_state().q[1], lo);
}

TEST(Realtime, LoopKeepsItsPeriodAndCountsOverruns) {
  RtLoop loop;
  std::atomic<int> n{0};
  RtOptions opt;
  opt.policy = RtPolicy::kNone;
  ASSERT_TRUE(loop.start(1'000'000, opt, [&](const CycleInfo& ci) {
    // Cycles 100..111 overrun (1.5 periods of work).
    if (ci.cycle >= 100 && ci.cycle < 112) {
      const std::int64_t end = mono_ns() + 1'500'000;
      while (mono_ns() < end) {
      }
    }
    if (ci.cycle == 112) {
      EXPECT_GE(ci.overrun_streak, 12u);
      EXPECT_TRUE(ci.last_overran);
    }
    n.fetch_add(1);
    return ci.cycle < 400;
  }));
  loop.join();
  const LoopStats s = loop.stats();
  EXPECT_EQ(s.cycles, 401u);
  EXPECT_GE(s.overruns, 12u);  // more if the shared machine preempted us
  EXPECT_GE(s.skipped_periods, 12u);
  EXPECT_GT(s.wake_error.count(), 0u);
}

TEST(Realtime, HybridWaitNeverWakesEarlyAndRejectsABadMargin) {
  RtLoop loop;
  RtOptions opt;
  opt.policy = RtPolicy::kNone;
  opt.spin_ns = 1'000'000;  // a whole period: nothing left to sleep
  auto bad = loop.start(1'000'000, opt, [](const CycleInfo&) { return false; });
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message.find("spin margin"), std::string::npos) << bad.error().message;
  opt.spin_ns = 300'000;
  std::int64_t min_error = std::numeric_limits<std::int64_t>::max();
  ASSERT_TRUE(loop.start(1'000'000, opt, [&](const CycleInfo& ci) {
    if (ci.period_error_ns < min_error) min_error = ci.period_error_ns;
    return ci.cycle < 200;
  }));
  loop.join();
  // The poll ends at the scheduled time, never before it.
  EXPECT_GE(min_error, 0);
  EXPECT_EQ(loop.stats().cycles, 201u);
}

TEST(Realtime, PolicyRequireFailsCleanlyWithoutPrivileges) {
  RtOptions opt;
  opt.policy = RtPolicy::kRequire;
  opt.priority = 99;
  RtLoop loop;
  auto st = loop.start(1'000'000, opt, [](const CycleInfo&) { return false; });
  // As root with CAP_SYS_NICE the set-up succeeds; otherwise the error names the cause.
  if (!st) {
    EXPECT_NE(st.error().message.find("real-time set-up refused"), std::string::npos) << st.error().message;
  } else {
    loop.join();
    EXPECT_TRUE(loop.setup_report().fifo);
  }
}

TEST(Realtime, ControllerOnTheRealLoopAllocatesNothing) {
  Rig r(DeviceModel::kSpindle, sim::default_sim_params(DeviceModel::kSpindle));
  ASSERT_TRUE(r.ok);
  BlockSpec b;
  b.mode = Mode::kPassiveTrajectory;
  b.adl_task = AdlTask::kJar;
  b.duration_s = 10.0;
  r.prescribe(r.plan({b}));
  r.command(CommandKind::kStartSession);
  RtLoop loop;
  RtOptions opt;
  opt.policy = RtPolicy::kTry;
  std::atomic<std::uint64_t> at_start{0}, at_end{0};
  ASSERT_TRUE(loop.start(1'000'000, opt, [&](const CycleInfo& ci) {
    if (ci.cycle == 300) at_start.store(allocations());
    const bool more = r.ctl->cycle(ci);
    if (ci.cycle == 1800) at_end.store(allocations());
    return more && ci.cycle < 1800;
  }));
  // Drain the queues from this thread like the publisher does (no allocation either).
  StateSample x;
  while (loop.running()) {
    while (r.link.state.try_pop(x)) {
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  loop.join();
  EXPECT_EQ(at_end.load() - at_start.load(), 0u);
  std::printf("[ measured ] 1 kHz loop in the test: wake-up error p50 %lld us, p99 %lld us, max %lld us, overruns %llu\n",
              static_cast<long long>(loop.stats().wake_error.quantile_ns(0.5) / 1000),
              static_cast<long long>(loop.stats().wake_error.quantile_ns(0.99) / 1000),
              static_cast<long long>(loop.stats().wake_error.max_ns() / 1000),
              static_cast<unsigned long long>(loop.stats().overruns));
}

// --rt-cpu: the control thread's CPU is kept free of the process's other
// threads (they inherit the reduced mask); a CPU the process may not use,
// or its only CPU, is an error naming it.
TEST(Realtime, ReservingTheControlCpuMovesLaterThreadsOffIt) {
  cpu_set_t all;
  CPU_ZERO(&all);
  ASSERT_EQ(sched_getaffinity(0, sizeof(all), &all), 0);
  auto bad = rehab::control::reserve_cpu_for_control(CPU_SETSIZE - 1);
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message.find("not available"), std::string::npos) << bad.error().message;
  if (CPU_COUNT(&all) < 2) GTEST_SKIP() << "one CPU: nothing to reserve";
  int first = 0;
  while (!CPU_ISSET(static_cast<unsigned>(first), &all)) ++first;
  // In a thread of its own, so the test process keeps its mask.
  bool ok = false, child_off = false;
  std::thread t([&] {
    ok = rehab::control::reserve_cpu_for_control(first).has_value();
    std::thread child([&] {
      cpu_set_t m;
      CPU_ZERO(&m);
      child_off = sched_getaffinity(0, sizeof(m), &m) == 0 && !CPU_ISSET(static_cast<unsigned>(first), &m) &&
                  CPU_COUNT(&m) == CPU_COUNT(&all) - 1;
    });
    child.join();
  });
  t.join();
  EXPECT_TRUE(ok);
  EXPECT_TRUE(child_off) << "a thread created afterwards still runs on CPU " << first;
}

// Each queued state sample wakes the publisher thread (ControllerLink::
// state_ready): without it the publisher found a sample only at its next
// 1 ms poll, up to a whole period late (tests/bench/bench_dds_latency.cpp).
TEST(Realtime, EveryQueuedStateSampleWakesThePublisher) {
  for (double rate : {1000.0, 100.0}) {
    Rig r(DeviceModel::kSpindle, Rig::params(DeviceModel::kSpindle), [&](ControlConfig& c) { c.state_rate_hz = rate; });
    ASSERT_TRUE(r.ok) << r.message;
    const std::uint32_t before = r.link.state_ready.generation();
    const std::uint64_t seq0 = r.ctl->state_sequence();
    r.run(1.0);
    const std::uint64_t samples = r.ctl->state_sequence() - seq0;
    EXPECT_EQ(samples, static_cast<std::uint64_t>(rate));
    EXPECT_EQ(static_cast<std::uint64_t>(r.link.state_ready.generation() - before), samples) << rate << " Hz";
  }
}
