// The demo plan (deploy/demo) over CANopen against the "sim" backend on the
// same plant, patient and seed: the passive blocks' MD / RMSD within 20 %,
// the rests inside the plan's ROM, both robots' whole plans on both drive kinds;
// and the same run twice on the simulated clock is the same bit for bit.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <string>
#include <thread>
#include <vector>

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
// from its power-on (CanopenBus::set_simulated_clock before the bring-up):
// the same run, cycle for cycle, on every machine and under any load.
bool compare_demo_tracking(DeviceModel m, bool torque_drives) {
  auto params = sim::default_sim_params(m);
  params.seed = params.patient.seed = 7;
  rehab::testing::Rig simr(m, params);
  EXPECT_TRUE(simr.ok) << simr.message;
  std::string why_sim, why_can;
  const auto sim_blocks = run_demo(simr, m, why_sim);
  CanRig canr(on_simulated_clock, m, params, {}, torque_drives);
  EXPECT_TRUE(canr.ok) << canr.message;
  if (!canr.ok) return false;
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

namespace {

// One cycle of a CANopen demo run: what the control loop read (joint
// positions and velocities) and where the simulated robot really was.
struct TraceRow {
  Axes theta{}, theta_dot{}, motor{};
  std::int64_t clock_ns = 0;  // the bus's clock, from the first cycle of the plan
  bool operator==(const TraceRow&) const = default;
};

struct DemoRun {
  std::vector<DemoBlock> blocks;
  std::vector<TraceRow> trace;
  std::string why;
  std::uint64_t skipped = 0;
};

// The SPINDLE's demo plan over CST drives on a simulated clock; pause_ms: a
// pause in real time (the machine busy elsewhere) between the bus's bring-up
// and the drives' activation, while the keep-alive thread is running.
DemoRun spindle_torque_demo(int pause_ms) {
  auto params = sim::default_sim_params(DeviceModel::kSpindle);
  params.seed = params.patient.seed = 7;
  DemoRun run;
  CanRig r(on_simulated_clock, DeviceModel::kSpindle, params,
           [pause_ms](ControlConfig&) { std::this_thread::sleep_for(std::chrono::milliseconds(pause_ms)); }, true);
  EXPECT_TRUE(r.ok) << r.message;
  if (!r.ok) return run;
  std::int64_t t0 = -1;
  run.blocks = run_demo(r, DeviceModel::kSpindle, run.why, [&] {
    if (t0 < 0) t0 = r.bus().clock_ns();
    run.trace.push_back({r.ctl->theta(), r.ctl->theta_dot(), r.plant().motor_position(), r.bus().clock_ns() - t0});
  });
  run.skipped = r.bus().skipped_cycles();
  return run;
}

}  // namespace

// On a simulated clock the CANopen rig is exactly reproducible: the same
// plan gives the same cycles, bit for bit, whatever this machine's timing,
// here a 40 ms real-time pause after the bring-up in the second run. The
// interaction blocks are sensitive to the smallest difference (the world
// 68 us ahead at the start, or one F/T noise sample more, moves the
// admittance block's peak speed from 1.50 to 1.05 rad/s), so any state
// that real time leaks into shows here.
TEST(CanopenDevice, DemoPlanOnASimulatedClockIsTheSameOnEveryRun) {
  const DemoRun a = spindle_torque_demo(0);
  const DemoRun b = spindle_torque_demo(40);
  ASSERT_EQ(a.blocks.size(), 3u) << a.why;
  ASSERT_EQ(b.blocks.size(), 3u) << b.why;
  EXPECT_EQ(a.skipped, 0u);
  EXPECT_EQ(b.skipped, 0u);
  ASSERT_FALSE(a.trace.empty());
  std::printf("  [ measured ] SPINDLE CST drives, admittance block: MD %.6f %.6f %.6f deg, peak speed %.6f rad/s, %zu cycles\n",
              a.blocks[2].md[0] * 180.0 / kPi, a.blocks[2].md[1] * 180.0 / kPi, a.blocks[2].md[2] * 180.0 / kPi,
              a.blocks[2].peak_speed, a.trace.size());
  for (std::size_t k = 0; k < std::min(a.trace.size(), b.trace.size()); ++k) {
    if (a.trace[k] == b.trace[k]) continue;
    ADD_FAILURE() << "the runs differ from cycle " << k << " of the plan on (largest differences: joint positions read "
                  << distance(a.trace[k].theta, b.trace[k].theta) << " rad, velocities read "
                  << distance(a.trace[k].theta_dot, b.trace[k].theta_dot) << " rad/s, the motors "
                  << distance(a.trace[k].motor, b.trace[k].motor) << " rad; clock " << a.trace[k].clock_ns << " / "
                  << b.trace[k].clock_ns << " ns)";
    break;
  }
  EXPECT_EQ(a.trace.size(), b.trace.size());
  for (std::size_t i = 0; i < 3; ++i) {
    EXPECT_EQ(a.blocks[i].peak_speed, b.blocks[i].peak_speed) << "block " << i;
    for (std::size_t j = 0; j < 3; ++j) {
      EXPECT_EQ(a.blocks[i].md[j], b.blocks[i].md[j]) << "block " << i << ", MD axis " << j;
      EXPECT_EQ(a.blocks[i].rmsd[j], b.blocks[i].rmsd[j]) << "block " << i << ", RMSD axis " << j;
    }
  }
}
