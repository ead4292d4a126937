// The device controller (device/control) on the "canopen" backend with the
// simulated CiA 402 drives on the virtual bus, no DDS: start-up at the
// robot's posture, exercises that move the robots through CANopen, and a
// drive fault mid-exercise that must end in a protective stop with the
// drive fault named, then recover only after the cause is gone and REARM.
// Runs in real time (1 ms cycles, paced like the RT loop), ~10 s in total.
#include <gtest/gtest.h>

#include <linux/can.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <functional>
#include <optional>
#include <thread>

#include "device/canopen/canopen_backend.hpp"
#include "device/canopen/plant_bus.hpp"
#include "device/canopen/sim_bus.hpp"
#include "device/canopen/embedded_configs.hpp"
#include "device/control/controller.hpp"
#include "device/control/plan.hpp"
#include "device/core/clock.hpp"
#include "device/core/units.hpp"
#include "tests/device/control/rig.hpp"
#include "tests/support/alloc_counter.hpp"

using namespace rehab;
using namespace rehab::control;
using hardware::DeviceModel;
using hardware::FaultCode;
namespace co = rehab::canopen;
namespace hw = rehab::hardware;

namespace {

constexpr std::int64_t kPeriodNs = 1'000'000;

// The built-in bus file; torque = true: every drive in cyclic synchronous torque (mode 10).
Result<co::BusConfig> bus_config(DeviceModel m, bool torque = false) {
  auto b = co::parse_bus_config(co::embedded_bus_config(m == DeviceModel::kUlrr ? "ulrr" : "spindle"), "built-in");
  if (b) b->interface = "virtual";
  if (b && torque) {
    for (auto& d : b->drives) d.mode = co::cia402::Mode::cyclic_sync_torque;
  }
  return b;
}

// The drives on their own motor models (simulated_drives) or moving the simulated robot (plant_drives).
Result<std::unique_ptr<hw::HardwareSystem>> make_system(DeviceModel m, co::BusConfig bus,
                                                        const co::BusSimulationFactory& drives = co::simulated_drives(),
                                                        const co::CaptureOptions& capture = {}) {
  hw::HardwareConfig hc;
  hc.model = m;
  hc.period = hw::Duration(kPeriodNs);
  auto parts = co::make_canopen_parts(std::move(bus), hc.period, nullptr, m, drives, nullptr, capture);
  if (!parts) return tl::unexpected(parts.error());
  return std::make_unique<hw::HardwareSystem>("canopen", std::move(*parts), hc);
}

// The controller on the CANopen robot, cycled in real time by the test thread:
// its drives move the simulated robot (plant and patient of `params`).
struct CanRig {
  // torque_drives: the drives in CST and the controller in effort commands (else IP / CSP, positions).
  // capture: the bus traffic to a file (--can-capture).
  explicit CanRig(DeviceModel m, std::optional<sim::SimParams> params = std::nullopt,
                  std::function<void(ControlConfig&)> tweak = {}, bool torque_drives = false,
                  const co::CaptureOptions& capture = {})
      : model(m) {
    auto bus = bus_config(m, torque_drives);
    if (!bus) {
      message = bus.error().message;
      return;
    }
    auto s = make_system(m, *bus, co::plant_drives(params ? *params : sim::default_sim_params(m)), capture);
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
    cfg.command_mode = torque_drives ? hw::CommandMode::kEffort : hw::CommandMode::kPosition;
    cfg.safety.clinic_link = ClinicLinkPolicy::kOff;
    if (tweak) tweak(cfg);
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
  sim::SimPlant& plant() { return co::as_plant_bus(bus().simulation())->plant(); }
  double max_true_speed() {
    double v = 0.0;
    for (double w : plant().motor_velocity()) v = std::max(v, std::abs(w));
    return v;
  }

  // One control period, paced in real time (a late cycle is re-based, as the RT loop skips),
  // or on a simulated clock as fast as it goes (realtime = false).
  bool step() {
    t_ns += kPeriodNs;
    const std::int64_t wait = t_ns - mono_ns();
    if (!realtime) {
    } else if (wait > 0) std::this_thread::sleep_for(std::chrono::nanoseconds(wait));
    else if (wait < -5 * kPeriodNs) t_ns = mono_ns();
    CycleInfo ci;
    ci.cycle = cycle++;
    ci.period_ns = kPeriodNs;
    ci.scheduled_ns = t_ns;
    ci.woke_ns = realtime ? mono_ns() : t_ns;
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
  const Plan* plan(std::vector<BlockSpec> blocks, SafetyLimits lim = {}, bool prescription = true) {
    PlanRequest rq;
    rq.blocks = std::move(blocks);
    rq.limits = lim;
    rq.prescription = prescription;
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
    for (int k = 0; k < 20 && !ctl->in_session(); ++k) step();
    if (!ctl->in_session()) {
      message = "START_SESSION: " + std::string(last_ack() && last_ack()->accepted ? "accepted" : "refused") +
                (faults.empty() ? std::string() : ", fault " + std::string(hw::to_string(faults.front().code)));
    }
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
  bool realtime = true;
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

// A node reboots mid-exercise (power glitch): it comes back pre-operational
// with its factory configuration. The boot-up latches a drive fault (detail
// 0xB007); REARM re-configures the node on the cycle path (its SDO
// configuration, PDO mapping, NMT start) before it is enabled again.
TEST(CanopenDevice, NodeRebootMidExerciseIsAFaultAndRearmReconfiguresIt) {
  CanRig r(DeviceModel::kUlrr);
  ASSERT_TRUE(r.ok) << r.message;
  r.run(0.1);
  ASSERT_TRUE(r.start_passive()) << r.message;
  r.run(1.0);
  ASSERT_TRUE(r.faults.empty());
  r.drive(1).restore();  // node 2 reboots
  int cycles = -1;
  for (int k = 0; k < 50 && cycles < 0; ++k) {
    r.step();
    if (r.ctl->mode() == Mode::kProtectiveStop) cycles = k + 1;
  }
  ASSERT_GE(cycles, 0) << "no protective stop";
  EXPECT_LE(cycles, 3);
  const FaultRecord* f = r.first_drive_fault();
  ASSERT_NE(f, nullptr);
  EXPECT_EQ(f->code, FaultCode::kDriveFault);
  EXPECT_EQ(f->detail, 0xB007u);  // node rebooted
  EXPECT_EQ(f->axis, 1u);
  EXPECT_EQ(f->measured_si, 2.0);
  EXPECT_EQ(r.bus().axes()[1]->fault().kind, co::AxisFaultKind::node_rebooted);
  r.run(0.3);  // the rebooted node produces no heartbeat (0x1017 = 0) and has its default mapping
  EXPECT_EQ(r.drive(1).nmt_state(), co::NmtState::pre_operational);
  EXPECT_EQ(r.drive(1).od().get<std::uint16_t>(co::od::producer_heartbeat), 0u);
  EXPECT_EQ(r.drive(1).od().get<std::uint8_t>(co::od::rpdo_map, 0), 1u);

  const std::size_t faults_before = r.faults.size();
  r.command(CommandKind::kRearm);
  r.step();
  ASSERT_NE(r.last_ack(), nullptr);
  EXPECT_TRUE(r.last_ack()->accepted) << "blocked by " << hw::to_string(r.last_ack()->blocking_fault);
  int enabled_after = -1;
  for (int k = 0; k < 500 && enabled_after < 0; ++k) {
    r.step();
    if (r.bus().axes()[1]->operation_enabled()) enabled_after = k + 1;
  }
  ASSERT_GE(enabled_after, 0) << "node 2 not enabled again; reset: " << co::to_string(r.bus().axes()[1]->last_reset());
  std::printf("  [ measured ] rebooted node re-configured (%zu SDO writes) and enabled %d cycles after REARM\n",
              r.bus().axes()[1]->configuration_script().size(), enabled_after);
  // Configured as at bring-up: heartbeat, mode, the IP mapping, operational.
  EXPECT_EQ(r.drive(1).nmt_state(), co::NmtState::operational);
  EXPECT_EQ(r.drive(1).od().get<std::uint16_t>(co::od::producer_heartbeat), 20u);
  EXPECT_EQ(r.drive(1).od().get<std::int8_t>(co::cia402::obj::modes_of_operation), 7);
  EXPECT_EQ(r.drive(1).od().get<std::uint32_t>(co::od::rpdo_map, 2), 0x60C10120u);
  EXPECT_EQ(r.drive(1).od().get<std::uint32_t>(co::od::tpdo_map + 1, 1), 0x606C0020u);
  EXPECT_EQ(r.drive(1).state(), co::cia402::State::operation_enabled);
  EXPECT_FALSE(r.bus().axes()[1]->fault());
  r.run(0.2);
  EXPECT_EQ(r.ctl->safety_status(), SafetyStatus::kOk);
  bool new_active = false;
  for (std::size_t i = faults_before; i < r.faults.size(); ++i) new_active |= r.faults[i].active;
  EXPECT_FALSE(new_active);
  r.command(CommandKind::kResume);
  r.run(0.5);
  EXPECT_EQ(r.ctl->mode(), Mode::kPassive);
  EXPECT_EQ(r.ctl->safety_status(), SafetyStatus::kOk);
}

// Torque drives hold position when the loop stops sending set-points (a
// stall, or the service's start-up before its loop runs): the ULRR lift does
// not fall with its last torque (zero, or the last gravity compensation).
TEST(CanopenDevice, TorqueDrivesHoldWhenTheLoopStops) {
  CanRig r(DeviceModel::kUlrr, std::nullopt, {}, true);
  ASSERT_TRUE(r.ok) << r.message;
  // Enabled by prepare() with no torque yet; the loop starts 0.5 s later (the service creates its DDS entities).
  const double z0 = r.plant().output_position()[2];
  std::this_thread::sleep_for(std::chrono::milliseconds(500));  // the keep-alive thread steps the bus, no SYNC
  r.t_ns = mono_ns();
  r.step();
  const double z1 = r.plant().output_position()[2];
  std::printf("  [ measured ] lift moved %.3f mm in the 0.5 s before the loop ran\n", (z1 - z0) * 1e3);
  EXPECT_LT(std::abs(z1 - z0), 0.5e-3);
  EXPECT_TRUE(r.faults.empty()) << hw::to_string(r.faults.front().code);
  r.run(0.2);
  EXPECT_TRUE(r.faults.empty()) << hw::to_string(r.faults.front().code);
}

// Nobody steps the virtual bus for longer than the heartbeat consumer time
// (here: set-up holds it; in the service: the keep-alive thread preempted on a
// loaded machine). The keep-alive then steps the simulated drives before it
// supervises their heartbeats, as read() does: no false "heartbeat lost".
TEST(CanopenDevice, KeepaliveAfterALongGapDoesNotTakeTheDrivesForLost) {
  CanRig r(DeviceModel::kSpindle);
  ASSERT_TRUE(r.ok) << r.message;
  r.run(0.1);
  {
    co::CanopenBus::Exclusive hold(r.bus());
    std::this_thread::sleep_for(std::chrono::milliseconds(150));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(30));  // the keep-alive thread runs
  r.t_ns = mono_ns();
  r.run(0.1);
  EXPECT_TRUE(r.faults.empty()) << hw::to_string(r.faults.front().code) << " axis " << r.faults.front().axis;
  for (const auto& a : r.bus().axes()) EXPECT_FALSE(a->fault()) << co::to_string(a->fault().kind);
}

// The drive-related safety faults of tests/device/control/test_safety.cpp,
// over CANopen: the drives move the simulated robot and its patient. On a
// simulated clock (as fast as it goes).
namespace {
sim::SimParams with_patient(DeviceModel m, sim::PatientBehaviour b) {
  auto p = sim::default_sim_params(m);
  p.patient.behaviour = b;
  return p;
}
int until_fault(CanRig& r, FaultCode c, int max_cycles) {
  for (int k = 0; k < max_cycles; ++k) {
    r.step();
    if (r.active_fault(c)) return k;
  }
  return -1;
}
void simulated_clock(CanRig& r) {
  r.realtime = false;
  r.bus().set_keepalive(false);
}
void expect_blocked(CanRig& r) {
  EXPECT_EQ(r.ctl->mode(), Mode::kProtectiveStop);
  r.command(CommandKind::kResume);  // motion is refused until re-armed
  r.step();
  ASSERT_NE(r.last_ack(), nullptr);
  EXPECT_FALSE(r.last_ack()->accepted);
}
void expect_rearm(CanRig& r) {
  r.command(CommandKind::kRearm);
  r.step();
  ASSERT_NE(r.last_ack(), nullptr);
  EXPECT_TRUE(r.last_ack()->accepted) << "blocked by " << hw::to_string(r.last_ack()->blocking_fault);
  EXPECT_EQ(r.ctl->mode(), Mode::kHold);
}
void set_patient(CanRig& r, sim::PatientBehaviour b, Axes force = {}, double grip_in_s = 0.0) {
  auto pp = r.plant().patient().params();
  pp.behaviour = b;
  pp.constant_force = force;
  pp.grip_delay_s = r.plant().time_s() + grip_in_s;  // plant time ran during the bus's bring-up
  r.plant().patient().set_params(pp);
}
}  // namespace

TEST(CanopenDevice, JointTorqueLimitOnPositionDrivesWhenThePatientBlocksTheMotion) {
  auto p = with_patient(DeviceModel::kSpindle, sim::PatientBehaviour::kResist);
  p.patient.max_effort = 3.0;
  CanRig r(DeviceModel::kSpindle, p, [](ControlConfig& c) {
    for (auto& j : c.safety.joints) j.max_effort_si = 1.0;
  });
  ASSERT_TRUE(r.ok) << r.message;
  simulated_clock(r);
  r.run(0.6);
  ASSERT_TRUE(r.start_passive()) << r.message;
  const int k = until_fault(r, FaultCode::kJointTorqueLimit, 8000);
  ASSERT_GE(k, 0) << "no torque fault";
  expect_blocked(r);
  r.run(0.5);
  expect_rearm(r);
}

TEST(CanopenDevice, JointVelocityLimitOnTorqueDrives) {
  CanRig r(DeviceModel::kSpindle, with_patient(DeviceModel::kSpindle, sim::PatientBehaviour::kAbsent), {}, true);
  ASSERT_TRUE(r.ok) << r.message;
  simulated_clock(r);
  r.run(0.3);
  r.plant().set_external_force({0.0, 0.0, 1.0});  // a hard shove in idle (torque-free)
  const int k = until_fault(r, FaultCode::kJointVelocityLimit, 2000);
  ASSERT_GE(k, 0) << "no velocity fault";
  EXPECT_LT(std::abs(r.active_fault(FaultCode::kJointVelocityLimit)->measured_si),
            1.2 * r.cfg.safety.joints[0].max_velocity_si);
  r.plant().set_external_force({});
  r.run(0.3);
  EXPECT_LT(r.max_true_speed(), 0.01);
  expect_blocked(r);
  expect_rearm(r);
}

TEST(CanopenDevice, JointPositionLimitOnTorqueDrives) {
  CanRig r(DeviceModel::kSpindle, with_patient(DeviceModel::kSpindle, sim::PatientBehaviour::kAbsent),
           [](ControlConfig& c) {
             for (auto& j : c.safety.joints) j.position_min_si = deg_to_rad(-15.0);
           },
           true);
  ASSERT_TRUE(r.ok) << r.message;
  simulated_clock(r);
  set_patient(r, sim::PatientBehaviour::kForce, {0.0, 0.0, 0.3}, 0.4);
  r.run(0.3);
  BlockSpec b;
  b.mode = Mode::kRom;
  const Plan* pl = r.plan({b}, {}, false);
  ASSERT_NE(pl, nullptr) << r.message;
  {
    ControlRequest rq;  // SET_MODE carries its plan
    rq.kind = ControlRequest::Kind::kCommand;
    rq.command = CommandKind::kSetMode;
    rq.command_sequence = ++r.cmd_seq;
    rq.plan = pl;
    (void)r.link.requests.try_push(rq);
  }
  const int k = until_fault(r, FaultCode::kJointPositionLimit, 3000);
  ASSERT_GE(k, 0) << "no position fault";
  EXPECT_GE(r.active_fault(FaultCode::kJointPositionLimit)->measured_si, deg_to_rad(-16.0));
  expect_blocked(r);
  set_patient(r, sim::PatientBehaviour::kAbsent);
  r.run(2.0);
  expect_rearm(r);
}

// The controller's side of the bus states (docs/canopen.md, "A real bus"):
// error-passive goes on; bus-off is a protective stop; after the restart
// REARM resets the latches and the drives' master-heartbeat faults.
TEST(CanopenDevice, ErrorPassiveGoesOnBusOffStopsAndRearmsAfterTheRestart) {
  CanRig r(DeviceModel::kUlrr);
  ASSERT_TRUE(r.ok) << r.message;
  simulated_clock(r);
  r.run(0.1);
  ASSERT_TRUE(r.start_passive()) << r.message;
  r.run(0.5);
  auto& vbus = co::as_simulated(r.bus().simulation())->bus();
  vbus.set_bus_state(rehab::can::BusState::error_passive);
  r.run(0.3);
  EXPECT_TRUE(r.faults.empty()) << "error passive still communicates";
  EXPECT_EQ(r.ctl->mode(), Mode::kPassive);
  vbus.set_bus_state(rehab::can::BusState::bus_off);
  int cycles = -1;
  for (int k = 0; k < 20 && cycles < 0; ++k) {
    r.step();
    if (r.ctl->mode() == Mode::kProtectiveStop) cycles = k + 1;
  }
  ASSERT_GE(cycles, 0);
  ASSERT_NE(r.active_fault(FaultCode::kCanBusOff), nullptr);
  r.run(0.3);  // the drives hear no master heartbeat: they fault (EMCY 0x8130) and stop
  EXPECT_EQ(r.drive(0).state(), co::cia402::State::fault);
  r.command(CommandKind::kRearm);
  r.step();
  ASSERT_NE(r.last_ack(), nullptr);
  EXPECT_FALSE(r.last_ack()->accepted) << "still bus-off";
  vbus.set_bus_state(rehab::can::BusState::error_active);  // the controller restarted
  r.run(0.1);
  r.command(CommandKind::kRearm);
  r.step();
  ASSERT_NE(r.last_ack(), nullptr);
  EXPECT_TRUE(r.last_ack()->accepted) << "blocked by " << hw::to_string(r.last_ack()->blocking_fault);
  r.run(0.3);
  for (std::size_t i = 0; i < 3; ++i) EXPECT_TRUE(r.bus().axes()[i]->operation_enabled()) << "axis " << i;
  r.command(CommandKind::kResume);
  r.run(0.5);
  EXPECT_EQ(r.ctl->mode(), Mode::kPassive);
  EXPECT_EQ(r.ctl->safety_status(), SafetyStatus::kOk);
}

namespace {

// The demo plan of deploy/demo/<robot>-demo.toml, in SI (what the clinic's
// plan conversion hands the device): a passive trajectory, a cooperative
// spring block and an admittance block, with the plan's limits.
struct DemoPlan {
  std::vector<BlockSpec> blocks;
  SafetyLimits limits;
};

DemoPlan demo_plan(DeviceModel m) {
  DemoPlan d;
  BlockSpec passive, spring, adm;
  passive.mode = Mode::kPassive;
  spring.mode = Mode::kSpring;
  adm.mode = Mode::kAdmittance;
  if (m == DeviceModel::kUlrr) {
    passive.trajectory = TrajectoryKind::kCircle;
    passive.path_speed_m_s = 0.100;
    passive.repetitions = 1;
    passive.rest_s = 2;
    spring.trajectory = TrajectoryKind::kCoopCircle;
    spring.path_size_m = 0.140;
    spring.spring_stiffness_N_m = 20.0;  // 0.02 N/mm
    spring.duration_s = 10;
    spring.rest_s = 2;
    adm.admittance_mass_kg = 2.0;
    adm.admittance_damping_Ns_m = 20.0;    // 0.02 N s/mm
    adm.admittance_stiffness_N_m = 10.0;   // 0.01 N/mm
    adm.duration_s = 10;
    d.limits.rom = {AxisRange{-0.150, 0.150}, AxisRange{0.150, 0.450}, AxisRange{0.0, 0.300}};
    d.limits.max_linear_speed_m_s = 0.200;
    d.limits.max_force_N = 60.0;
  } else {
    passive.adl_task = AdlTask::kJar;
    passive.repetitions = 2;
    passive.rest_s = 2;
    spring.spring_stiffness_Nm_rad = 0.02 * 180.0 / kPi;  // 0.02 Nm/deg
    spring.duration_s = 10;
    spring.rest_s = 2;
    adm.adl_task = AdlTask::kCup;
    adm.duration_s = 10;
    d.limits.rom = {AxisRange{deg_to_rad(-60.0), deg_to_rad(60.0)}, AxisRange{deg_to_rad(-60.0), deg_to_rad(60.0)},
                    AxisRange{deg_to_rad(-90.0), deg_to_rad(90.0)}};
    d.limits.max_angular_speed_rad_s = deg_to_rad(120.0);
    d.limits.max_force_N = 40.0;
    d.limits.max_torque_Nm = 4.0;
  }
  d.blocks = {passive, spring, adm};
  return d;
}

struct BlockMetrics {
  Axes md{}, rmsd{};
  std::uint32_t repetitions = 0;
};

// Runs the demo plan on a rig (the "sim" backend's testing::Rig or CanRig)
// until the session ends; the per-block MD / RMSD of the BLOCK_END events.
template <class R>
std::vector<BlockMetrics> run_demo(R& r, DeviceModel m, std::string& why) {
  const DemoPlan d = demo_plan(m);
  r.run(0.5);
  const Plan* p = r.plan(d.blocks, d.limits);
  if (!p) {
    why = "plan refused: " + r.message;
    return {};
  }
  r.prescribe(p);
  r.command(CommandKind::kStartSession);
  std::vector<BlockMetrics> out;
  std::size_t seen = 0;
  for (int k = 0; k < 60000 && out.size() < d.blocks.size(); ++k) {
    r.step();
    for (; seen < r.sessions.size(); ++seen) {
      const auto& e = r.sessions[seen];
      if (e.kind == SessionEventKind::kBlockEnd) {
        BlockMetrics b;
        b.md = e.tracking_md_si;
        b.rmsd = e.tracking_rmsd_si;
        b.repetitions = e.repetition;
        out.push_back(b);
      }
    }
    for (const auto& f : r.faults) {
      if (f.active) {
        why = "fault " + std::string(hw::to_string(f.code)) + " on axis " + std::to_string(f.axis);
        return out;
      }
    }
  }
  if (out.size() < d.blocks.size()) why = "the session did not end";
  return out;
}

double to_display(DeviceModel m, std::size_t axis, double v) {
  return (m == DeviceModel::kSpindle || axis == 3) ? v * 180.0 / kPi : v * 1e3;  // deg or mm
}

void print_blocks(DeviceModel m, const char* what, const std::vector<BlockMetrics>& sim_b,
                  const std::vector<BlockMetrics>& can_b) {
  const char* unit = m == DeviceModel::kSpindle ? "deg" : "mm";
  static const char* const names[] = {"passive", "spring", "admittance"};
  for (std::size_t b = 0; b < std::max(sim_b.size(), can_b.size()) && b < 3; ++b) {
    std::printf("  [ measured ] %s %s, %-10s", m == DeviceModel::kUlrr ? "ULRR" : "SPINDLE", what, names[b]);
    for (const auto* v : {&sim_b, &can_b}) {
      std::printf(v == &sim_b ? "  sim MD" : "  canopen MD");
      if (b >= v->size()) {
        std::printf(" (not reached)");
        continue;
      }
      for (std::size_t i = 0; i < 3; ++i) std::printf(" %.3f", to_display(m, i, (*v)[b].md[i]));
      std::printf(" RMSD");
      for (std::size_t i = 0; i < 3; ++i) std::printf(" %.3f", to_display(m, i, (*v)[b].rmsd[i]));
    }
    std::printf(" (%s)\n", unit);
  }
}

// The demo plan on the "sim" backend and over CANopen, same plant, patient
// and seed (deploy/run-demo's 7), the CANopen robot on a simulated clock.
// The passive block's MD / RMSD must agree within 20 % on every task axis
// that moves; the interaction blocks are printed (the patient in the loop
// makes them sensitive to any difference: they vary by more than that
// from seed to seed on the sim backend alone). Returns whether the whole
// plan ran on CANopen without a fault.
bool compare_demo_tracking(DeviceModel m, bool torque_drives, bool within_20_percent = true) {
  auto params = sim::default_sim_params(m);
  params.seed = params.patient.seed = 7;
  rehab::testing::Rig simr(m, params);
  EXPECT_TRUE(simr.ok) << simr.message;
  std::string why_sim, why_can;
  const auto sim_blocks = run_demo(simr, m, why_sim);
  CanRig canr(m, params, {}, torque_drives);
  EXPECT_TRUE(canr.ok) << canr.message;
  if (!canr.ok) return false;
  canr.realtime = false;
  canr.bus().set_keepalive(false);  // the simulated clock alone steps the drives and the robot
  const auto can_blocks = run_demo(canr, m, why_can);
  print_blocks(m, torque_drives ? "CST drives" : "IP/CSP drives", sim_blocks, can_blocks);
  EXPECT_EQ(sim_blocks.size(), 3u) << why_sim;
  EXPECT_GE(can_blocks.size(), 1u) << why_can;
  if (sim_blocks.empty() || can_blocks.empty()) return false;
  for (std::size_t i = 0; i < 3 && within_20_percent; ++i) {
    const double md = sim_blocks[0].md[i], rmsd = sim_blocks[0].rmsd[i];
    if (md < 1e-6) continue;  // an axis the passive reference does not move
    EXPECT_NEAR(can_blocks[0].md[i], md, 0.2 * md) << "passive MD, task axis " << i;
    EXPECT_NEAR(can_blocks[0].rmsd[i], rmsd, 0.2 * rmsd) << "passive RMSD, task axis " << i;
  }
  if (can_blocks.size() < 3) std::printf("  [ measured ] over CANopen the plan stopped: %s\n", why_can.c_str());
  return can_blocks.size() == 3;
}

}  // namespace

// The shipped bus files: IP (ULRR) and CSP (SPINDLE) drives, position commands.
TEST(CanopenDevice, SpindleDemoPlanTracksLikeTheSimBackend) {
  EXPECT_TRUE(compare_demo_tracking(DeviceModel::kSpindle, false));
}
TEST(CanopenDevice, UlrrDemoPlanOnPositionDrivesIsMeasured) {
  // Position commands are a different control law from the sim backend's torques: the passive
  // circle tracks 3-4x worse (the sim backend with command_mode = "position" 3x), and the rest after
  // the cooperative block drifts out of the ROM (there too). Measured, not compared.
  (void)compare_demo_tracking(DeviceModel::kUlrr, false, false);
}
// Torque drives (CST): the controller's torques go through; the whole plan runs.
TEST(CanopenDevice, SpindleDemoPlanOnTorqueDrivesTracksLikeTheSimBackend) {
  EXPECT_TRUE(compare_demo_tracking(DeviceModel::kSpindle, true));
}
TEST(CanopenDevice, UlrrDemoPlanOnTorqueDrivesTracksLikeTheSimBackend) {
  // The rest after the cooperative block can drift to the ROM's edge (on the sim backend too): passive only.
  (void)compare_demo_tracking(DeviceModel::kUlrr, true);
}

// ---------------------------------------------------------------- bus capture

namespace {

std::string temp_path(const std::string& name) {
  return (std::filesystem::temp_directory_path() / ("rehab-can-" + std::to_string(::getpid()) + "-" + name)).string();
}

bool have_tool(const char* name) { return std::system((std::string("command -v ") + name + " >/dev/null 2>&1").c_str()) == 0; }

// Runs a shell command; its stdout lines.
std::vector<std::string> run_lines(const std::string& cmd, int* status = nullptr) {
  std::vector<std::string> out;
  FILE* p = ::popen(cmd.c_str(), "r");
  if (!p) return out;
  char buf[512];
  std::string line;
  while (std::fgets(buf, sizeof buf, p)) {
    line += buf;
    if (!line.empty() && line.back() == '\n') {
      line.pop_back();
      out.push_back(line);
      line.clear();
    }
  }
  const int st = ::pclose(p);
  if (status) *status = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return out;
}

// The SPINDLE demo plan over CANopen with the bus captured, then an
// over-current on node 2 and its re-arm (EMCY and error-reset EMCY), on a
// simulated clock. Returns the frames written.
std::uint64_t capture_demo(const co::CaptureOptions& capture, std::string& why) {
  auto params = sim::default_sim_params(DeviceModel::kSpindle);
  params.seed = params.patient.seed = 7;
  std::uint64_t written = 0;
  {
    CanRig r(DeviceModel::kSpindle, params, {}, false, capture);
    if (!r.ok) {
      why = r.message;
      return 0;
    }
    simulated_clock(r);
    const auto blocks = run_demo(r, DeviceModel::kSpindle, why);
    if (blocks.size() != 3) return 0;
    r.drive(1).inject(co::SimFault::over_current);
    r.run(0.3);
    r.command(CommandKind::kRearm);
    r.run(0.3);
    rehab::can::CanCapture* cap = r.bus().capture();
    if (cap == nullptr) {
      why = "no capture";
      return 0;
    }
    if (cap->dropped() != 0) why = "dropped " + std::to_string(cap->dropped()) + " frames";
    r.sys->shutdown();
    if (auto c = cap->close(); !c) why = c.error().message;
    written = cap->written();
    EXPECT_EQ(written, cap->recorded());
  }
  return written;
}

}  // namespace

// The capture of a full demo exercise, decoded by tshark's CANopen dissector
// (Debian 12's tshark 4.0 enables it for SocketCAN frames with
// "-d can.subdissector,canopen"): every service is recognised, nothing is malformed.
TEST(CanopenCapture, DemoExercisePcapDecodesAsCanopenInTshark) {
  if (!have_tool("tshark")) GTEST_SKIP() << "tshark is not installed (deploy/install-deps installs it)";
  const std::string pcap = temp_path("demo.pcap");
  std::string why;
  const std::uint64_t written = capture_demo({pcap, rehab::can::CaptureFormat::pcap}, why);
  ASSERT_GT(written, 10000u) << why;
  EXPECT_TRUE(why.empty()) << why;
  int st = -1;
  const std::string tshark = "tshark -n -r '" + pcap + "' -d can.subdissector,canopen 2>/dev/null";
  const auto info = run_lines(tshark + " -T fields -e _ws.col.Protocol -e _ws.col.Info", &st);
  ASSERT_EQ(st, 0);
  EXPECT_EQ(info.size(), written) << "tshark read a different number of frames";
  std::size_t nmt = 0, sync = 0, sdo = 0, pdo = 0, heartbeat = 0, bootup = 0, emcy = 0, other = 0;
  for (const auto& l : info) {
    if (l.rfind("CANopen\t", 0) != 0) ++other;
    else if (l.find("\tNMT Error Control") != std::string::npos) {
      (l.find("Boot-up") != std::string::npos ? bootup : heartbeat)++;
    } else if (l.find("\tNMT") != std::string::npos) ++nmt;
    else if (l.find("\tSYNC") != std::string::npos) ++sync;
    else if (l.find("SDO") != std::string::npos) ++sdo;
    else if (l.find("PDO") != std::string::npos) ++pdo;
    else if (l.find("\tEMCY") != std::string::npos) ++emcy;
    else ++other;
  }
  std::printf("  [ measured ] %llu frames: NMT %zu, SYNC %zu, SDO %zu, PDO %zu, heartbeat %zu, boot-up %zu, EMCY %zu, "
              "other %zu\n",
              static_cast<unsigned long long>(written), nmt, sync, sdo, pdo, heartbeat, bootup, emcy, other);
  EXPECT_GT(nmt, 0u);
  EXPECT_GT(sync, 1000u);
  EXPECT_GT(sdo, 100u);
  EXPECT_GT(pdo, 3000u);
  EXPECT_GT(heartbeat, 100u);
  EXPECT_GE(bootup, 3u);
  EXPECT_GE(emcy, 2u);  // the over-current and its error reset
  EXPECT_EQ(other, 0u) << "frames tshark did not take for CANopen";
  const auto bad = run_lines(tshark + " -Y '_ws.malformed || _ws.expert.severity >= error'", &st);
  EXPECT_EQ(st, 0);
  EXPECT_TRUE(bad.empty()) << bad.size() << " malformed frames, first: " << bad.front();
  // Time stamps in order (the writer reorders frames the master read late).
  const auto times = run_lines(tshark + " -T fields -e frame.time_epoch");
  double prev = 0;
  std::size_t backwards = 0;
  for (const auto& t : times) {
    const double v = std::atof(t.c_str());
    backwards += v < prev;
    prev = v;
  }
  EXPECT_EQ(backwards, 0u);
  std::filesystem::remove(pcap);
}

// The candump log of the same exercise: every line parses with can-utils
// (log2long needs no CAN socket), and canplayer accepts it in a dry run
// (it prints instead of sending with "stdout=<interface>", but it opens a CAN socket first).
TEST(CanopenCapture, DemoExerciseCandumpLogIsReadByCanUtils) {
  if (!have_tool("log2long") || !have_tool("canplayer")) {
    GTEST_SKIP() << "can-utils is not installed (deploy/install-deps installs it)";
  }
  const std::string log = temp_path("demo.log");
  std::string why;
  const std::uint64_t written = capture_demo({log, rehab::can::CaptureFormat::candump}, why);
  ASSERT_GT(written, 10000u) << why;
  int st = -1;
  const auto lines = run_lines("log2long < '" + log + "'", &st);
  EXPECT_EQ(st, 0) << "log2long refused the log";
  EXPECT_EQ(lines.size(), written);
  ASSERT_FALSE(lines.empty());
  EXPECT_NE(lines.front().find("virtual"), std::string::npos) << lines.front();
  const int fd = ::socket(AF_CAN, SOCK_RAW, CAN_RAW);
  if (fd < 0) {
    const std::string e = std::strerror(errno);
    std::filesystem::remove(log);
    GTEST_SKIP() << "canplayer dry run skipped: this kernel has no SocketCAN (socket(AF_CAN): " << e
                 << "); log2long read all " << written << " lines";
  }
  ::close(fd);
  const auto played = run_lines("canplayer -I '" + log + "' -t stdout=virtual", &st);
  EXPECT_EQ(st, 0) << "canplayer refused the log";
  EXPECT_EQ(played.size(), written);
  std::filesystem::remove(log);
}

// The control cycle over CANopen allocates nothing, also with the bus
// captured: frames go through the SPSC queue to the capture's writer thread,
// which allocates nothing per frame either (the counter is process-wide).
TEST(CanopenCapture, CycleWithCaptureAllocatesNothing) {
  const std::string pcap = temp_path("alloc.pcap");
  CanRig r(DeviceModel::kUlrr, std::nullopt, {}, false, {pcap, rehab::can::CaptureFormat::pcap});
  ASSERT_TRUE(r.ok) << r.message;
  simulated_clock(r);
  ASSERT_TRUE(r.start_passive()) << r.message;
  r.run(1.0);  // warm-up: queues, stdio buffer, the writer's heap
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  const std::uint64_t written0 = r.bus().capture()->written();
  FaultRecord f;
  SessionRecord s;
  CommandAck a;
  StateSample x;
  const Plan* p;
  const std::uint64_t before = rehab::testing::allocations();
  for (int k = 0; k < 3000; ++k) {
    r.t_ns += kPeriodNs;
    CycleInfo ci;
    ci.cycle = r.cycle++;
    ci.period_ns = kPeriodNs;
    ci.scheduled_ns = ci.woke_ns = r.t_ns;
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
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // the writer catches up (its reorder window)
  const std::uint64_t allocs = rehab::testing::allocations() - before;
  EXPECT_EQ(allocs, 0u);
  EXPECT_TRUE(r.ctl->in_session());
  EXPECT_GT(r.bus().capture()->written(), written0 + 3000u * 7u) << "the capture wrote the cycles' frames meanwhile";
  EXPECT_EQ(r.bus().capture()->dropped(), 0u);
  r.sys->shutdown();
  std::filesystem::remove(pcap);
}
