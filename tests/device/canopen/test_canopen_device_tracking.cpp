// The demo plan (deploy/demo) over CANopen against the "sim" backend on the
// same plant, patient and seed: the passive blocks' MD / RMSD within 20 %,
// the rests inside the plan's ROM, both robots' whole plans on both drive kinds.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>

#include "tests/device/canopen/canopen_device_rig.hpp"

using namespace rehab;
using namespace rehab::control;
using namespace rehab::canopen_device_test;

namespace {

double to_display(DeviceModel m, std::size_t axis, double v) {
  return (m == DeviceModel::kSpindle || axis == 3) ? v * 180.0 / kPi : v * 1e3;  // deg or mm
}

void print_blocks(DeviceModel m, const char* what, const std::vector<DemoBlock>& sim_b,
                  const std::vector<DemoBlock>& can_b) {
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
    std::printf(" (%s)", unit);
    // The safety supervisor's peak task speed in the block, against the plan's speed limit.
    const SafetyLimits lim = demo_plan(m).limits;
    const double vmax = m == DeviceModel::kSpindle ? lim.max_angular_speed_rad_s : lim.max_linear_speed_m_s;
    std::printf(", peak speed sim %.3f canopen %.3f limit %.3f %s\n", b < sim_b.size() ? sim_b[b].peak_speed : 0.0,
                b < can_b.size() ? can_b[b].peak_speed : 0.0, vmax, m == DeviceModel::kSpindle ? "rad/s" : "m/s");
  }
  // The handle during each rest (the hold), against the plan's ROM.
  const SafetyLimits lim = demo_plan(m).limits;
  for (const auto* v : {&sim_b, &can_b}) {
    for (std::size_t b = 0; b < v->size(); ++b) {
      const DemoBlock& d = (*v)[b];
      if (!d.rested) continue;
      std::printf("  [ measured ] %s %s, rest after %-10s on %-7s", m == DeviceModel::kUlrr ? "ULRR" : "SPINDLE", what,
                  b < 3 ? names[b] : "?", v == &sim_b ? "sim" : "canopen");
      for (std::size_t i = 0; i < 3; ++i)
        std::printf(" [%.2f, %.2f]", to_display(m, i, d.rest_min[i]), to_display(m, i, d.rest_max[i]));
      std::printf(" ROM");
      for (std::size_t i = 0; i < 3; ++i)
        std::printf(" [%.0f, %.0f]", to_display(m, i, lim.rom[i].lower_si), to_display(m, i, lim.rom[i].upper_si));
      std::printf(" (%s)\n", unit);
    }
  }
}

// Every rest reached stayed inside the plan's ROM.
void expect_rests_inside_rom(DeviceModel m, const std::vector<DemoBlock>& blocks, const char* backend) {
  const SafetyLimits lim = demo_plan(m).limits;
  for (std::size_t b = 0; b < blocks.size(); ++b) {
    if (!blocks[b].rested) continue;
    for (std::size_t i = 0; i < 3; ++i) {
      if (!lim.rom[i].set()) continue;
      EXPECT_GE(blocks[b].rest_min[i], lim.rom[i].lower_si) << backend << ", rest after block " << b << ", axis " << i;
      EXPECT_LE(blocks[b].rest_max[i], lim.rom[i].upper_si) << backend << ", rest after block " << b << ", axis " << i;
    }
  }
}

// The demo plan on the "sim" backend and over CANopen, same plant, patient
// and seed (deploy/run-demo's 7), the CANopen robot on a simulated clock.
// The passive block's MD / RMSD must agree within 20 % on every task axis
// that moves; the interaction blocks are printed (the patient in the loop
// makes them sensitive to any difference: they vary by more than that
// from seed to seed on the sim backend alone). Every rest reached stays
// inside the plan's ROM on both backends. Returns whether the whole plan ran
// on CANopen without a fault. The CANopen robot runs on a simulated clock
// (CanopenBus::set_simulated_clock): the drives' enabling at START_SESSION
// takes the same simulated time on every machine.
bool compare_demo_tracking(DeviceModel m, bool torque_drives) {
  auto params = sim::default_sim_params(m);
  params.seed = params.patient.seed = 7;
  rehab::testing::Rig simr(m, params);
  EXPECT_TRUE(simr.ok) << simr.message;
  std::string why_sim, why_can;
  const auto sim_blocks = run_demo(simr, m, why_sim);
  CanRig canr(m, params, {}, torque_drives);
  EXPECT_TRUE(canr.ok) << canr.message;
  if (!canr.ok) return false;
  simulated_clock(canr);  // the simulated clock alone steps the drives and the robot
  const auto can_blocks = run_demo(canr, m, why_can);
  print_blocks(m, torque_drives ? "CST drives" : "IP/CSP drives", sim_blocks, can_blocks);
  EXPECT_EQ(sim_blocks.size(), 3u) << why_sim;
  EXPECT_GE(can_blocks.size(), 1u) << why_can;
  expect_rests_inside_rom(m, sim_blocks, "sim");
  expect_rests_inside_rom(m, can_blocks, "canopen");
  if (sim_blocks.empty() || can_blocks.empty()) return false;
  for (std::size_t i = 0; i < 3; ++i) {
    const double md = sim_blocks[0].md[i], rmsd = sim_blocks[0].rmsd[i];
    if (md < 1e-6) continue;  // an axis the passive reference does not move
    EXPECT_NEAR(can_blocks[0].md[i], md, 0.2 * md) << "passive MD, task axis " << i;
    EXPECT_NEAR(can_blocks[0].rmsd[i], rmsd, 0.2 * rmsd) << "passive RMSD, task axis " << i;
  }
  if (can_blocks.size() < 3) std::printf("  [ measured ] over CANopen the plan stopped: %s\n", why_can.c_str());
  return can_blocks.size() == 3;
}

}  // namespace

// The shipped bus files: IP (ULRR) and CSP (SPINDLE) drives, position
// commands: the drives close the position loop (CSP with the controller's
// velocity as the velocity offset 0x60B1). The interaction blocks' MD is
// printed only; both robots' whole plans run (the rests stop inside the ROM).
TEST(CanopenDevice, SpindleDemoPlanTracksLikeTheSimBackend) {
  EXPECT_TRUE(compare_demo_tracking(DeviceModel::kSpindle, false)) << "the SPINDLE's demo plan did not run whole over CSP drives";
}
TEST(CanopenDevice, UlrrDemoPlanTracksLikeTheSimBackend) {
  EXPECT_TRUE(compare_demo_tracking(DeviceModel::kUlrr, false)) << "the ULRR's demo plan did not run whole over IP drives";
}
// Torque drives (CST): the controller's torques go through.
TEST(CanopenDevice, SpindleDemoPlanOnTorqueDrivesTracksLikeTheSimBackend) {
  EXPECT_TRUE(compare_demo_tracking(DeviceModel::kSpindle, true)) << "the SPINDLE's demo plan did not run whole over CST drives";
}
TEST(CanopenDevice, UlrrDemoPlanOnTorqueDrivesTracksLikeTheSimBackend) {
  EXPECT_TRUE(compare_demo_tracking(DeviceModel::kUlrr, true)) << "the ULRR's demo plan did not run whole over CST drives";
}
