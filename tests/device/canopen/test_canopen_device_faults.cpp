// Faults over CANopen with the controller on the drives that move the
// simulated robot: a drive fault, a lost drive and a node reboot mid-exercise
// (protective stop, REARM), the drive-related safety faults of test_safety,
// error-passive and bus-off.
#include <gtest/gtest.h>

#include "tests/device/canopen/canopen_device_rig.hpp"

using namespace rehab;
using namespace rehab::control;
using namespace rehab::canopen_device_test;

// The test: a drive fault mid-exercise brings the device to a protective stop.
TEST(CanopenDevice, DriveFaultMidExerciseIsProtectiveStopThenRearm) {
  CanRig r(DeviceModel::kUlrr);
  ASSERT_TRUE(r.ok) << r.message;
  r.run(0.1);
  ASSERT_TRUE(r.start_passive()) << r.message;
  r.run(1.5);
  ASSERT_TRUE(r.faults.empty());
  ASSERT_EQ(r.ctl->mode(), Mode::kPassiveTrajectory);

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
  EXPECT_EQ(r.ctl->mode(), Mode::kPassiveTrajectory);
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
  EXPECT_EQ(r.ctl->mode(), Mode::kPassiveTrajectory);
  EXPECT_EQ(r.ctl->safety_status(), SafetyStatus::kOk);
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
  CanRig r(on_simulated_clock, DeviceModel::kSpindle, p, [](ControlConfig& c) {
    for (auto& j : c.safety.joints) j.max_effort_si = 1.0;
  });
  ASSERT_TRUE(r.ok) << r.message;
  r.run(0.6);
  ASSERT_TRUE(r.start_passive()) << r.message;
  const int k = until_fault(r, FaultCode::kJointTorqueLimit, 8000);
  ASSERT_GE(k, 0) << "no torque fault";
  expect_blocked(r);
  r.run(0.5);
  expect_rearm(r);
}

TEST(CanopenDevice, JointVelocityLimitOnTorqueDrives) {
  CanRig r(on_simulated_clock, DeviceModel::kSpindle, with_patient(DeviceModel::kSpindle, sim::PatientBehaviour::kAbsent), {}, true);
  ASSERT_TRUE(r.ok) << r.message;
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
  CanRig r(on_simulated_clock, DeviceModel::kSpindle, with_patient(DeviceModel::kSpindle, sim::PatientBehaviour::kAbsent),
           [](ControlConfig& c) {
             for (auto& j : c.safety.joints) j.position_min_si = deg_to_rad(-15.0);
           },
           true);
  ASSERT_TRUE(r.ok) << r.message;
  set_patient(r, sim::PatientBehaviour::kForce, {0.0, 0.0, 0.3}, 0.4);
  r.run(0.3);
  BlockSpec b;
  b.mode = Mode::kRomAssessment;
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
// error-passive goes on and is reported as a link notice; bus-off is a
// protective stop; after the restart REARM resets the latches and the
// drives' master-heartbeat faults.
TEST(CanopenDevice, ErrorPassiveGoesOnBusOffStopsAndRearmsAfterTheRestart) {
  CanRig r(on_simulated_clock, DeviceModel::kUlrr);
  ASSERT_TRUE(r.ok) << r.message;
  r.run(0.1);
  ASSERT_TRUE(r.start_passive()) << r.message;
  r.run(0.5);
  auto& vbus = co::as_simulated(r.bus().simulation())->bus();
  const hw::LinkNotice before = r.sys->joint_sensors().link_notice();
  EXPECT_FALSE(before.present);
  vbus.set_bus_state(rehab::can::BusState::error_passive);
  r.run(0.3);
  EXPECT_TRUE(r.faults.empty()) << "error passive still communicates";
  EXPECT_EQ(r.ctl->mode(), Mode::kPassiveTrajectory);
  // ... and is reported as a notice (the device service publishes it as a FaultEvent, severity WARNING).
  const hw::LinkNotice passive = r.sys->joint_sensors().link_notice();
  EXPECT_GT(passive.sequence, before.sequence);
  EXPECT_TRUE(passive.present);
  EXPECT_NE(passive.text.find("interface virtual: CAN bus error-passive"), std::string::npos) << passive.text;
  vbus.set_bus_state(rehab::can::BusState::error_active);
  r.step();
  const hw::LinkNotice active = r.sys->joint_sensors().link_notice();
  EXPECT_GT(active.sequence, passive.sequence);
  EXPECT_FALSE(active.present);
  EXPECT_NE(active.text.find("error-active again"), std::string::npos) << active.text;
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
  EXPECT_EQ(r.ctl->mode(), Mode::kPassiveTrajectory);
  EXPECT_EQ(r.ctl->safety_status(), SafetyStatus::kOk);
}
