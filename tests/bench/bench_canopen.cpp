// CANopen stack cost against the 1 ms control period, on the virtual bus:
//  - BM_MasterCycle: one master cycle (read + 3 CiA 402 axes + write) with
//    three simulated drives in operation enabled (interpolated position);
//    only the master side is timed (manual time);
//  - BM_FullCycle: the same plus the three simulated drives processing the
//    SYNC and RPDOs and answering with TPDOs (all in this thread);
//  - BM_SyncToTpdoLatency: master sends RPDOs + SYNC, the drives run in
//    their own thread blocked on their channel; time until the master has
//    received TPDO1 of all three drives.
//  - BM_CoupledCycle: the "canopen" backend as rehab-device --can-if virtual
//    runs it for the ULRR: hardware read (master read, 3 axes, the F/T
//    sensor) + write (3 axes, RPDOs, SYNC) with the 3 drives moving the
//    simulated robot (PlantBus: plant and patient at 4 kHz); the
//    simulation's share is timed apart (sim_us), so master_us is the
//    master side alone (SYNC, PDO exchange, 3 axes, F/T read) and total_us
//    master + simulation (PlantBus step); arg 1: with the bus captured to a
//    pcap file;
//  - BM_SimBackendCycle: the "sim" backend's hardware read + write for the
//    same robot and the same commands, in the same run, for comparison.
// Each reports pct_of_1ms_budget (mean cost / 1 ms) and, for the latency
// and the cycles, p50/p99/max in microseconds.
//
//   build/bench/bench_canopen --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <utility>
#include <cmath>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "device/canopen/canopen_backend.hpp"
#include "device/canopen/cia402_axis.hpp"
#include "device/canopen/embedded_configs.hpp"
#include "device/canopen/plant_bus.hpp"
#include "device/control/task_space.hpp"
#include "device/hardware/system.hpp"
#include "device/canopen/master.hpp"
#include "device/canopen/sim_drive.hpp"
#include "device/canopen/virtual_can.hpp"
#include "device/core/clock.hpp"
#include "device/sim/sim_backend.hpp"

using namespace rehab::canopen;

namespace {

DriveConfig drive(NodeId n) {
  DriveConfig c;
  c.joint = "j" + std::to_string(n);
  c.node = n;
  c.mode = cia402::Mode::interpolated_position;
  c.counts_per_rev = 10000;
  c.gear_ratio = 30;
  c.rated_torque_Nm = 1.27;
  c.position_min = -3;
  c.position_max = 3;
  c.max_velocity = 2;
  c.max_effort = 30;
  c.tpdo2_every_n_sync = 4;
  return c;
}

struct Rig {
  rehab::can::VirtualCanBus bus{4096};
  std::unique_ptr<rehab::can::VirtualCanChannel> ch = bus.open("master");
  Master master{*ch};
  SimDriveRack rack{bus};
  std::vector<std::unique_ptr<Cia402Axis>> axes;
  std::int64_t now = 0;
  bool ok = true;

  Rig() {
    for (NodeId n = 1; n <= 3; ++n) {
      rack.add(SimDriveParams{.node = n});
      axes.push_back(std::make_unique<Cia402Axis>(master, drive(n)));
    }
    master.set_idle_hook([this] { rack.step(rehab::mono_ns()); });
    for (auto& a : axes) ok = ok && a->add_to_master().has_value();
    rack.power_on_all(rehab::mono_ns());
    for (auto& a : axes) {
      ok = ok && master.wait_for_boot(a->config().node, std::chrono::milliseconds(500)).has_value();
      ok = ok && a->configure().has_value();
    }
    ok = ok && !master.send_nmt(NmtCommand::start, 0);
    master.set_idle_hook({});
    now = rehab::mono_ns();
    for (auto& a : axes) a->enable();
    for (int i = 0; i < 50; ++i) full_cycle(0.0);
    for (auto& a : axes) ok = ok && a->operation_enabled();
  }
  void master_cycle(double target) {
    master.read(now);
    for (auto& a : axes) a->read(now);
    for (auto& a : axes) a->set_position_target(target);
    for (auto& a : axes) a->write(now);
    master.write(now);
  }
  void full_cycle(double target) {
    master_cycle(target);
    rack.step(now);
    now += 1'000'000;
  }
};

double target_at(std::int64_t k) { return 0.2 * std::sin(2.0 * 3.141592653589793 * 0.5 * static_cast<double>(k) * 1e-3); }

void BM_MasterCycle(benchmark::State& state) {
  Rig rig;
  if (!rig.ok) {
    state.SkipWithError("stack did not reach operation enabled");
    return;
  }
  std::int64_t k = 0;
  double total_ns = 0;
  for (auto _ : state) {
    const std::int64_t t0 = rehab::mono_ns();
    rig.master_cycle(target_at(k++));
    const std::int64_t t1 = rehab::mono_ns();
    state.SetIterationTime(static_cast<double>(t1 - t0) * 1e-9);
    total_ns += static_cast<double>(t1 - t0);
    rig.rack.step(rig.now);  // not timed: the drives' share
    rig.now += 1'000'000;
  }
  const double mean = total_ns / static_cast<double>(state.iterations());
  state.counters["pct_of_1ms_budget"] = mean / 1e6 * 100.0;
  state.counters["frames_per_cycle"] =
      static_cast<double>(rig.ch->counters().tx_frames + rig.ch->counters().rx_frames) / static_cast<double>(k + 50);
}
BENCHMARK(BM_MasterCycle)->UseManualTime()->Unit(benchmark::kMicrosecond)->Iterations(20000);

void BM_FullCycle(benchmark::State& state) {
  Rig rig;
  if (!rig.ok) {
    state.SkipWithError("stack did not reach operation enabled");
    return;
  }
  std::int64_t k = 0;
  const std::int64_t t0 = rehab::mono_ns();
  for (auto _ : state) rig.full_cycle(target_at(k++));
  const double mean = static_cast<double>(rehab::mono_ns() - t0) / static_cast<double>(state.iterations());
  state.counters["pct_of_1ms_budget"] = mean / 1e6 * 100.0;
  bool fault = false;
  for (auto& a : rig.axes) fault = fault || static_cast<bool>(a->fault());
  if (fault) state.SkipWithError("an axis faulted during the run");
}
BENCHMARK(BM_FullCycle)->Unit(benchmark::kMicrosecond)->Iterations(20000);

void BM_SyncToTpdoLatency(benchmark::State& state) {
  Rig rig;
  if (!rig.ok) {
    state.SkipWithError("stack did not reach operation enabled");
    return;
  }
  // Drives in their own thread, woken by the SYNC on drive 0's channel.
  std::atomic<bool> run{true};
  std::thread sim([&] {
    while (run.load(std::memory_order_relaxed)) {
      rig.rack.drive(0).process(rehab::mono_ns(), std::chrono::microseconds(200));
      rig.rack.drive(1).process(rehab::mono_ns());
      rig.rack.drive(2).process(rehab::mono_ns());
    }
  });
  std::vector<double> us;
  us.reserve(static_cast<std::size_t>(state.max_iterations));
  std::int64_t k = 0;
  int late = 0;  // beyond 50 ms: the simulator thread was starved
  for (auto _ : state) {
    std::uint64_t before[3];
    for (NodeId n = 1; n <= 3; ++n) before[n - 1] = rig.master.tpdo_count(n, 1);
    rig.now = rehab::mono_ns();
    rig.master.read(rig.now);
    for (auto& a : rig.axes) a->read(rig.now);
    for (auto& a : rig.axes) a->set_position_target(target_at(k++));
    for (auto& a : rig.axes) a->write(rig.now);
    const std::int64_t t_sync = rehab::mono_ns();
    rig.master.write(t_sync);
    // Wait (spinning, as a dedicated RT core would) for TPDO1 of all three drives.
    std::int64_t t_done = 0;
    for (;;) {
      rig.master.read(rehab::mono_ns());
      bool all = true;
      for (NodeId n = 1; n <= 3; ++n) all = all && rig.master.tpdo_count(n, 1) > before[n - 1];
      if (all) {
        t_done = rehab::mono_ns();
        break;
      }
      if (rehab::mono_ns() - t_sync > 1'000'000'000) break;  // 1 s: lost
    }
    if (t_done == 0) {
      state.SkipWithError("TPDO not received within 1 s");
      break;
    }
    if (t_done - t_sync > 50'000'000) ++late;
    state.SetIterationTime(static_cast<double>(t_done - t_sync) * 1e-9);
    us.push_back(static_cast<double>(t_done - t_sync) * 1e-3);
    // Pace at ~1 kHz so the drives see a realistic SYNC rate.
    while (rehab::mono_ns() - t_sync < 1'000'000) {
    }
  }
  run = false;
  sim.join();
  if (us.empty()) return;
  std::sort(us.begin(), us.end());
  state.counters["p50_us"] = us[us.size() / 2];
  state.counters["p99_us"] = us[std::min(us.size() - 1, us.size() * 99 / 100)];
  state.counters["max_us"] = us.back();
  state.counters["late_over_50ms"] = late;
  state.counters["pct_of_1ms_budget"] = us[us.size() / 2] / 1000.0 * 100.0;
}
BENCHMARK(BM_SyncToTpdoLatency)->UseManualTime()->Unit(benchmark::kMicrosecond)->Iterations(2000);

// A BusSimulation that times the simulation's share of each cycle.
class TimedSimulation final : public BusSimulation {
 public:
  explicit TimedSimulation(std::unique_ptr<BusSimulation> inner) : inner_(std::move(inner)) {}
  std::unique_ptr<rehab::can::CanChannel> open_master_channel() override { return inner_->open_master_channel(); }
  void power_on(std::int64_t now_ns) override { inner_->power_on(now_ns); }
  void step(std::int64_t now_ns) noexcept override {
    const std::int64_t t0 = rehab::mono_ns();
    inner_->step(now_ns);
    ns_ += rehab::mono_ns() - t0;
  }
  void add_sensors(rehab::hardware::BackendParts& parts) override { inner_->add_sensors(parts); }
  void observe_command(const rehab::hardware::JointCommand& cmd) noexcept override { inner_->observe_command(cmd); }
  std::int64_t take_ns() noexcept { return std::exchange(ns_, 0); }

 private:
  std::unique_ptr<BusSimulation> inner_;
  std::int64_t ns_ = 0;
};

// p50 / p99 / max of `us` as <prefix>_p50_us ... (sorts it).
void report_percentiles(benchmark::State& state, const std::string& prefix, std::vector<double>& us) {
  if (us.empty()) return;
  std::sort(us.begin(), us.end());
  state.counters[prefix + "_p50_us"] = us[us.size() / 2];
  state.counters[prefix + "_p99_us"] = us[std::min(us.size() - 1, us.size() * 99 / 100)];
  state.counters[prefix + "_max_us"] = us.back();
}

// The commands of both cycle benchmarks: a slow sine on every joint of the ULRR, position mode.
void sine_command(rehab::hardware::JointCommand& cmd, const rehab::hardware::Axes& home, std::int64_t k) {
  cmd.mode = rehab::hardware::CommandMode::kPosition;
  const double t = static_cast<double>(k) * 1e-3;
  for (std::size_t i = 0; i < 3; ++i) {
    const double a = i == 2 ? 0.005 : 0.2;
    cmd.position_si[i] = home[i] + a * std::sin(2.0 * 3.141592653589793 * 0.5 * t);
    cmd.velocity_si[i] = a * 3.141592653589793 * std::cos(2.0 * 3.141592653589793 * 0.5 * t);
  }
}

void BM_CoupledCycle(benchmark::State& state) {
  namespace hw = rehab::hardware;
  const bool capture = state.range(0) != 0;
  auto cfg = parse_bus_config(embedded_bus_config("ulrr"), "built-in ulrr.toml");
  if (!cfg) {
    state.SkipWithError(cfg.error().message.c_str());
    return;
  }
  cfg->interface = "virtual";
  TimedSimulation* timed = nullptr;
  BusSimulationFactory factory = [&timed](const BusConfig& c, const hw::HardwareConfig* d)
      -> rehab::Result<std::unique_ptr<BusSimulation>> {
    auto inner = plant_drives()(c, d);
    if (!inner) return tl::unexpected(inner.error());
    auto t = std::make_unique<TimedSimulation>(std::move(*inner));
    timed = t.get();
    return std::unique_ptr<BusSimulation>(std::move(t));
  };
  hw::HardwareConfig hc;
  hc.model = hw::DeviceModel::kUlrr;
  const std::string pcap = "/tmp/bench_canopen_capture.pcap";
  CaptureOptions cap;
  if (capture) cap = {pcap, rehab::can::CaptureFormat::pcap};
  auto parts = make_canopen_parts(std::move(*cfg), hc.period, nullptr, hc.model, factory, &hc, cap);
  if (!parts) {
    state.SkipWithError(parts.error().message.c_str());
    return;
  }
  hw::HardwareSystem sys("canopen", std::move(*parts), hc);
  if (auto c = sys.configure(); !c) {
    state.SkipWithError(c.error().message.c_str());
    return;
  }
  if (auto a = sys.activate(); !a) {
    state.SkipWithError(a.error().message.c_str());
    return;
  }
  bus_of(sys)->set_keepalive(false);  // cycled on this thread's clock only
  const hw::Axes home = rehab::control::make_task_model(hc.model)->home_joints();
  std::int64_t now = rehab::mono_ns();
  std::int64_t k = 0;
  std::vector<double> total_us, sim_us;
  total_us.reserve(static_cast<std::size_t>(state.max_iterations));
  sim_us.reserve(static_cast<std::size_t>(state.max_iterations));
  auto cycle = [&] {
    sine_command(sys.command(), home, k++);
    (void)sys.read(hw::TimePoint(now), hc.period);
    (void)sys.write(hw::TimePoint(now), hc.period);
    now += 1'000'000;
  };
  for (int i = 0; i < 500; ++i) cycle();  // warm-up: approach, enable
  (void)timed->take_ns();
  for (auto _ : state) {
    const std::int64_t t0 = rehab::mono_ns();
    cycle();
    const std::int64_t t1 = rehab::mono_ns();
    const std::int64_t sim = timed->take_ns();
    state.SetIterationTime(static_cast<double>(t1 - t0) * 1e-9);
    total_us.push_back(static_cast<double>(t1 - t0) * 1e-3);
    sim_us.push_back(static_cast<double>(sim) * 1e-3);
  }
  bool fault = false;
  for (auto& a : bus_of(sys)->axes()) fault = fault || static_cast<bool>(a->fault());
  double tot = 0, simt = 0;
  for (std::size_t i = 0; i < total_us.size(); ++i) {
    tot += total_us[i];
    simt += sim_us[i];
  }
  const double n = static_cast<double>(total_us.size());
  std::vector<double> master(total_us.size());
  for (std::size_t i = 0; i < master.size(); ++i) master[i] = total_us[i] - sim_us[i];
  report_percentiles(state, "total", total_us);
  report_percentiles(state, "master", master);
  state.counters["total_us"] = tot / n;
  state.counters["sim_us"] = simt / n;
  state.counters["master_us"] = (tot - simt) / n;
  state.counters["pct_of_1ms_budget"] = (tot - simt) / n / 1000.0 * 100.0;
  if (capture) {
    auto* c = bus_of(sys)->capture();
    state.counters["captured_dropped"] = c ? static_cast<double>(c->dropped()) : -1;
  }
  sys.shutdown();
  if (capture) std::remove(pcap.c_str());
  if (fault) state.SkipWithError("an axis faulted during the run");
}
BENCHMARK(BM_CoupledCycle)->Arg(0)->Arg(1)->UseManualTime()->Unit(benchmark::kMicrosecond)->Iterations(20000);

// The "sim" backend's cycle for the same robot and commands: hardware read
// (joint sensors, F/T) + write (the plant and patient step, 4 substeps).
void BM_SimBackendCycle(benchmark::State& state) {
  namespace hw = rehab::hardware;
  hw::HardwareConfig hc;
  hc.model = hw::DeviceModel::kUlrr;
  auto sys = rehab::sim::make_sim_system(rehab::sim::default_sim_params(hc.model), hc);
  if (!sys) {
    state.SkipWithError(sys.error().message.c_str());
    return;
  }
  if (auto c = (*sys)->configure(); !c) {
    state.SkipWithError(c.error().message.c_str());
    return;
  }
  if (auto a = (*sys)->activate(); !a) {
    state.SkipWithError(a.error().message.c_str());
    return;
  }
  const hw::Axes home = rehab::control::make_task_model(hc.model)->home_joints();
  std::int64_t now = rehab::mono_ns();
  std::int64_t k = 0;
  auto cycle = [&] {
    sine_command((*sys)->command(), home, k++);
    (void)(*sys)->read(hw::TimePoint(now), hc.period);
    (void)(*sys)->write(hw::TimePoint(now), hc.period);
    now += 1'000'000;
  };
  for (int i = 0; i < 500; ++i) cycle();
  std::vector<double> us;
  us.reserve(static_cast<std::size_t>(state.max_iterations));
  double tot = 0;
  for (auto _ : state) {
    const std::int64_t t0 = rehab::mono_ns();
    cycle();
    const std::int64_t t1 = rehab::mono_ns();
    state.SetIterationTime(static_cast<double>(t1 - t0) * 1e-9);
    us.push_back(static_cast<double>(t1 - t0) * 1e-3);
    tot += us.back();
  }
  state.counters["total_us"] = tot / static_cast<double>(us.size());
  state.counters["pct_of_1ms_budget"] = tot / static_cast<double>(us.size()) / 10.0;
  report_percentiles(state, "total", us);
  (*sys)->shutdown();
}
BENCHMARK(BM_SimBackendCycle)->UseManualTime()->Unit(benchmark::kMicrosecond)->Iterations(20000);

}  // namespace

BENCHMARK_MAIN();
