// Each fault triggers within its bound, stops the motion, and holds until re-arm.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "device/core/units.hpp"
#include "tests/device/control/rig.hpp"

using namespace rehab;
using namespace rehab::control;
using rehab::testing::Rig;
using hardware::DeviceModel;
using hardware::FaultCode;

namespace {
sim::SimParams patient(DeviceModel m, sim::PatientBehaviour b = sim::PatientBehaviour::kPassive) {
  auto p = sim::default_sim_params(m);
  p.patient.behaviour = b;
  return p;
}

// Runs until the fault appears; returns the cycles it took (or -1).
int until_fault(Rig& r, FaultCode c, int max_cycles) {
  for (int k = 0; k < max_cycles; ++k) {
    r.step();
    if (r.has_fault(c)) return k;
  }
  return -1;
}

void expect_blocked_then_rearm(Rig& r, FaultCode c) {
  EXPECT_EQ(r.ctl->mode(), Mode::kProtectiveStop) << hardware::to_string(c);
  EXPECT_NE(r.ctl->safety_status(), SafetyStatus::kOk);
  // Motion commands are refused while stopped.
  BlockSpec b;
  b.mode = Mode::kRomAssessment;
  r.set_mode(b);
  r.step();
  ASSERT_NE(r.last_ack(), nullptr);
  EXPECT_FALSE(r.last_ack()->accepted);
  EXPECT_EQ(r.last_ack()->reason, CommandAck::Reason::kNotArmed);
  EXPECT_EQ(r.ctl->mode(), Mode::kProtectiveStop);
}

void rearm_ok(Rig& r) {
  r.command(CommandKind::kRearm);
  r.step();
  ASSERT_NE(r.last_ack(), nullptr);
  EXPECT_TRUE(r.last_ack()->accepted) << "blocked by " << hardware::to_string(r.last_ack()->blocking_fault);
  EXPECT_EQ(r.ctl->mode(), Mode::kHold);
  EXPECT_FALSE(r.ctl->supervisor().stopped());
  bool cleared = false;
  for (const auto& f : r.faults) cleared |= !f.active;
  EXPECT_TRUE(cleared);
}

// The passive screwdriver profile: the fastest SPINDLE reference.
const Plan* fast_passive(Rig& r, SafetyLimits lim = {}) {
  BlockSpec b;
  b.mode = Mode::kPassiveTrajectory;
  b.adl_task = AdlTask::kScrewdriver;
  b.repetitions = 3;
  const Plan* p = r.plan({b}, lim);
  EXPECT_NE(p, nullptr) << r.message;
  return p;
}
}  // namespace

TEST(Safety, ProtectiveStopReachesRestWithin50msOnSpindle) {
  Rig r(DeviceModel::kSpindle, patient(DeviceModel::kSpindle));
  ASSERT_TRUE(r.ok);
  r.run(0.3);
  r.prescribe(fast_passive(r));
  r.command(CommandKind::kStartSession);
  // Run to the profile's fastest point (x = pi in the second repetition).
  double vmax = 0.0;
  int k_peak = 0;
  for (int k = 0; k < 8000; ++k) {
    r.step();
    const double v = r.max_true_speed();
    if (k > 3000 && v > vmax) {
      vmax = v;
      k_peak = k;
    }
    if (k > 3000 && k - k_peak > 50 && vmax > 1.0) break;
  }
  ASSERT_GT(vmax, 1.0);
  // Back at speed: stop it there.
  while (r.max_true_speed() < 0.95 * vmax && r.cycle < 20000) r.step();
  const double v0 = r.max_true_speed();
  r.command(CommandKind::kProtectiveStop);
  const std::uint64_t c0 = r.cycle;
  int rest_cycle = -1;
  for (int k = 0; k < 500; ++k) {
    r.step();
    if (rest_cycle < 0 && r.max_true_speed() < 0.01) rest_cycle = k + 1;
  }
  ASSERT_GT(rest_cycle, 0);
  const double t_ms = static_cast<double>(rest_cycle);
  std::printf("[ measured ] SPINDLE protective stop from %.2f rad/s: %.0f ms to rest (true |theta_dot| < 0.01 rad/s); "
              "controller saw rest after %.1f ms\n",
              v0, t_ms, static_cast<double>(r.ctl->stop_rest_ns() - r.ctl->stop_started_ns()) * 1e-6);
  EXPECT_LT(t_ms, 50.0);
  EXPECT_LT(r.max_true_speed(), 0.01);
  EXPECT_TRUE(r.has_fault(FaultCode::kProtectiveStopCommanded));
  EXPECT_EQ(r.count_events(SessionEventKind::kPause), 1u);
  (void)c0;
  expect_blocked_then_rearm(r, FaultCode::kProtectiveStopCommanded);
  rearm_ok(r);
  // The paused session resumes only on RESUME.
  EXPECT_TRUE(r.ctl->paused());
  r.command(CommandKind::kResume);
  r.run(0.5);
  EXPECT_EQ(r.ctl->mode(), Mode::kPassiveTrajectory);
}

TEST(Safety, RangeOfMotionFromThePrescription) {
  auto p = patient(DeviceModel::kSpindle, sim::PatientBehaviour::kFollow);
  p.patient.intent = sim::PatientIntent::kAdl;
  p.patient.adl_task = static_cast<std::uint8_t>(AdlTask::kJar);  // phi to +-35 deg
  p.patient.grip_delay_s = 0.3;
  Rig r(DeviceModel::kSpindle, p);
  r.run(0.25);
  SafetyLimits lim;
  lim.rom[2] = AxisRange{deg_to_rad(-20.0), deg_to_rad(20.0)};
  BlockSpec b;
  b.mode = Mode::kRomAssessment;
  b.duration_s = 20.0;
  const Plan* pl = r.plan({b}, lim);
  ASSERT_NE(pl, nullptr) << r.message;
  r.prescribe(pl);
  r.command(CommandKind::kStartSession);
  ASSERT_GE(until_fault(r, FaultCode::kRangeOfMotion, 6000), 0);
  const auto& f = r.faults.back();
  EXPECT_EQ(f.axis, 2u);
  EXPECT_LE(std::abs(f.measured_si), deg_to_rad(20.0) + deg_to_rad(1.0));  // caught within 1 deg past the limit
  expect_blocked_then_rearm(r, FaultCode::kRangeOfMotion);
  // The device retreats into the range; then re-arm works.
  r.run(3.0);
  EXPECT_LT(std::abs(r.ctl->task_state().q[2]), deg_to_rad(20.0));
  rearm_ok(r);
}

TEST(Safety, JointPositionLimit) {
  auto p = patient(DeviceModel::kSpindle, sim::PatientBehaviour::kForce);
  p.patient.constant_force = {0.0, 0.0, 0.3};
  p.patient.grip_delay_s = 0.4;
  Rig r(DeviceModel::kSpindle, p, [](ControlConfig& c) {
    for (auto& j : c.safety.joints) j.position_min_si = deg_to_rad(-15.0);
  });
  r.run(0.3);
  BlockSpec b;
  b.mode = Mode::kRomAssessment;
  r.set_mode(b);
  ASSERT_GE(until_fault(r, FaultCode::kJointPositionLimit, 3000), 0);
  EXPECT_GE(r.faults.back().measured_si, deg_to_rad(-16.0));
  expect_blocked_then_rearm(r, FaultCode::kJointPositionLimit);
  r.plant().patient().set_params([&] {
    auto pp = r.plant().patient().params();
    pp.behaviour = sim::PatientBehaviour::kAbsent;
    return pp;
  }());
  r.run(2.0);
  rearm_ok(r);
}

TEST(Safety, JointVelocityLimit) {
  Rig r(DeviceModel::kSpindle, patient(DeviceModel::kSpindle, sim::PatientBehaviour::kAbsent));
  r.run(0.3);
  r.plant().set_external_force({0.0, 0.0, 1.0});  // a hard shove in idle
  const int k = until_fault(r, FaultCode::kJointVelocityLimit, 2000);
  ASSERT_GE(k, 0);
  EXPECT_LT(std::abs(r.faults.back().measured_si), 1.2 * r.cfg.safety.joints[0].max_velocity_si);
  r.plant().set_external_force({});
  r.run(0.3);
  EXPECT_LT(r.max_true_speed(), 0.01);
  expect_blocked_then_rearm(r, FaultCode::kJointVelocityLimit);
  rearm_ok(r);
}

TEST(Safety, JointTorqueLimitWhenThePatientBlocksTheMotion) {
  auto p = patient(DeviceModel::kSpindle, sim::PatientBehaviour::kResist);
  p.patient.max_effort = 3.0;
  Rig r(DeviceModel::kSpindle, p, [](ControlConfig& c) {
    for (auto& j : c.safety.joints) j.max_effort_si = 1.0;
  });
  r.run(0.6);
  r.prescribe(fast_passive(r));
  r.command(CommandKind::kStartSession);
  const int k = until_fault(r, FaultCode::kJointTorqueLimit, 8000);
  ASSERT_GE(k, 0);
  expect_blocked_then_rearm(r, FaultCode::kJointTorqueLimit);
  r.run(0.5);
  rearm_ok(r);
}

TEST(Safety, HandleForceLimitFromThePrescription) {
  auto p = patient(DeviceModel::kSpindle, sim::PatientBehaviour::kForce);
  p.patient.constant_force = {0.0, 0.8, 0.0};
  p.patient.grip_delay_s = 1.0;
  Rig r(DeviceModel::kSpindle, p);
  r.run(0.3);
  SafetyLimits lim;
  lim.max_torque_Nm = 0.5;
  BlockSpec b;
  b.mode = Mode::kHold;
  b.duration_s = 10.0;
  r.prescribe(r.plan({b}, lim));
  r.command(CommandKind::kStartSession);
  r.run(0.5);
  const int k = until_fault(r, FaultCode::kHandleForceLimit, 2000);
  ASSERT_GE(k, 0);
  EXPECT_LE(k, 300);  // 1.0 s grip - 0.8 s so far + 5 ms persistence
  EXPECT_NEAR(r.faults.back().limit_si, 0.5, 1e-12);
  expect_blocked_then_rearm(r, FaultCode::kHandleForceLimit);
  // Still pushing: re-arm refused.
  r.command(CommandKind::kRearm);
  r.step();
  EXPECT_FALSE(r.last_ack()->accepted);
  EXPECT_EQ(r.last_ack()->blocking_fault, FaultCode::kHandleForceLimit);
  r.plant().patient().set_params([&] {
    auto pp = r.plant().patient().params();
    pp.behaviour = sim::PatientBehaviour::kAbsent;
    return pp;
  }());
  r.run(0.2);
  rearm_ok(r);
}

TEST(Safety, SpeedLimitFromThePrescription) {
  auto p = patient(DeviceModel::kSpindle, sim::PatientBehaviour::kFollow);
  p.patient.intent = sim::PatientIntent::kAdl;
  p.patient.adl_task = static_cast<std::uint8_t>(AdlTask::kScrewdriver);
  p.patient.grip_delay_s = 0.3;
  Rig r(DeviceModel::kSpindle, p);
  r.run(0.25);
  SafetyLimits lim;
  lim.max_angular_speed_rad_s = 0.8;
  BlockSpec b;
  b.mode = Mode::kRomAssessment;
  b.duration_s = 10.0;
  r.prescribe(r.plan({b}, lim));
  r.command(CommandKind::kStartSession);
  ASSERT_GE(until_fault(r, FaultCode::kSpeedLimit, 5000), 0);
  EXPECT_LT(r.faults.back().measured_si, 1.2 * 0.8);  // caught within 2 ms of crossing
  expect_blocked_then_rearm(r, FaultCode::kSpeedLimit);
}

TEST(Safety, PrescriptionWhoseReferenceBreaksItsLimitsIsRejected) {
  Rig r(DeviceModel::kSpindle, patient(DeviceModel::kSpindle));
  SafetyLimits lim;
  lim.max_angular_speed_rad_s = 0.5;
  BlockSpec b;
  b.mode = Mode::kPassiveTrajectory;
  b.adl_task = AdlTask::kScrewdriver;
  b.repetitions = 1;
  EXPECT_EQ(r.plan({b}, lim), nullptr);
  EXPECT_NE(r.message.find("speed limit"), std::string::npos) << r.message;
  SafetyLimits rom;
  rom.rom[2] = AxisRange{-0.5, 0.5};
  EXPECT_EQ(r.plan({b}, rom), nullptr);
  EXPECT_NE(r.message.find("range of motion"), std::string::npos) << r.message;
  b.adl_task = AdlTask::kNone;
  EXPECT_EQ(r.plan({b}), nullptr);
  BlockSpec u;
  u.mode = Mode::kPassiveTrajectory;
  u.trajectory = TrajectoryKind::kSquare;
  u.repetitions = 1;
  EXPECT_EQ(r.plan({u}), nullptr);
  EXPECT_NE(r.message.find("do not apply to SPINDLE"), std::string::npos) << r.message;
}

TEST(Safety, SingularityMargin) {
  auto p = patient(DeviceModel::kSpindle, sim::PatientBehaviour::kFollow);
  p.patient.intent = sim::PatientIntent::kAdl;
  p.patient.adl_task = static_cast<std::uint8_t>(AdlTask::kPitcher);
  p.patient.grip_delay_s = 0.3;
  Rig r(DeviceModel::kSpindle, p, [](ControlConfig& c) { c.safety.singularity_margin = 0.9; });
  r.run(0.25);
  BlockSpec b;
  b.mode = Mode::kRomAssessment;
  r.set_mode(b);
  ASSERT_GE(until_fault(r, FaultCode::kSingularity, 8000), 0);
  EXPECT_GT(r.faults.back().measured_si, 1.0 / 0.9);  // kappa at the trip
  EXPECT_LT(r.faults.back().measured_si, 1.0 / 0.9 + 0.02);
  expect_blocked_then_rearm(r, FaultCode::kSingularity);
  r.plant().patient().set_params([&] {
    auto pp = r.plant().patient().params();
    pp.behaviour = sim::PatientBehaviour::kAbsent;
    return pp;
  }());
  r.run(3.0);  // retreats to where it was 0.3 s before
  rearm_ok(r);
}

TEST(Safety, EncoderModelInconsistency) {
  Rig r(DeviceModel::kSpindle, patient(DeviceModel::kSpindle));
  r.run(0.3);
  BlockSpec h;
  h.mode = Mode::kHold;
  r.set_mode(h);
  r.run(0.2);
  r.plant().inject_encoder_offset(0, 0.4);  // an encoder slips by 0.4 rad
  const int k = until_fault(r, FaultCode::kKinematicInconsistency, 10);
  ASSERT_GE(k, 0);
  EXPECT_LE(k, 1);
  expect_blocked_then_rearm(r, FaultCode::kKinematicInconsistency);
}

TEST(Safety, ClinicLinkLossStopsWithinTheDeadline) {
  Rig r(DeviceModel::kSpindle, patient(DeviceModel::kSpindle),
        [](ControlConfig& c) { c.safety.clinic_link = ClinicLinkPolicy::kMonitor; });
  r.link.last_heartbeat_ns.store(r.now_ns());
  r.run(0.3);
  r.prescribe(fast_passive(r));
  r.command(CommandKind::kStartSession);
  // Heartbeats every 200 ms for 2 s, then the link is cut.
  std::int64_t last = 0;
  for (int k = 0; k < 2000; ++k) {
    if (k % 200 == 0) r.link.last_heartbeat_ns.store(last = r.now_ns());
    r.step();
  }
  EXPECT_FALSE(r.has_fault(FaultCode::kClinicLinkLost));
  const int k = until_fault(r, FaultCode::kClinicLinkLost, 3000);
  ASSERT_GE(k, 0);
  const double after_deadline_ms = static_cast<double>(r.faults.back().stamp_mono_ns - last) * 1e-6 - 1000.0;
  std::printf("[ measured ] clinic link: protective stop %.1f ms after the 1 s deadline expired\n", after_deadline_ms);
  EXPECT_LT(after_deadline_ms, 2.0);
  expect_blocked_then_rearm(r, FaultCode::kClinicLinkLost);
  r.command(CommandKind::kRearm);
  r.step();
  EXPECT_FALSE(r.last_ack()->accepted);  // the link is still down
  r.link.last_heartbeat_ns.store(r.now_ns());
  rearm_ok(r);
}

TEST(Safety, CommandStreamDeadline) {
  Rig r(DeviceModel::kSpindle, patient(DeviceModel::kSpindle),
        [](ControlConfig& c) { c.safety.command_deadline_s = 0.5; });
  r.run(0.3);
  r.prescribe(fast_passive(r));
  r.command(CommandKind::kStartSession);
  const std::int64_t t0 = r.now_ns();
  const int k = until_fault(r, FaultCode::kCommandDeadlineMissed, 2000);
  ASSERT_GE(k, 0);
  EXPECT_NEAR(static_cast<double>(r.faults.back().stamp_mono_ns - t0) * 1e-9, 0.5, 0.003);
  expect_blocked_then_rearm(r, FaultCode::kCommandDeadlineMissed);
}

TEST(Safety, OverrunStreak) {
  Rig r(DeviceModel::kSpindle, patient(DeviceModel::kSpindle));
  r.run(0.3);
  r.overrun_streak = 9;
  r.run(0.05);
  EXPECT_FALSE(r.has_fault(FaultCode::kLoopOverrunStreak));
  r.overrun_streak = 10;
  r.step();
  EXPECT_TRUE(r.has_fault(FaultCode::kLoopOverrunStreak));
  EXPECT_EQ(r.ctl->mode(), Mode::kProtectiveStop);
  r.command(CommandKind::kRearm);
  r.step();
  EXPECT_FALSE(r.last_ack()->accepted);
  r.overrun_streak = 0;
  rearm_ok(r);
}

TEST(Safety, EmergencyStopAbortsAndGoesTorqueFree) {
  Rig r(DeviceModel::kSpindle, patient(DeviceModel::kSpindle));
  r.run(0.3);
  r.prescribe(fast_passive(r));
  r.command(CommandKind::kStartSession);
  r.run(2.0);
  r.command(CommandKind::kEmergencyStop);
  r.run(0.2);
  EXPECT_EQ(r.ctl->safety_status(), SafetyStatus::kEmergencyStop);
  EXPECT_LT(r.max_true_speed(), 0.01);
  for (double t : r.ctl->effort_command()) EXPECT_EQ(t, 0.0);
  EXPECT_EQ(r.count_events(SessionEventKind::kAbort), 1u);
  EXPECT_FALSE(r.ctl->in_session());
  expect_blocked_then_rearm(r, FaultCode::kEmergencyStop);
  rearm_ok(r);
}

TEST(Safety, ShutdownEndsEvenInALatchedStop) {
  // SIGTERM during a protective or emergency stop: the stop re-latches every
  // cycle, so the loop must still end by the shutdown deadline.
  Rig r(DeviceModel::kSpindle, patient(DeviceModel::kSpindle));
  r.run(0.3);
  r.prescribe(fast_passive(r));
  r.command(CommandKind::kStartSession);
  r.run(1.0);
  r.command(CommandKind::kEmergencyStop);
  r.run(0.2);
  ASSERT_EQ(r.ctl->safety_status(), SafetyStatus::kEmergencyStop);
  r.link.shutdown_requested.store(true);
  int cycles = 0;
  while (r.step() && cycles < 10000) ++cycles;
  EXPECT_GT(cycles, 0);
  EXPECT_LT(cycles, 4000) << "the loop did not end within 4 s of the shutdown request";
  for (double t : r.ctl->effort_command()) EXPECT_NEAR(t, 0.0, 1e-9);
}

TEST(Safety, SensorFaultFromTheHardware) {
  Rig r(DeviceModel::kUlrr, patient(DeviceModel::kUlrr));
  r.run(0.3);
  r.plant().set_ft_failed(true);
  ASSERT_GE(until_fault(r, FaultCode::kSensorFault, 3), 0);
  EXPECT_EQ(r.ctl->safety_status(), SafetyStatus::kFault);
  r.command(CommandKind::kRearm);
  r.step();
  EXPECT_FALSE(r.last_ack()->accepted);
  r.plant().set_ft_failed(false);
  r.step();
  rearm_ok(r);
}
