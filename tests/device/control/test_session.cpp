// The session sequencer in isolation (a recording host instead of the
// controller): start, blocks, repetitions, rests, pause / resume, and every
// way a session ends, each end written once and each plan handed back once.
// Then the same hand-back through the whole controller.
#include <gtest/gtest.h>

#include <map>
#include <memory>
#include <vector>

#include "device/control/session.hpp"
#include "tests/device/control/rig.hpp"

using namespace rehab;
using namespace rehab::control;
using hardware::DeviceModel;

namespace {

struct RecordingHost final : SessionHost {
  void enter_mode(Mode m, const PreparedBlock* b) noexcept override {
    mode = m;
    block = b;
    ++switches;
  }
  void emit_session_event(SessionEventRecord& r) noexcept override {
    r.mode = mode;
    events.push_back(r);
  }
  void retire_plan(const Plan* p) noexcept override { ++retired[p]; }

  std::size_t count(SessionEventKind k) const {
    std::size_t n = 0;
    for (const auto& e : events) n += e.kind == k;
    return n;
  }
  std::size_t ends() const { return count(SessionEventKind::kStop) + count(SessionEventKind::kAbort); }
  std::vector<SessionEventKind> kinds() const {
    std::vector<SessionEventKind> k;
    for (const auto& e : events) k.push_back(e.kind);
    return k;
  }

  Mode mode = Mode::kIdle;
  const PreparedBlock* block = nullptr;
  int switches = 0;
  std::vector<SessionEventRecord> events;
  std::map<const Plan*, int> retired;
};

std::unique_ptr<Plan> make_plan(std::uint64_t id, std::vector<BlockSpec> specs) {
  auto p = std::make_unique<Plan>();
  p->id = id;
  for (const auto& s : specs) {
    PreparedBlock b;
    b.spec = s;
    p->blocks.push_back(b);
  }
  return p;
}

BlockSpec block(Mode m, double duration_s, double rest_s = 0.0, std::uint32_t reps = 0) {
  BlockSpec b;
  b.mode = m;
  b.duration_s = duration_s;
  b.rest_s = rest_s;
  b.repetitions = reps;
  return b;
}

void run(SessionSequencer& s, double seconds) {
  for (int k = 0; k < static_cast<int>(seconds * 1000.0 + 0.5); ++k) s.update(1e-3);
}

using K = SessionEventKind;

}  // namespace

TEST(SessionSequencer, RunsBlocksRepetitionsAndRestsThenEndsOnce) {
  RecordingHost h;
  SessionSequencer s(h);
  auto plan = make_plan(11, {block(Mode::kRomAssessment, 1.0, 0.5), block(Mode::kPassiveTrajectory, 0.0, 0.0, 2)});
  EXPECT_EQ(s.start(5), CommandAck::Reason::kNoPrescription);
  s.set_prescription(plan.get());
  ASSERT_EQ(s.start(5), CommandAck::Reason::kNone);
  EXPECT_EQ(s.start(6), CommandAck::Reason::kBadRequest);  // one session at a time
  EXPECT_TRUE(s.in_session());
  EXPECT_EQ(h.mode, Mode::kRomAssessment);
  EXPECT_EQ(h.block, &plan->blocks[0]);
  run(s, 1.002);
  EXPECT_EQ(h.mode, Mode::kHold);  // the rest is held
  EXPECT_TRUE(s.resting());
  run(s, 0.502);
  EXPECT_FALSE(s.resting());
  EXPECT_EQ(h.mode, Mode::kPassiveTrajectory);
  EXPECT_EQ(s.block_index(), 1u);
  s.count_repetitions(1);
  run(s, 0.1);
  EXPECT_TRUE(s.in_session());
  s.count_repetitions(1);
  s.update(1e-3);
  EXPECT_FALSE(s.in_session());
  EXPECT_EQ(h.mode, Mode::kHold);
  EXPECT_EQ(h.kinds(), (std::vector<K>{K::kStart, K::kBlockStart, K::kBlockEnd, K::kRestStart, K::kRestEnd,
                                       K::kBlockStart, K::kRepetition, K::kRepetition, K::kBlockEnd, K::kStop}));
  for (const auto& e : h.events) {
    EXPECT_EQ(e.session_number, 5u);
    EXPECT_EQ(e.plan_id, 11u);
  }
  EXPECT_EQ(h.events.back().repetition, 2u);
  // The prescription is still in force: nothing handed back yet; no second end.
  EXPECT_TRUE(h.retired.empty());
  EXPECT_EQ(s.stop(), CommandAck::Reason::kNone);
  s.end_for_shutdown();
  EXPECT_EQ(h.ends(), 1u);
}

TEST(SessionSequencer, PauseHoldsAndFreezesTheBlockResumeRestartsIt) {
  RecordingHost h;
  SessionSequencer s(h);
  EXPECT_EQ(s.pause(), CommandAck::Reason::kNoSession);
  EXPECT_EQ(s.resume(), CommandAck::Reason::kNoSession);
  auto plan = make_plan(1, {block(Mode::kCooperativeSpring, 1.0)});
  s.set_prescription(plan.get());
  ASSERT_EQ(s.start(1), CommandAck::Reason::kNone);
  run(s, 0.6);
  EXPECT_EQ(s.pause(), CommandAck::Reason::kNone);
  EXPECT_EQ(s.pause(), CommandAck::Reason::kNone);  // idempotent: one event
  EXPECT_EQ(h.mode, Mode::kHold);
  run(s, 5.0);  // paused: the block's time stands still
  EXPECT_TRUE(s.block_active());
  EXPECT_EQ(s.resume(), CommandAck::Reason::kNone);
  EXPECT_EQ(h.mode, Mode::kCooperativeSpring);  // from the current pose again
  run(s, 0.39);
  EXPECT_TRUE(s.block_active());
  run(s, 0.02);
  EXPECT_FALSE(s.in_session());
  EXPECT_EQ(h.count(K::kPause), 1u);
  EXPECT_EQ(h.count(K::kResume), 1u);
  EXPECT_EQ(h.ends(), 1u);
}

TEST(SessionSequencer, AProtectiveStopPausesOnceAnEmergencyStopAbortsOnce) {
  RecordingHost h;
  SessionSequencer s(h);
  auto plan = make_plan(1, {block(Mode::kPassiveTrajectory, 10.0)});
  s.set_prescription(plan.get());
  ASSERT_EQ(s.start(1), CommandAck::Reason::kNone);
  s.on_stop(false, FaultCode::kProtectiveStopCommanded);
  s.on_stop(false, FaultCode::kSpeedLimit);
  EXPECT_TRUE(s.paused());
  ASSERT_EQ(h.count(K::kPause), 1u);
  EXPECT_EQ(h.events.back().cause, FaultCode::kProtectiveStopCommanded);
  s.on_stop(true, FaultCode::kEmergencyStop);
  EXPECT_FALSE(s.in_session());
  ASSERT_EQ(h.count(K::kAbort), 1u);
  EXPECT_EQ(h.events.back().cause, FaultCode::kEmergencyStop);
  // Whatever ends it afterwards finds nothing to end.
  s.on_stop(true, FaultCode::kEmergencyStop);
  EXPECT_EQ(s.stop(), CommandAck::Reason::kNone);
  s.end_for_shutdown();
  s.set_prescription(nullptr);
  EXPECT_EQ(h.ends(), 1u);
  EXPECT_EQ(h.count(K::kStop), 0u);
  EXPECT_EQ(h.retired[plan.get()], 1);  // revoked after the abort: handed back once
}

// Every way a session ends writes exactly one STOP or ABORT and hands the
// running plan back exactly once (when nothing else holds it).
TEST(SessionSequencer, EveryEndIsWrittenOnceAndEveryPlanHandedBackOnce) {
  enum class End { kLastBlock, kLastRest, kStopCommand, kSetMode, kRevoke, kShutdown, kEmergency };
  for (End end : {End::kLastBlock, End::kLastRest, End::kStopCommand, End::kSetMode, End::kRevoke, End::kShutdown,
                  End::kEmergency}) {
    RecordingHost h;
    SessionSequencer s(h);
    auto plan = make_plan(3, {block(Mode::kRomAssessment, 0.5, end == End::kLastRest ? 0.5 : 0.0)});
    auto hold = make_plan(4, {block(Mode::kHold, 0.0)});
    s.set_prescription(plan.get());
    ASSERT_EQ(s.start(9), CommandAck::Reason::kNone);
    run(s, 0.2);
    switch (end) {
      case End::kLastBlock: run(s, 0.4); break;
      case End::kLastRest: run(s, 1.0); break;
      case End::kStopCommand: (void)s.stop(); break;
      case End::kSetMode: (void)s.set_mode(hold.get()); break;
      case End::kRevoke: s.set_prescription(nullptr); break;
      case End::kShutdown: s.end_for_shutdown(); break;
      case End::kEmergency: s.on_stop(true, FaultCode::kEmergencyStop); break;
    }
    const int e = static_cast<int>(end);
    EXPECT_FALSE(s.in_session()) << e;
    EXPECT_EQ(h.ends(), 1u) << e;
    EXPECT_EQ(h.events.back().kind, end == End::kEmergency ? K::kAbort : K::kStop) << e;
    EXPECT_EQ(h.events.back().session_number, 9u) << e;
    // Try to end it again every way.
    run(s, 2.0);
    (void)s.stop();
    s.end_for_shutdown();
    s.on_stop(true, FaultCode::kEmergencyStop);
    EXPECT_EQ(h.ends(), 1u) << e;
    if (end != End::kRevoke) s.set_prescription(nullptr);
    EXPECT_EQ(h.retired[plan.get()], 1) << e;
    if (end == End::kSetMode) {
      EXPECT_EQ(h.retired[hold.get()], 1) << e;
    }
    for (const auto& [p, n] : h.retired) EXPECT_EQ(n, 1) << e;
  }
}

TEST(SessionSequencer, SetModeOverASetModeBlockEndsItOnceAndHandsItsPlanBackOnce) {
  RecordingHost h;
  SessionSequencer s(h);
  auto a = make_plan(1, {block(Mode::kPassiveTrajectory, 0.0)});
  auto b = make_plan(2, {block(Mode::kCooperativeSpring, 0.0)});
  auto idle = make_plan(3, {block(Mode::kIdle, 0.0)});
  ASSERT_EQ(s.set_mode(a.get()), CommandAck::Reason::kNone);
  EXPECT_EQ(h.mode, Mode::kPassiveTrajectory);
  EXPECT_FALSE(s.in_session());  // a single block, not a session
  ASSERT_EQ(s.set_mode(b.get()), CommandAck::Reason::kNone);
  EXPECT_EQ(h.mode, Mode::kCooperativeSpring);
  EXPECT_EQ(h.count(K::kStop), 1u);  // the passive block ended
  EXPECT_EQ(h.retired[a.get()], 1);
  EXPECT_EQ(h.retired.count(b.get()), 0u);  // still running
  ASSERT_EQ(s.set_mode(idle.get()), CommandAck::Reason::kNone);
  EXPECT_EQ(h.mode, Mode::kIdle);
  EXPECT_EQ(h.count(K::kStop), 2u);
  EXPECT_EQ(h.retired[b.get()], 1);
  EXPECT_EQ(h.retired[idle.get()], 1);  // a state, not kept
  EXPECT_EQ(s.set_mode(nullptr), CommandAck::Reason::kBadRequest);
}

TEST(SessionSequencer, AReplacedPrescriptionRunsOnAndIsHandedBackWhenTheSessionEnds) {
  RecordingHost h;
  SessionSequencer s(h);
  auto first = make_plan(1, {block(Mode::kRomAssessment, 1.0)});
  auto second = make_plan(2, {block(Mode::kHold, 1.0)});
  s.set_prescription(first.get());
  ASSERT_EQ(s.start(1), CommandAck::Reason::kNone);
  s.set_prescription(second.get());
  EXPECT_EQ(s.running_plan(), first.get());
  EXPECT_TRUE(h.retired.empty());
  run(s, 1.1);
  EXPECT_FALSE(s.in_session());
  EXPECT_EQ(h.retired[first.get()], 1);
  EXPECT_EQ(h.retired.count(second.get()), 0u);
  EXPECT_EQ(h.events.back().plan_id, 1u);
}

TEST(SessionSequencer, BlockMetricsTrackTheReferenceOrTheGuideAndTheExtremes) {
  RecordingHost h;
  SessionSequencer s(h);
  auto plan = make_plan(1, {block(Mode::kCooperativeSpring, 10.0)});
  s.set_prescription(plan.get());
  ASSERT_EQ(s.start(1), CommandAck::Reason::kNone);
  SensedState m{};
  Setpoint sp{};
  sp.track_metrics = sp.has_task_ref = true;
  sp.q_ref = TaskPose(0.1, 0.0, 0.0);
  m.q = TaskPose(0.0, 0.0, 0.0);
  s.observe(m, sp);
  m.q = TaskPose(0.3, -0.2, 0.0);  // error -0.2 on axis 0
  s.observe(m, sp);
  EXPECT_NEAR(s.metrics().md()[0], 0.15, 1e-12);
  EXPECT_NEAR(s.metrics().rmsd()[0], std::sqrt((0.01 + 0.04) / 2.0), 1e-12);
  EXPECT_EQ(s.metrics().range_min(), TaskPose(0.0, -0.2, 0.0));
  EXPECT_EQ(s.metrics().range_max(), TaskPose(0.3, 0.0, 0.0));
  sp.has_guide = true;  // against the guide where there is one
  sp.guide = TaskPose(0.3, -0.2, 0.0);
  s.restart_tracking();
  s.observe(m, sp);
  EXPECT_EQ(s.metrics().md()[0], 0.0);
  EXPECT_EQ(s.metrics().range_max()[0], 0.3);  // the extremes survive a tracking restart
  m.fk_ok = false;
  m.q = TaskPose(9.0, 9.0, 9.0);
  s.observe(m, sp);
  EXPECT_EQ(s.metrics().range_max()[0], 0.3);  // not from a failed FK
}

// Through the controller: SET_MODE replacing an active SET_MODE block hands
// the old block's plan back to the service exactly once (the service frees it
// on every hand-back; a second one could free a new plan at the same address).
TEST(SessionSequencer, TheControllerHandsEachPlanBackOnce) {
  using rehab::testing::Rig;
  Rig r(DeviceModel::kSpindle, sim::default_sim_params(DeviceModel::kSpindle));
  ASSERT_TRUE(r.ok) << r.message;
  std::map<const Plan*, int> handed_back;
  auto run_counting = [&](double seconds) {
    for (int k = 0; k < static_cast<int>(seconds * 1000.0); ++k) {
      CycleInfo ci;
      ci.cycle = r.cycle;
      ci.period_ns = r.period_ns;
      ci.scheduled_ns = 1'000'000'000 + static_cast<std::int64_t>(r.cycle) * r.period_ns;
      ++r.cycle;
      (void)r.ctl->cycle(ci);
      const Plan* p;
      while (r.link.retired.try_pop(p)) ++handed_back[p];
      StateSample x;
      while (r.link.state.try_pop(x)) {
      }
    }
  };
  run_counting(0.3);
  BlockSpec passive;
  passive.mode = Mode::kPassiveTrajectory;
  passive.adl_task = AdlTask::kCup;
  const Plan* a = r.plan({passive}, {}, false);
  ASSERT_NE(a, nullptr) << r.message;
  r.command(CommandKind::kSetMode, a);
  run_counting(0.5);
  BlockSpec spring;
  spring.mode = Mode::kCooperativeSpring;
  const Plan* b = r.plan({spring}, {}, false);
  r.command(CommandKind::kSetMode, b);
  run_counting(0.5);
  BlockSpec hold;
  hold.mode = Mode::kHold;
  const Plan* c = r.plan({hold}, {}, false);
  r.command(CommandKind::kSetMode, c);
  run_counting(0.5);
  EXPECT_EQ(r.ctl->mode(), Mode::kHold);
  EXPECT_EQ(handed_back[a], 1);
  EXPECT_EQ(handed_back[b], 1);
  EXPECT_EQ(handed_back[c], 1);
  for (const auto& [p, n] : handed_back) EXPECT_EQ(n, 1);
}
