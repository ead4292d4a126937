// The device controller on the "canopen" backend, the drives moving the
// simulated robot (canopen_device_rig.hpp): start-up at the robot's posture,
// implausible start positions, exercises that move the robots through
// CANopen, torque drives holding when the loop stops, the keep-alive.
// Drive faults: test_canopen_device_faults.cpp; tracking against the sim
// backend: test_canopen_device_tracking.cpp; the bus capture:
// test_canopen_device_capture.cpp. Real time, ~10 s in total.
#include <gtest/gtest.h>

#include "tests/device/canopen/canopen_device_rig.hpp"

using namespace rehab;
using namespace rehab::control;
using namespace rehab::canopen_device_test;

namespace {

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
