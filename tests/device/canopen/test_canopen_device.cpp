// The device controller (device/control) on the "canopen" backend with the
// simulated CiA 402 drives on the virtual bus, no DDS: start-up at the
// robot's posture, exercises that move the robots through CANopen, and a
// drive fault mid-exercise that must end in a protective stop with the
// drive fault named, then recover only after the cause is gone and REARM.
// Runs in real time (1 ms cycles, paced like the RT loop), ~10 s in total.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <thread>

#include "device/canopen/canopen_backend.hpp"
#include "device/canopen/sim_bus.hpp"
#include "device/canopen/embedded_configs.hpp"
#include "device/control/controller.hpp"
#include "device/control/plan.hpp"
#include "device/core/clock.hpp"
#include "device/core/units.hpp"

using namespace rehab;
using namespace rehab::control;
using hardware::DeviceModel;
using hardware::FaultCode;
namespace co = rehab::canopen;
namespace hw = rehab::hardware;

namespace {

constexpr std::int64_t kPeriodNs = 1'000'000;

Result<co::BusConfig> bus_config(DeviceModel m) {
  auto b = co::parse_bus_config(co::embedded_bus_config(m == DeviceModel::kUlrr ? "ulrr" : "spindle"), "built-in");
  if (b) b->interface = "virtual";
  return b;
}

Result<std::unique_ptr<hw::HardwareSystem>> make_system(DeviceModel m, co::BusConfig bus) {
  hw::HardwareConfig hc;
  hc.model = m;
  hc.period = hw::Duration(kPeriodNs);
  auto parts = co::make_canopen_parts(std::move(bus), hc.period, nullptr, m, co::simulated_drives());
  if (!parts) return tl::unexpected(parts.error());
  return std::make_unique<hw::HardwareSystem>("canopen", std::move(*parts), hc);
}

// The controller on the CANopen robot, cycled in real time by the test thread.
struct CanRig {
  explicit CanRig(DeviceModel m) : model(m) {
    auto bus = bus_config(m);
    if (!bus) {
      message = bus.error().message;
      return;
    }
    auto s = make_system(m, *bus);
    if (!s) {
      message = s.error().message;
      return;
    }
    sys = std::move(*s);
    if (auto c = sys->configure(); !c) {
      message = c.error().message;
      return;
    }
    cfg = default_control_config(m, sys->info());
    cfg.command_mode = hw::CommandMode::kPosition;  // IP / CSP drives
    cfg.safety.clinic_link = ClinicLinkPolicy::kOff;
    ctl = std::make_unique<DeviceController>(*sys, make_task_model(m), cfg, link);
    auto st = ctl->prepare();
    ok = st.has_value();
    if (!ok) message = st.error().message;
    planner = make_task_model(m);
    t_ns = mono_ns();
  }
  ~CanRig() {
    if (sys) sys->shutdown();
  }
  co::CanopenBus& bus() { return *co::bus_of(*sys); }
  co::SimDrive& drive(std::size_t i) { return co::as_simulated(bus().simulation())->rack().drive(i); }

  // One control period, paced in real time (a late cycle is re-based, as the RT loop skips).
  bool step() {
    t_ns += kPeriodNs;
    const std::int64_t wait = t_ns - mono_ns();
    if (wait > 0) std::this_thread::sleep_for(std::chrono::nanoseconds(wait));
    else if (wait < -5 * kPeriodNs) t_ns = mono_ns();
    CycleInfo ci;
    ci.cycle = cycle++;
    ci.period_ns = kPeriodNs;
    ci.scheduled_ns = t_ns;
    ci.woke_ns = mono_ns();
    const bool more = ctl->cycle(ci);
    drain();
    return more;
  }
  void run(double seconds) {
    const auto n = static_cast<int>(seconds * 1000.0 + 0.5);
    for (int i = 0; i < n; ++i) step();
  }
  void drain() {
    FaultRecord f;
    while (link.faults.try_pop(f)) faults.push_back(f);
    SessionRecord s;
    while (link.sessions.try_pop(s)) sessions.push_back(s);
    CommandAck a;
    while (link.acks.try_pop(a)) acks.push_back(a);
    StateSample x;
    while (link.state.try_pop(x)) ++states;
    const Plan* p;
    while (link.retired.try_pop(p)) std::erase_if(plans, [p](const auto& u) { return u.get() == p; });
  }
  const Plan* plan(std::vector<BlockSpec> blocks) {
    PlanRequest rq;
    rq.blocks = std::move(blocks);
    rq.prescription = true;
    auto p = build_plan(rq, cfg, *planner, ++plan_id);
    if (!p) {
      message = p.error().message;
      return nullptr;
    }
    plans.push_back(std::move(*p));
    return plans.back().get();
  }
  void command(CommandKind k) {
    ControlRequest r;
    r.kind = ControlRequest::Kind::kCommand;
    r.command = k;
    r.command_sequence = ++cmd_seq;
    r.session_number = 7;
    link.last_command_ns.store(t_ns);
    (void)link.requests.try_push(r);
  }
  void prescribe(const Plan* p) {
    ControlRequest r;
    r.kind = ControlRequest::Kind::kSetPrescription;
    r.plan = p;
    (void)link.requests.try_push(r);
  }
  const FaultRecord* active_fault(FaultCode c) const {
    for (const auto& f : faults)
      if (f.code == c && f.active) return &f;
    return nullptr;
  }
  const FaultRecord* first_drive_fault() const {
    for (const auto& f : faults)
      if (f.active && (f.code == FaultCode::kDriveFault || f.code == FaultCode::kDriveEmcy ||
                       f.code == FaultCode::kDriveHeartbeatLost))
        return &f;
    return nullptr;
  }
  std::size_t count_events(SessionEventKind k) const {
    std::size_t n = 0;
    for (const auto& s : sessions) n += s.kind == k;
    return n;
  }
  const CommandAck* last_ack() const { return acks.empty() ? nullptr : &acks.back(); }

  // A passive exercise: the ULRR circle, the SPINDLE screwdriver profile.
  bool start_passive() {
    BlockSpec b;
    b.mode = Mode::kPassive;
    if (model == DeviceModel::kUlrr) b.trajectory = TrajectoryKind::kCircle;
    else b.adl_task = AdlTask::kScrewdriver;
    b.repetitions = 5;
    const Plan* p = plan({b});
    if (!p) return false;
    prescribe(p);
    command(CommandKind::kStartSession);
    step();
    return ctl->in_session();
  }

  DeviceModel model;
  std::unique_ptr<hw::HardwareSystem> sys;
  ControlConfig cfg;
  ControllerLink link;
  std::unique_ptr<DeviceController> ctl;
  std::unique_ptr<TaskModel> planner;
  std::vector<std::unique_ptr<Plan>> plans;
  std::vector<FaultRecord> faults;
  std::vector<SessionRecord> sessions;
  std::vector<CommandAck> acks;
  std::uint64_t states = 0, cycle = 0, cmd_seq = 0, plan_id = 0;
  std::int64_t t_ns = 0;
  bool ok = false;
  std::string message;
};

double distance(const Axes& a, const Axes& b) {
  double d = 0;
  for (std::size_t i = 0; i < 3; ++i) d = std::max(d, std::abs(a[i] - b[i]));
  return d;
}

// Runs an exercise for `seconds` and checks that the handle moved and the drives follow.
void expect_exercise_moves(CanRig& r, double seconds, double min_task_motion, double max_joint_lag) {
  ASSERT_TRUE(r.start_passive()) << r.message;
  const Axes q0 = r.ctl->task_state().q;
  double moved = 0, lag = 0;
  const auto n = static_cast<int>(seconds * 1000.0);
  for (int k = 0; k < n; ++k) {
    r.step();
    moved = std::max(moved, distance(r.ctl->task_state().q, q0));
    // Commanded (IP / CSP target) against reported position, after the approach has started.
    const auto& cmd = r.sys->command();
    const auto& js = r.sys->joint_state();
    if (k > 100 && cmd.mode == hw::CommandMode::kPosition) lag = std::max(lag, distance(cmd.position_si, js.position_si));
  }
  EXPECT_TRUE(r.ctl->in_session());
  EXPECT_EQ(r.ctl->safety_status(), SafetyStatus::kOk);
  EXPECT_TRUE(r.faults.empty()) << "first fault: " << hw::to_string(r.faults.front().code) << " axis "
                                << r.faults.front().axis << " (" << co::to_string(r.bus().axes()[r.faults.front().axis]->fault().kind)
                                << ")";
  EXPECT_GT(moved, min_task_motion);
  EXPECT_LT(lag, max_joint_lag);
  std::printf("  %s: handle moved %.4f (task units), largest target-to-actual joint lag %.5f\n",
              r.model == DeviceModel::kUlrr ? "ULRR" : "SPINDLE", moved, lag);
  for (std::size_t i = 0; i < 3; ++i) EXPECT_TRUE(r.bus().axes()[i]->operation_enabled()) << "axis " << i;
}

}  // namespace

TEST(CanopenDevice, UlrrStartsAtItsHomePosture) {
  CanRig r(DeviceModel::kUlrr);
  ASSERT_TRUE(r.ok) << r.message;
  const Axes home = make_task_model(DeviceModel::kUlrr)->home_joints();
  for (std::size_t i = 0; i < 3; ++i) {
    EXPECT_NEAR(r.sys->joint_state().position_si[i], home[i], 2.0 / std::abs(r.bus().axes()[i]->scaling().counts_per_unit()))
        << "axis " << i;
  }
  // The simulated encoder reports it in counts, as an absolute encoder does.
  EXPECT_NEAR(r.drive(0).position_counts(), home[0] * 300000.0 / (2 * kPi), 1.0);
  r.run(0.2);
  EXPECT_TRUE(r.faults.empty());
  EXPECT_EQ(r.ctl->mode(), Mode::kIdle);
}

TEST(CanopenDevice, ImplausibleStartPositionIsRefused) {
  {  // outside a drive's range: an unhomed encoder
    auto bus = bus_config(DeviceModel::kUlrr);
    ASSERT_TRUE(bus);
    bus->drives[0].sim_initial_position = deg_to_rad(-120.0);
    auto sys = make_system(DeviceModel::kUlrr, *bus);
    ASSERT_TRUE(sys) << sys.error().message;
    auto c = (*sys)->configure();
    ASSERT_FALSE(c);
    EXPECT_NE(c.error().message.find("drive 'drive_unit_1' (node 1) reports -120.00 deg"), std::string::npos)
        << c.error().message;
    EXPECT_NE(c.error().message.find("not a plausible configuration"), std::string::npos) << c.error().message;
  }
  {  // each drive in range, but the arm cannot be there: the five-bar folded onto itself
    auto bus = bus_config(DeviceModel::kUlrr);
    ASSERT_TRUE(bus);
    bus->drives[0].sim_initial_position = deg_to_rad(90.0);
    bus->drives[1].sim_initial_position = deg_to_rad(90.0);
    auto sys = make_system(DeviceModel::kUlrr, *bus);
    ASSERT_TRUE(sys) << sys.error().message;
    auto c = (*sys)->configure();
    ASSERT_FALSE(c);
    EXPECT_NE(c.error().message.find("at start-up"), std::string::npos) << c.error().message;
    EXPECT_NE(c.error().message.find("drive_unit_1 90.00 deg"), std::string::npos) << c.error().message;
  }
}

TEST(CanopenDevice, UlrrPassiveExerciseMovesTheRobot) {
  CanRig r(DeviceModel::kUlrr);
  ASSERT_TRUE(r.ok) << r.message;
  r.run(0.1);
  // 3 s of the circle: the handle moves centimetres; the drives stay within 1 deg of their targets.
  expect_exercise_moves(r, 3.0, 0.02, deg_to_rad(1.0));
}

TEST(CanopenDevice, SpindlePassiveExerciseMovesTheRobot) {
  CanRig r(DeviceModel::kSpindle);
  ASSERT_TRUE(r.ok) << r.message;
  r.run(0.1);
  expect_exercise_moves(r, 2.5, deg_to_rad(5.0), deg_to_rad(5.0));
}

// The test: a drive fault mid-exercise brings the device to a protective stop.
TEST(CanopenDevice, DriveFaultMidExerciseIsProtectiveStopThenRearm) {
  CanRig r(DeviceModel::kUlrr);
  ASSERT_TRUE(r.ok) << r.message;
  r.run(0.1);
  ASSERT_TRUE(r.start_passive()) << r.message;
  r.run(1.5);
  ASSERT_TRUE(r.faults.empty());
  ASSERT_EQ(r.ctl->mode(), Mode::kPassive);

  // Drive unit 2 (joint 1, node 2) trips on over-current: EMCY 0x2310, fault reaction, fault.
  r.drive(1).inject(co::SimFault::over_current);
  int cycles = -1;
  for (int k = 0; k < 50 && cycles < 0; ++k) {
    r.step();
    if (r.ctl->mode() == Mode::kProtectiveStop) cycles = k + 1;
  }
  ASSERT_GE(cycles, 0) << "no protective stop";
  EXPECT_LE(cycles, 3);  // EMCY on the next cycle
  const FaultRecord* f = r.first_drive_fault();
  ASSERT_NE(f, nullptr);
  EXPECT_TRUE(f->code == FaultCode::kDriveEmcy || f->code == FaultCode::kDriveFault) << hw::to_string(f->code);
  EXPECT_EQ(f->axis, 1u);
  EXPECT_EQ(f->detail, 0x2310u);
  EXPECT_EQ(f->measured_si, 2.0);  // node id
  EXPECT_EQ(r.ctl->safety_status(), SafetyStatus::kFault);
  EXPECT_EQ(r.count_events(SessionEventKind::kPause), 1u);  // a protective stop pauses the session
  std::printf("  drive fault -> protective stop in %d cycle(s): %s axis %u detail 0x%04X\n", cycles,
              std::string(hw::to_string(f->code)).c_str(), f->axis, f->detail);

  // The robot comes to rest; the faulted drive is in fault, the others hold.
  r.run(0.3);
  EXPECT_EQ(r.drive(1).state(), co::cia402::State::fault);
  EXPECT_TRUE(r.bus().axes()[0]->operation_enabled());
  EXPECT_EQ(r.ctl->mode(), Mode::kProtectiveStop);
  // Motion is refused until re-armed.
  r.command(CommandKind::kResume);
  r.step();
  ASSERT_NE(r.last_ack(), nullptr);
  EXPECT_FALSE(r.last_ack()->accepted);

  // REARM: the over-current is gone, the drive is reset and powers up again from where it is.
  const std::size_t faults_before = r.faults.size();
  r.command(CommandKind::kRearm);
  r.step();
  ASSERT_NE(r.last_ack(), nullptr);
  EXPECT_TRUE(r.last_ack()->accepted) << "blocked by " << hw::to_string(r.last_ack()->blocking_fault);
  EXPECT_EQ(r.ctl->mode(), Mode::kHold);
  r.run(0.2);
  EXPECT_EQ(r.drive(1).state(), co::cia402::State::operation_enabled);
  EXPECT_TRUE(r.bus().axes()[1]->operation_enabled());
  EXPECT_EQ(r.ctl->safety_status(), SafetyStatus::kOk);
  bool cleared = false, new_active = false;
  for (std::size_t i = faults_before; i < r.faults.size(); ++i) {
    cleared |= !r.faults[i].active;
    new_active |= r.faults[i].active;
  }
  EXPECT_TRUE(cleared);
  EXPECT_FALSE(new_active);
  // ... and the paused session continues.
  r.command(CommandKind::kResume);
  r.run(0.5);
  EXPECT_EQ(r.ctl->mode(), Mode::kPassive);
  EXPECT_EQ(r.ctl->safety_status(), SafetyStatus::kOk);
}

TEST(CanopenDevice, LostDriveMidExerciseRefusesRearmWhileSilent) {
  CanRig r(DeviceModel::kSpindle);
  ASSERT_TRUE(r.ok) << r.message;
  r.run(0.1);
  ASSERT_TRUE(r.start_passive()) << r.message;
  r.run(1.0);
  ASSERT_TRUE(r.faults.empty());
  r.drive(2).inject(co::SimFault::node_loss);  // cable cut at node 3
  int cycles = -1;
  for (int k = 0; k < 200 && cycles < 0; ++k) {
    r.step();
    if (r.ctl->mode() == Mode::kProtectiveStop) cycles = k + 1;
  }
  ASSERT_GE(cycles, 0);
  EXPECT_LE(cycles, 13);  // missing process data within 10-12 SYNCs
  const FaultRecord* f = r.first_drive_fault();
  ASSERT_NE(f, nullptr);
  EXPECT_EQ(f->code, FaultCode::kDriveHeartbeatLost);
  EXPECT_EQ(f->axis, 2u);
  r.run(0.2);
  r.command(CommandKind::kRearm);
  r.step();
  ASSERT_NE(r.last_ack(), nullptr);
  EXPECT_FALSE(r.last_ack()->accepted);
  EXPECT_EQ(r.last_ack()->reason, CommandAck::Reason::kCauseStillPresent);
  EXPECT_EQ(r.last_ack()->blocking_fault, FaultCode::kDriveHeartbeatLost);
  EXPECT_EQ(r.ctl->mode(), Mode::kProtectiveStop);
}
