// Calibration hook: offsets applied as theta = theta_encoder + delta without a
// torque step, accepted versions persisted, rollback to the previous one.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <string>

#include "device/service/device_service.hpp"
#include "tests/device/control/rig.hpp"

using namespace rehab;
using rehab::testing::Rig;
using rehab::hardware::Axes;

TEST(Calibration, StorePersistsAcceptAndRollback) {
  const auto dir = std::filesystem::temp_directory_path() / ("rehab-cal-" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const std::string path = (dir / "calibration-dev.txt").string();
  {
    device::CalibrationStore s(path);
    ASSERT_TRUE(s.load());
    EXPECT_EQ(s.current().version, 0u);
    ASSERT_TRUE(s.push({1, {0.01, -0.02, 0.03}}));
    ASSERT_TRUE(s.push({2, {0.011, -0.021, 0.031}}));
  }
  {
    device::CalibrationStore s(path);
    ASSERT_TRUE(s.load());
    EXPECT_EQ(s.current().version, 2u);
    EXPECT_DOUBLE_EQ(s.current().offsets[2], 0.031);
    // previous() says what a rollback would apply and changes nothing: the
    // device asks it before the controller has accepted the change.
    auto prev = s.previous();
    ASSERT_TRUE(prev);
    EXPECT_EQ(prev->version, 1u);
    device::CalibrationStore again(path);
    ASSERT_TRUE(again.load());
    EXPECT_EQ(again.current().version, 2u) << "previous() must not touch the file";
    auto back = s.rollback();
    ASSERT_TRUE(back);
    EXPECT_EQ(back->version, 1u);
    EXPECT_DOUBLE_EQ(back->offsets[1], -0.02);
  }
  {
    device::CalibrationStore s(path);
    ASSERT_TRUE(s.load());
    EXPECT_EQ(s.current().version, 1u);
  }
  std::filesystem::remove_all(dir);
}

TEST(Calibration, ControllerAppliesOffsetsWithoutATorqueStepAndRollsBack) {
  auto p = sim::default_sim_params(hardware::DeviceModel::kSpindle);
  p.patient.behaviour = sim::PatientBehaviour::kAbsent;
  Rig r(hardware::DeviceModel::kSpindle, p);
  r.run(0.3);
  control::BlockSpec hold;
  hold.mode = control::Mode::kHold;
  r.set_mode(hold);
  r.run(0.5);
  const Axes th0 = r.ctl->theta();
  const Axes tau0 = r.ctl->effort_command();
  control::ControlRequest c;
  c.kind = control::ControlRequest::Kind::kCalibration;
  c.offsets = {0.02, -0.03, 0.01};
  c.calibration_version = 5;
  c.command_sequence = 99;
  ASSERT_TRUE(r.link.requests.try_push(c));
  r.step();
  ASSERT_NE(r.last_ack(), nullptr);
  EXPECT_TRUE(r.last_ack()->accepted);
  for (std::size_t i = 0; i < 3; ++i) {
    EXPECT_NEAR(r.ctl->theta()[i] - th0[i], c.offsets[i], 1e-3);      // theta = theta_encoder + delta
    EXPECT_NEAR(r.ctl->effort_command()[i], tau0[i], 0.02);           // no torque step
  }
  r.run(0.5);
  EXPECT_TRUE(r.faults.empty());
  EXPECT_LT(r.max_true_speed(), 0.01);  // the robot did not move
  // Rollback to no calibration.
  c.offsets = {};
  c.calibration_version = 0;
  c.command_sequence = 100;
  ASSERT_TRUE(r.link.requests.try_push(c));
  r.step();
  for (std::size_t i = 0; i < 3; ++i) EXPECT_NEAR(r.ctl->theta()[i], th0[i], 1e-3);
  // Refused while an exercise runs.
  control::BlockSpec rom;
  rom.mode = control::Mode::kRomAssessment;
  r.set_mode(rom);
  r.run(0.1);
  c.command_sequence = 101;
  c.offsets = {0.01, 0.0, 0.0};
  ASSERT_TRUE(r.link.requests.try_push(c));
  r.step();
  EXPECT_FALSE(r.last_ack()->accepted);
  EXPECT_EQ(r.last_ack()->reason, control::CommandAck::Reason::kBusy);
}

// A restarted device applies its persisted calibration before the first
// reading, and holds still when a block arrives at once (the clinic
// re-delivers the prescription at start-up).
TEST(Calibration, StartupCalibrationIsInForceFromTheFirstCycle) {
  auto p = sim::default_sim_params(hardware::DeviceModel::kSpindle);
  p.patient.behaviour = sim::PatientBehaviour::kAbsent;
  const Axes offsets{0.026, -0.035, 0.044};  // 1.5, -2, 2.5 deg
  Rig plain(hardware::DeviceModel::kSpindle, p);
  Rig cal(hardware::DeviceModel::kSpindle, p, {},
          [&](control::DeviceController& c) { c.set_startup_calibration(offsets, 3); });
  ASSERT_TRUE(plain.ok && cal.ok) << plain.message << cal.message;
  control::BlockSpec hold;
  hold.mode = control::Mode::kHold;
  cal.set_mode(hold);  // in the very first cycles
  plain.step();
  cal.step();
  for (std::size_t i = 0; i < 3; ++i) EXPECT_NEAR(cal.ctl->theta()[i] - plain.ctl->theta()[i], offsets[i], 1e-6);
  cal.run(1.0);
  EXPECT_TRUE(cal.faults.empty()) << "first fault: " << hardware::to_string(cal.faults.front().code);
  EXPECT_LT(cal.max_true_speed(), 0.01);  // the robot did not move
}

// The restarted device of the kill -9 test: persisted calibration, idle (no
// mode set), the default virtual patient, a few seconds. It used to trip
// joint_velocity_limit about 3.3 s after start.
TEST(Calibration, StartupCalibrationIdleStaysStillForSeconds) {
  const auto p = sim::default_sim_params(hardware::DeviceModel::kSpindle);
  const Axes offsets{0.025785987260875862, -0.03473425456876824, 0.043662607998314645};
  Rig cal(hardware::DeviceModel::kSpindle, p, {},
          [&](control::DeviceController& c) { c.set_startup_calibration(offsets, 1); });
  ASSERT_TRUE(cal.ok) << cal.message;
  cal.run(5.0);
  EXPECT_TRUE(cal.faults.empty()) << "first fault: " << hardware::to_string(cal.faults.front().code);
  EXPECT_LT(cal.max_true_speed(), 0.05);
}

// The device refuses a calibration that moves an offset by more than a
// bound, or whose fit is too uncertain, and names why (a wrong 39 deg
// offset, if accepted, trips three faults).
TEST(Calibration, RefusesLargeChangesAndUncertainFitsWithAReason) {
  using device::calibration_refusal;
  constexpr double kDeg = 3.14159265358979323846 / 180.0;
  const auto spindle = hardware::DeviceModel::kSpindle;
  const auto ulrr = hardware::DeviceModel::kUlrr;
  const device::CalibrationLimits lim;  // 10 deg, 10 mm, 0.5 deg, 2 mm
  const Axes sd{0.01 * kDeg, 0.01 * kDeg, 0.01 * kDeg};
  device::Calibration none;
  EXPECT_EQ(calibration_refusal(spindle, none, {1.5 * kDeg, -2 * kDeg, 2.5 * kDeg}, sd, lim), "");

  const std::string big = calibration_refusal(spindle, none, {1.5 * kDeg, -2 * kDeg, -36.7 * kDeg}, sd, lim);
  EXPECT_NE(big.find("offset 3 would change by 36.700 deg"), std::string::npos) << big;
  EXPECT_NE(big.find("10.000 deg"), std::string::npos) << big;

  // The bound is on the change from the applied calibration, not the value.
  device::Calibration applied{3, {8 * kDeg, 0.0, 0.0}};
  EXPECT_EQ(calibration_refusal(spindle, applied, {15 * kDeg, 0.0, 0.0}, sd, lim), "");
  EXPECT_NE(calibration_refusal(spindle, applied, {-3 * kDeg, 0.0, 0.0}, sd, lim).find("offset 1"), std::string::npos);

  Axes wide = sd;
  wide[1] = 0.8 * kDeg;
  const std::string unsure = calibration_refusal(spindle, none, {0.0, 0.0, 0.0}, wide, lim);
  EXPECT_NE(unsure.find("offset 2 has a standard deviation of 0.800 deg"), std::string::npos) << unsure;

  // ULRR: the lift is in mm.
  const std::string lift = calibration_refusal(ulrr, none, {0.0, 0.0, 0.015}, {0.0, 0.0, 0.0001}, lim);
  EXPECT_NE(lift.find("lift offset would change by 15.000 mm"), std::string::npos) << lift;
  EXPECT_EQ(calibration_refusal(ulrr, none, {2 * kDeg, -1 * kDeg, 0.004}, {1e-4, 1e-4, 1e-5}, lim), "");

  // Bounds of 0 are the explicit override; non-finite values never pass.
  device::CalibrationLimits off;
  off.max_change_rad = off.max_change_m = off.max_stddev_rad = off.max_stddev_m = 0.0;
  EXPECT_EQ(calibration_refusal(spindle, none, {0.0, 0.0, -36.7 * kDeg}, wide, off), "");
  EXPECT_NE(calibration_refusal(spindle, none, {0.0, std::nan(""), 0.0}, sd, off).find("not a finite"),
            std::string::npos);
}
