#pragma once
// The device controller (device/control) on the "canopen" backend with the
// simulated CiA 402 drives moving the simulated robot (PlantBus), no DDS:
// the rig shared by test_canopen_device*.cpp. CanRig cycles the controller
// in real time (1 ms, paced like the RT loop) or on a simulated clock
// (CanRig(on_simulated_clock, ...)); demo_plan() / run_demo() run the
// demo plan of deploy/demo on it or on the "sim" backend's testing::Rig.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "device/canopen/canopen_backend.hpp"
#include "device/canopen/embedded_configs.hpp"
#include "device/canopen/plant_bus.hpp"
#include "device/canopen/sim_bus.hpp"
#include "device/control/controller.hpp"
#include "device/control/plan.hpp"
#include "device/core/clock.hpp"
#include "device/core/units.hpp"
#include "tests/device/control/rig.hpp"

namespace rehab::canopen_device_test {

using namespace rehab::control;
using hardware::DeviceModel;
using hardware::FaultCode;
namespace co = rehab::canopen;
namespace hw = rehab::hardware;

constexpr std::int64_t kPeriodNs = 1'000'000;

// The built-in bus file; torque = true: every drive in cyclic synchronous torque (mode 10).
inline Result<co::BusConfig> bus_config(DeviceModel m, bool torque = false) {
  auto b = co::parse_bus_config(co::embedded_bus_config(m == DeviceModel::kUlrr ? "ulrr" : "spindle"), "built-in");
  if (b) b->interface = "virtual";
  if (b && torque) co::use_torque_drives(*b);
  return b;
}

// The drives on their own motor models (simulated_drives) or moving the simulated robot (plant_drives).
inline Result<std::unique_ptr<hw::HardwareSystem>> make_system(DeviceModel m, co::BusConfig bus,
                                                        const co::BusSimulationFactory& drives = co::simulated_drives(),
                                                        const co::CaptureOptions& capture = {}) {
  hw::HardwareConfig hc;
  hc.model = m;
  hc.period = hw::Duration(kPeriodNs);
  auto parts = co::make_canopen_parts(std::move(bus), hc.period, nullptr, m, drives, nullptr, capture);
  if (!parts) return tl::unexpected(parts.error());
  return std::make_unique<hw::HardwareSystem>("canopen", std::move(*parts), hc);
}

// CanRig's tag for a rig on a simulated clock from the bus's power-on.
struct OnSimulatedClock {};
inline constexpr OnSimulatedClock on_simulated_clock{};

// The controller on the CANopen robot, cycled by the test thread in real time
// or, constructed with on_simulated_clock, on a simulated clock as fast as it
// goes: its drives move the simulated robot (plant and patient of `params`).
struct CanRig {
  // torque_drives: the drives in CST and the controller in effort commands (else IP / CSP, positions).
  // capture: the bus traffic to a file (--can-capture).
  explicit CanRig(DeviceModel m, std::optional<sim::SimParams> params = std::nullopt,
                  std::function<void(ControlConfig&)> tweak = {}, bool torque_drives = false,
                  const co::CaptureOptions& capture = {})
      : CanRig(m, std::move(params), std::move(tweak), torque_drives, capture, false) {}
  // On a simulated clock (CanopenBus::set_simulated_clock before the bring-up):
  // bring-up, activation and every cycle on the test's clock alone, so a run
  // is the same on every machine and under any load.
  CanRig(OnSimulatedClock, DeviceModel m, std::optional<sim::SimParams> params = std::nullopt,
         std::function<void(ControlConfig&)> tweak = {}, bool torque_drives = false,
         const co::CaptureOptions& capture = {})
      : CanRig(m, std::move(params), std::move(tweak), torque_drives, capture, true) {}

 private:
  CanRig(DeviceModel m, std::optional<sim::SimParams> params, std::function<void(ControlConfig&)> tweak,
         bool torque_drives, const co::CaptureOptions& capture, bool simulated)
      : model(m), realtime(!simulated) {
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
    if (simulated) this->bus().set_simulated_clock(true);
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
    t_ns = realtime ? mono_ns() : this->bus().clock_ns();
  }

 public:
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
    // On a simulated clock a lifecycle call's set-up cycles (activate, recover) moved the bus's clock on.
    if (!realtime) t_ns = std::max(t_ns, bus().clock_ns());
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
    SessionEventRecord s;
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
    b.mode = Mode::kPassiveTrajectory;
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
  std::vector<SessionEventRecord> sessions;
  std::vector<CommandAck> acks;
  std::uint64_t states = 0, cycle = 0, cmd_seq = 0, plan_id = 0;
  std::int64_t t_ns = 0;
  bool ok = false;
  bool realtime = true;
  std::string message;
};

inline double distance(const Axes& a, const Axes& b) {
  double d = 0;
  for (std::size_t i = 0; i < 3; ++i) d = std::max(d, std::abs(a[i] - b[i]));
  return d;
}


// The demo plan of deploy/demo/<robot>-demo.toml, in SI (what the clinic's
// plan conversion hands the device): a passive trajectory, a cooperative
// spring block and an admittance block, with the plan's limits.
struct DemoPlan {
  std::vector<BlockSpec> blocks;
  SafetyLimits limits;
};

inline DemoPlan demo_plan(DeviceModel m) {
  DemoPlan d;
  BlockSpec passive, spring, adm;
  passive.mode = Mode::kPassiveTrajectory;
  spring.mode = Mode::kCooperativeSpring;
  adm.mode = Mode::kAdmittance;
  if (m == DeviceModel::kUlrr) {
    passive.trajectory = TrajectoryKind::kCircle;
    passive.path_speed_m_s = 0.100;
    passive.repetitions = 1;
    passive.rest_s = 2;
    spring.trajectory = TrajectoryKind::kCooperativeCircle;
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

struct DemoBlock {
  Axes md{}, rmsd{};
  std::uint32_t repetitions = 0;
  // The handle's task pose during the rest after the block (min, max per axis; rested: the rest began).
  Axes rest_min{}, rest_max{};
  bool rested = false;
  // The highest task speed the safety supervisor saw during the block (rad/s SPINDLE, m/s ULRR).
  double peak_speed = 0.0;
};

// Runs the demo plan on a rig (the "sim" backend's testing::Rig or CanRig)
// until the session ends; the per-block MD / RMSD of the BLOCK_END events
// and the handle's range during the rest after each block. after_step: called
// after every cycle of the plan (e.g. to record a trace).
template <class R>
std::vector<DemoBlock> run_demo(R& r, DeviceModel m, std::string& why, const std::function<void()>& after_step = {}) {
  const DemoPlan d = demo_plan(m);
  r.run(0.5);
  const Plan* p = r.plan(d.blocks, d.limits);
  if (!p) {
    why = "plan refused: " + r.message;
    return {};
  }
  r.prescribe(p);
  r.command(CommandKind::kStartSession);
  std::vector<DemoBlock> out;
  std::size_t seen = 0;
  double peak = 0.0;
  for (int k = 0; k < 60000 && out.size() < d.blocks.size(); ++k) {
    r.step();
    if (after_step) after_step();
    if (r.ctl->in_session() && !r.ctl->resting()) {
      const auto& ts = r.ctl->task_state();
      peak = std::max(peak, m == DeviceModel::kSpindle ? ts.omega.norm() : ts.velocity_m_s.norm());
    }
    for (; seen < r.sessions.size(); ++seen) {
      const auto& e = r.sessions[seen];
      if (e.kind == SessionEventKind::kBlockEnd) {
        DemoBlock b;
        b.peak_speed = peak;
        peak = 0.0;
        b.md = e.tracking_md_si;
        b.rmsd = e.tracking_rmsd_si;
        b.repetitions = e.repetition;
        out.push_back(b);
      }
    }
    // After the events: the rest belongs to the block whose BLOCK_END came this cycle.
    if (r.ctl->resting() && !out.empty()) {
      DemoBlock& b = out.back();
      const Axes& q = r.ctl->task_state().q;
      for (std::size_t i = 0; i < 3; ++i) {
        b.rest_min[i] = b.rested ? std::min(b.rest_min[i], q[i]) : q[i];
        b.rest_max[i] = b.rested ? std::max(b.rest_max[i], q[i]) : q[i];
      }
      b.rested = true;
    }
    for (const auto& f : r.faults) {
      if (f.active) {
        if (out.size() < d.blocks.size()) {
          std::printf("  [ measured ] peak task speed in block %zu before the fault: %.3f\n", out.size(), peak);
          if constexpr (requires { r.max_true_speed(); }) {
            std::printf("  [ measured ] at the fault: the plant's fastest joint %.3f rad/s, the joint velocities the controller read %.3f %.3f %.3f\n",
                        r.max_true_speed(), r.ctl->theta_dot()[0], r.ctl->theta_dot()[1], r.ctl->theta_dot()[2]);
          }
        }
        why = "fault " + std::string(hw::to_string(f.code)) + " on axis " + std::to_string(f.axis) + " measured " + std::to_string(f.measured_si) + " limit " + std::to_string(f.limit_si) + " block " + std::to_string(out.size());
        return out;
      }
    }
  }
  if (out.size() < d.blocks.size()) why = "the session did not end";
  return out;
}

}  // namespace rehab::canopen_device_test
