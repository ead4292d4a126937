// The "canopen" hardware backend on the virtual bus with simulated drives:
// lifecycle, position tracking, and each drive problem surfacing as the
// right typed HardwareFault. Runs in real time (1 ms cycles), ~2 s total;
// the bring-up on a simulated clock.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <thread>
#include <vector>

#include "device/canopen/canopen_backend.hpp"
#include "device/canopen/sim_bus.hpp"
#include "device/core/clock.hpp"

using namespace rehab::canopen;
namespace hw = rehab::hardware;

namespace {

struct Loop {
  hw::HardwareSystem& sys;
  std::int64_t t = rehab::mono_ns();
  // One control period in real time; returns the first fault of read or write.
  hw::HwResult cycle() {
    t += 1'000'000;
    const std::int64_t wait = t - rehab::mono_ns();
    if (wait > 0) std::this_thread::sleep_for(std::chrono::nanoseconds(wait));
    else t = rehab::mono_ns();
    auto r = sys.read(hw::TimePoint(t), hw::Duration(1'000'000));
    auto w = sys.write(hw::TimePoint(t), hw::Duration(1'000'000));
    return r ? w : r;
  }
  // Cycles until a fault is returned (max n); returns it and the cycles used.
  std::pair<hw::HardwareFault, int> until_fault(int n) {
    for (int k = 0; k < n; ++k) {
      auto r = cycle();
      if (!r) return {r.error(), k};
    }
    return {{}, n};
  }
};

std::unique_ptr<hw::HardwareSystem> make(hw::DeviceModel model, const std::string& iface = "virtual",
                                         bool torque_drives = false) {
  hw::Registry reg;
  BackendOptions opts;
  opts.interface = iface;
  opts.simulation = simulated_drives();
  opts.torque_drives = torque_drives;
  EXPECT_TRUE(register_backend(reg, opts));
  hw::HardwareConfig cfg;
  cfg.model = model;
  cfg.period = hw::Duration(1'000'000);
  auto sys = reg.create("canopen", cfg);
  EXPECT_TRUE(sys) << sys.error().message;
  return sys ? std::move(*sys) : nullptr;
}

// The simulated drives behind a system built on the virtual bus.
SimulatedBus& sim_of(hw::HardwareSystem& sys) { return *as_simulated(bus_of(sys)->simulation()); }

}  // namespace

// rehab-device --can-torque: every drive in CST, so the system takes torques (effort) only.
TEST(CanopenBackend, TorqueDrivesTakeEffortCommands) {
  auto sys = make(hw::DeviceModel::kSpindle, "virtual", true);
  ASSERT_TRUE(sys);
  auto c = sys->configure();
  ASSERT_TRUE(c) << c.error().message;
  EXPECT_TRUE(sys->actuators().supported_modes() & hw::mode_bit(hw::CommandMode::kEffort));
  EXPECT_FALSE(sys->actuators().supported_modes() & hw::mode_bit(hw::CommandMode::kPosition));
  for (const auto& a : bus_of(*sys)->axes()) EXPECT_EQ(a->config().mode, cia402::Mode::cyclic_sync_torque);
  EXPECT_EQ(sim_of(*sys).rack().drive(0).od().get<std::int8_t>(cia402::obj::modes_of_operation), 10);
}

TEST(CanopenBackend, UlrrLifecycleAndTracking) {
  auto sys = make(hw::DeviceModel::kUlrr);
  ASSERT_TRUE(sys);
  auto c = sys->configure();
  ASSERT_TRUE(c) << c.error().message;
  const auto& info = sys->info();
  EXPECT_EQ(info.backend, "canopen");
  EXPECT_EQ(info.joints[0].kind, hw::JointKind::kRevolute);
  EXPECT_EQ(info.joints[2].kind, hw::JointKind::kPrismatic);
  EXPECT_NEAR(info.joints[0].encoder_resolution_si, 2 * M_PI / 300000.0, 1e-15);
  EXPECT_NEAR(info.joints[2].limits.position_max_si, 0.305, 1e-12);
  EXPECT_NE(info.serial.find("node3:"), std::string::npos) << info.serial;
  EXPECT_TRUE(sys->actuators().supported_modes() & hw::mode_bit(hw::CommandMode::kPosition));
  EXPECT_FALSE(sys->actuators().supported_modes() & hw::mode_bit(hw::CommandMode::kEffort));

  auto a = sys->activate();
  ASSERT_TRUE(a) << a.error().message;
  CanopenBus* bus = bus_of(*sys);
  ASSERT_NE(bus, nullptr);
  for (auto& ax : bus->axes()) EXPECT_TRUE(ax->operation_enabled());

  Loop loop{*sys};
  ASSERT_TRUE(loop.cycle());
  const auto start = sys->joint_state().position_si;
  auto& cmd = sys->command();
  cmd.mode = hw::CommandMode::kPosition;
  // The drives start at the ULRR's home posture: move towards the middle of each range.
  const double d0 = start[0] > 1.5 ? -0.2 : 0.2, d1 = start[1] > 1.5 ? -0.1 : 0.1, d2 = start[2] > 0.15 ? -0.02 : 0.02;
  for (int k = 0; k < 700; ++k) {
    const double s = std::min(1.0, k / 300.0);  // the lift is slew-limited to 50 mm/s: 0.4 s
    cmd.position_si = {start[0] + d0 * s, start[1] + d1 * s, start[2] + d2 * s};
    auto r = loop.cycle();
    ASSERT_TRUE(r) << hw::to_string(r.error().code);
  }
  const auto& js = sys->joint_state();
  EXPECT_NEAR(js.position_si[0], start[0] + d0, 2e-3);
  EXPECT_NEAR(js.position_si[1], start[1] + d1, 2e-3);
  EXPECT_NEAR(js.position_si[2], start[2] + d2, 1e-4);
  EXPECT_GT(sys->joint_stamp_mono_ns(), 0);

  ASSERT_TRUE(sys->deactivate());
  for (auto& ax : bus->axes()) EXPECT_FALSE(ax->operation_enabled());
  // Inactive: write() keeps the drives torque-free whatever the command says.
  for (int k = 0; k < 10; ++k) ASSERT_TRUE(loop.cycle());
  for (auto& ax : bus->axes()) EXPECT_EQ(ax->state(), cia402::State::switch_on_disabled);
  sys->shutdown();
}

TEST(CanopenBackend, NodeLossIsHeartbeatFaultAndRecovers) {
  auto sys = make(hw::DeviceModel::kUlrr);
  ASSERT_TRUE(sys && sys->configure() && sys->activate());
  Loop loop{*sys};
  sys->command().mode = hw::CommandMode::kPosition;
  ASSERT_TRUE(loop.cycle());
  sys->command().position_si = sys->joint_state().position_si;
  for (int k = 0; k < 20; ++k) ASSERT_TRUE(loop.cycle());
  CanopenBus* bus = bus_of(*sys);
  as_simulated(bus->simulation())->rack().drive(1).inject(SimFault::node_loss);
  auto [f, k] = loop.until_fault(100);
  EXPECT_EQ(f.code, hw::FaultCode::kDriveHeartbeatLost);
  EXPECT_EQ(f.axis, 1u);
  EXPECT_LE(k, 15) << "missing process data is seen within ~10 cycles";
  ASSERT_TRUE(sys->error(f));
  // The other drives were quick-stopped (they hold, option 6).
  for (int n = 0; n < 10; ++n) (void)loop.cycle();
  EXPECT_EQ(bus->axes()[0]->state(), cia402::State::quick_stop_active);
  // Recover fails while the node is silent, works once it is back (it reboots: re-configured).
  EXPECT_FALSE(sys->recover());
  as_simulated(bus->simulation())->rack().drive(1).restore();
  for (int n = 0; n < 5; ++n) (void)loop.cycle();
  auto r = sys->recover();
  ASSERT_TRUE(r) << r.error().message;
  auto a = sys->activate();
  ASSERT_TRUE(a) << a.error().message;
  sys->command().position_si = sys->joint_state().position_si;
  for (int n = 0; n < 20; ++n) ASSERT_TRUE(loop.cycle());
}

TEST(CanopenBackend, OverCurrentIsEmcyFaultAndResets) {
  auto sys = make(hw::DeviceModel::kUlrr);
  ASSERT_TRUE(sys && sys->configure() && sys->activate());
  Loop loop{*sys};
  sys->command().mode = hw::CommandMode::kPosition;
  ASSERT_TRUE(loop.cycle());
  sys->command().position_si = sys->joint_state().position_si;
  sim_of(*sys).rack().drive(2).inject(SimFault::over_current);
  auto [f, k] = loop.until_fault(20);
  EXPECT_EQ(f.code, hw::FaultCode::kDriveEmcy);
  EXPECT_EQ(f.detail, 0x2310u);
  EXPECT_EQ(f.axis, 2u);
  EXPECT_LE(k, 3);
  // error() + recover() at once: the EMCY came before the statusword that
  // shows the fault, and the drive is still in its fault reaction.
  ASSERT_TRUE(sys->error(f));
  auto r = sys->recover();
  ASSERT_TRUE(r) << r.error().message;
  auto a = sys->activate();
  ASSERT_TRUE(a) << a.error().message;
  CanopenBus* bus = bus_of(*sys);
  EXPECT_EQ(bus->axes()[2]->last_reset(), ResetOutcome::cleared);
  for (auto& ax : bus->axes()) EXPECT_TRUE(ax->operation_enabled());
  sys->command().position_si = sys->joint_state().position_si;
  for (int n = 0; n < 10; ++n) ASSERT_TRUE(loop.cycle());
  for (auto& ax : bus->axes()) EXPECT_TRUE(ax->operation_enabled());
}

TEST(CanopenBackend, RecoverWhileTheFaultCausePersistsFailsClearly) {
  auto sys = make(hw::DeviceModel::kUlrr);
  ASSERT_TRUE(sys && sys->configure() && sys->activate());
  Loop loop{*sys};
  sys->command().mode = hw::CommandMode::kPosition;
  ASSERT_TRUE(loop.cycle());
  sys->command().position_si = sys->joint_state().position_si;
  SimDrive& lift = sim_of(*sys).rack().drive(2);
  lift.set_fault_cause_present(true);
  lift.inject(SimFault::over_current);
  auto [f, k] = loop.until_fault(20);
  EXPECT_EQ(f.code, hw::FaultCode::kDriveEmcy);
  ASSERT_TRUE(sys->error(f));
  auto r = sys->recover();
  ASSERT_FALSE(r);
  const std::string& m = r.error().message;
  EXPECT_NE(m.find("drive 'lift' (node 3)"), std::string::npos) << m;
  EXPECT_NE(m.find("0x2310"), std::string::npos) << m;
  EXPECT_NE(m.find("stayed in fault after the fault reset"), std::string::npos) << m;
  EXPECT_EQ(sys->lifecycle_state(), hw::LifecycleState::kError);
  EXPECT_FALSE(sys->activate());
  // The fault is still reported by read().
  auto c = loop.cycle();
  ASSERT_FALSE(c);
  EXPECT_EQ(c.error().axis, 2u);
  // Cause gone: recover and run again.
  lift.set_fault_cause_present(false);
  r = sys->recover();
  ASSERT_TRUE(r) << r.error().message;
  auto a = sys->activate();
  ASSERT_TRUE(a) << a.error().message;
  sys->command().position_si = sys->joint_state().position_si;
  for (int n = 0; n < 10; ++n) ASSERT_TRUE(loop.cycle());
}

TEST(CanopenBackend, BusOffIsTyped) {
  auto sys = make(hw::DeviceModel::kSpindle);
  ASSERT_TRUE(sys && sys->configure() && sys->activate());
  Loop loop{*sys};
  sys->command().mode = hw::CommandMode::kPosition;
  ASSERT_TRUE(loop.cycle());
  sys->command().position_si = sys->joint_state().position_si;
  sim_of(*sys).bus().set_bus_state(rehab::can::BusState::bus_off);
  auto [f, k] = loop.until_fault(5);
  EXPECT_EQ(f.code, hw::FaultCode::kCanBusOff);
  EXPECT_LE(k, 1);
  sim_of(*sys).bus().set_bus_state(rehab::can::BusState::error_active);
}

TEST(CanopenBackend, UnsupportedCommandModeIsAFault) {
  auto sys = make(hw::DeviceModel::kSpindle);
  ASSERT_TRUE(sys && sys->configure() && sys->activate());
  Loop loop{*sys};
  sys->command().mode = hw::CommandMode::kVelocity;
  auto [f, k] = loop.until_fault(3);
  EXPECT_EQ(f.code, hw::FaultCode::kHardwareFault);
  EXPECT_EQ(f.detail, static_cast<std::uint32_t>(hw::CommandMode::kVelocity));
  EXPECT_EQ(k, 0);
}

namespace {

// What a bus brought up and activated on a simulated clock ends in: its time
// since the clock's epoch, the master's counters and each drive's state.
struct SimulatedBringUp {
  std::int64_t configured_ns = 0, activated_ns = 0;
  MasterCounters master;
  std::vector<std::uint64_t> syncs;
  std::vector<double> positions;
  std::uint64_t heartbeats_in_200_cycles = 0;  // the master's, cycling on from the activation
  bool ok = false;
};

SimulatedBringUp bring_up_on_simulated_clock(int pause_ms) {
  SimulatedBringUp out;
  auto sys = make(hw::DeviceModel::kUlrr);
  if (!sys) return out;
  CanopenBus& bus = *bus_of(*sys);
  bus.set_simulated_clock(true);
  auto c = sys->configure();
  EXPECT_TRUE(c) << c.error().message;
  out.configured_ns = bus.clock_ns() - CanopenBus::kSimulatedEpochNs;
  // Real time passing between lifecycle calls (a busy machine) changes nothing on this clock.
  std::this_thread::sleep_for(std::chrono::milliseconds(pause_ms));
  auto a = sys->activate();
  EXPECT_TRUE(a) << a.error().message;
  out.activated_ns = bus.clock_ns() - CanopenBus::kSimulatedEpochNs;
  out.master = bus.master().counters();
  for (std::size_t i = 0; i < 3; ++i) {
    out.syncs.push_back(sim_of(*sys).rack().drive(i).syncs());
    out.positions.push_back(sim_of(*sys).rack().drive(i).position_counts());
  }
  // The cycles go on on the same time line as the set-up: the master's heartbeat (20 ms) keeps coming.
  std::int64_t t = bus.clock_ns();
  bool cycles_ok = true;
  for (int k = 0; k < 200; ++k) {
    t += 1'000'000;
    cycles_ok = sys->read(hw::TimePoint(t), hw::Duration(1'000'000)) && cycles_ok;
    cycles_ok = sys->write(hw::TimePoint(t), hw::Duration(1'000'000)) && cycles_ok;
  }
  EXPECT_TRUE(cycles_ok);
  out.heartbeats_in_200_cycles = bus.master().counters().heartbeats_sent - out.master.heartbeats_sent;
  out.ok = c && a;
  return out;
}

}  // namespace

// CanopenBus::set_simulated_clock before the bring-up: boot-up, SDO
// configuration, NMT and activation run on the simulated clock (the SDO
// transfers' wait steps advance it), so the same set-up takes the same
// simulated time and leaves the same bus, whatever real time does meanwhile,
// and the cycles after it continue the same time line.
TEST(CanopenBackend, BringUpOnASimulatedClockIsTheSameWhateverRealTimeDoes) {
  const SimulatedBringUp a = bring_up_on_simulated_clock(0);
  const SimulatedBringUp b = bring_up_on_simulated_clock(30);
  ASSERT_TRUE(a.ok && b.ok);
  EXPECT_GT(a.configured_ns, 0);
  EXPECT_LT(a.configured_ns, 1'000'000'000) << "simulated set-up time";
  EXPECT_EQ(a.configured_ns, b.configured_ns);
  EXPECT_EQ(a.activated_ns, b.activated_ns);
  EXPECT_EQ(a.master.syncs_sent, b.master.syncs_sent);
  EXPECT_EQ(a.master.heartbeats_sent, b.master.heartbeats_sent);
  EXPECT_EQ(a.master.pdos_sent, b.master.pdos_sent);
  EXPECT_EQ(a.master.pdos_received, b.master.pdos_received);
  EXPECT_EQ(a.syncs, b.syncs);
  EXPECT_EQ(a.positions, b.positions);
  EXPECT_EQ(a.heartbeats_in_200_cycles, 10u);
  EXPECT_EQ(b.heartbeats_in_200_cycles, 10u);
}

// On a simulated clock an SDO timeout is simulated time too: a drive whose
// SDO server stays silent fails the bring-up after the bus file's SDO
// timeout (100 ms) of that clock, naming the drive.
TEST(CanopenBackend, SdoTimeoutOnASimulatedClockIsSimulatedTime) {
  auto sys = make(hw::DeviceModel::kSpindle);
  ASSERT_TRUE(sys);
  CanopenBus& bus = *bus_of(*sys);
  bus.set_simulated_clock(true);
  sim_of(*sys).rack().drive(1).set_sdo_silent(true);
  auto c = sys->configure();
  ASSERT_FALSE(c);
  EXPECT_NE(c.error().message.find("drive 'theta2' (node 2)"), std::string::npos) << c.error().message;
  EXPECT_NE(c.error().message.find("0x05040000: SDO protocol timed out"), std::string::npos) << c.error().message;
  const std::int64_t t = bus.clock_ns() - CanopenBus::kSimulatedEpochNs;
  EXPECT_GE(t, 100'000'000);
  EXPECT_LT(t, 200'000'000);
}

TEST(CanopenBackend, ConfigurationErrors) {
  hw::Registry reg;
  ASSERT_TRUE(register_backend(reg));
  hw::HardwareConfig cfg;
  cfg.model = hw::DeviceModel::kUnknown;
  auto r = reg.create("canopen", cfg);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("spindle or ulrr"), std::string::npos);

  // The built-in ULRR file names can0: no CAN on this kernel (or no such interface).
  cfg.model = hw::DeviceModel::kUlrr;
  r = reg.create("canopen", cfg);
  if (!r) {
    EXPECT_TRUE(r.error().message.find("SocketCAN not available") != std::string::npos ||
                r.error().message.find("can0") != std::string::npos)
        << r.error().message;
  }
  // Period mismatch.
  auto file = hw::ConfigFile::parse("[canopen]\ninterface = \"virtual\"\n", "dev.toml");
  ASSERT_TRUE(file);
  cfg.config = file->get();
  cfg.period = hw::Duration(2'000'000);
  r = reg.create("canopen", cfg);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("differs from the control period"), std::string::npos) << r.error().message;
  // A bus file for the other robot.
  const char* env_src = std::getenv("REHAB_SOURCE_DIR");
  const char* src = env_src ? env_src : REHAB_TEST_SOURCE_DIR;
  auto f2 = hw::ConfigFile::parse(std::string("[canopen]\ninterface = \"virtual\"\nbus_config = \"") +
                                      (src ? src : ".") + "/deploy/canopen/spindle.toml\"\n",
                                  "dev.toml");
  ASSERT_TRUE(f2);
  cfg.config = f2->get();
  cfg.period = hw::Duration(1'000'000);
  r = reg.create("canopen", cfg);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("is for 'spindle'"), std::string::npos) << r.error().message;
  // A wrongly typed key in [canopen].
  auto f3 = hw::ConfigFile::parse("[canopen]\ninterface = 3\n", "dev.toml");
  ASSERT_TRUE(f3);
  cfg.config = f3->get();
  r = reg.create("canopen", cfg);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("interface"), std::string::npos) << r.error().message;
}
