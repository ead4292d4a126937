#pragma once
// Realistic state streams for the recorder benchmarks: the device's own
// controller (device/control) on its simulation (device/sim: encoder
// quantisation, velocity observer, F/T noise and bias, a patient following
// the display), stepped cycle by cycle in simulated time, as in the control
// tests. What a storage benchmark compresses must look like what a device
// sends: sines computed in doubles would compress unlike encoder counts,
// observer output and sensor noise.
//
// Not real time and not thread-safe; ~20 us of CPU per simulated cycle.
#include <cstdint>
#include <memory>
#include <vector>

#include "device/control/controller.hpp"
#include "device/control/plan.hpp"
#include "device/sim/sim_backend.hpp"

namespace rehab::bench {

// `seconds` of state samples of sessions at 1 kHz: passive ADL profiles
// (SPINDLE) or passive circles and squares (ULRR), one session after the
// other until enough samples are collected (samples between sessions are
// not included). Sequence numbers and cycles are consecutive from 1;
// stamp_mono_ns is the cycle's scheduled time, stamp_utc_ns mono plus a
// fixed epoch offset (the caller stamps its own clock when it publishes).
inline std::vector<control::StateSample> simulate_session(hardware::DeviceModel m, double seconds,
                                                          std::uint64_t seed = 1) {
  auto p = sim::default_sim_params(m);
  p.model = m;
  p.seed = seed;
  p.patient.seed = seed;
  hardware::HardwareConfig hc;
  hc.model = m;
  std::shared_ptr<sim::SimWorld> world;
  auto sys = sim::make_sim_system(p, hc, &world);
  if (!sys) return {};
  (void)(*sys)->configure();
  auto cfg = control::default_control_config(m, (*sys)->info());
  cfg.safety.clinic_link = control::ClinicLinkPolicy::kOff;
  control::ControllerLink link;
  control::DeviceController ctl(**sys, control::make_task_model(m), cfg, link);
  if (!ctl.prepare()) return {};
  auto planner = control::make_task_model(m);
  std::vector<std::unique_ptr<control::Plan>> plans;
  const auto period_ns = static_cast<std::int64_t>(1e9 / cfg.rate_hz);
  const auto wanted = static_cast<std::size_t>(seconds * cfg.rate_hz);
  std::vector<control::StateSample> out;
  out.reserve(wanted);
  std::uint64_t cycle = 0, cmd_seq = 0, plan_id = 0;
  auto step = [&] {
    control::CycleInfo ci;
    ci.cycle = cycle;
    ci.period_ns = period_ns;
    ci.scheduled_ns = 1'000'000'000 + static_cast<std::int64_t>(cycle) * period_ns;
    ci.woke_ns = ci.scheduled_ns;
    ++cycle;
    world->plant.patient().set_display_target(world->plant.time_s(), ctl.has_task_reference() ? ctl.task_reference()
                                                                                               : ctl.task_state().q);
    (void)ctl.cycle(ci);
    control::StateSample x;
    while (link.state.try_pop(x)) {
      if (x.session_number != 0 && out.size() < wanted) out.push_back(x);
    }
    control::FaultRecord f;
    while (link.faults.try_pop(f)) {
    }
    control::SessionEventRecord s;
    while (link.sessions.try_pop(s)) {
    }
    control::CommandAck a;
    while (link.acks.try_pop(a)) {
    }
    const control::Plan* done;
    while (link.retired.try_pop(done)) std::erase_if(plans, [done](const auto& u) { return u.get() == done; });
  };
  auto start_session = [&](int round) -> bool {
    std::vector<control::BlockSpec> blocks;
    if (m == hardware::DeviceModel::kSpindle) {
      for (auto task : {control::AdlTask::kJar, control::AdlTask::kLadle, control::AdlTask::kPitcher}) {
        control::BlockSpec b;
        b.mode = control::Mode::kPassiveTrajectory;
        b.trajectory = control::TrajectoryKind::kAdlProfile;
        b.adl_task = task;
        b.repetitions = 2;
        blocks.push_back(b);
      }
    } else {
      for (auto kind : {control::TrajectoryKind::kCircle, control::TrajectoryKind::kSquare}) {
        control::BlockSpec b;
        b.mode = control::Mode::kPassiveTrajectory;
        b.trajectory = kind;
        b.repetitions = 2;
        blocks.push_back(b);
      }
    }
    control::PlanRequest rq;
    rq.blocks = std::move(blocks);
    rq.prescription = true;
    auto plan = control::build_plan(rq, cfg, *planner, ++plan_id);
    if (!plan) return false;
    plans.push_back(std::move(*plan));
    control::ControlRequest r;
    r.kind = control::ControlRequest::Kind::kSetPrescription;
    r.plan = plans.back().get();
    (void)link.requests.try_push(r);
    control::ControlRequest c;
    c.kind = control::ControlRequest::Kind::kCommand;
    c.command = control::CommandKind::kStartSession;
    c.command_sequence = ++cmd_seq;
    c.session_number = static_cast<std::uint64_t>(round + 1);
    link.last_command_ns.store(1'000'000'000 + static_cast<std::int64_t>(cycle) * period_ns);
    (void)link.requests.try_push(c);
    return true;
  };
  for (int i = 0; i < 500; ++i) step();  // tare
  for (int round = 0; out.size() < wanted && round < 1000; ++round) {
    if (!start_session(round)) break;
    for (int i = 0; i < 5 && !ctl.in_session(); ++i) step();
    if (!ctl.in_session()) break;
    while (ctl.in_session() && out.size() < wanted) step();
    for (int i = 0; i < 10 && ctl.in_session(); ++i) step();
  }
  for (std::size_t i = 0; i < out.size(); ++i) {
    out[i].sequence_number = i + 1;
    out[i].cycle = i + 1;
    out[i].stamp_mono_ns = 1'000'000'000 + static_cast<std::int64_t>(i) * period_ns;
    out[i].stamp_utc_ns = 1'760'000'000'000'000'000 + out[i].stamp_mono_ns;
  }
  return out;
}

}  // namespace rehab::bench
