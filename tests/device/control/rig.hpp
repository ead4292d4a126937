#pragma once
// A simulated robot with its controller, stepped cycle by cycle in the test
// thread (deterministic: no real-time thread, simulated time).
#include <memory>
#include <vector>

#include "device/control/controller.hpp"
#include "device/control/plan.hpp"
#include "device/sim/sim_backend.hpp"

namespace rehab::testing {

struct Rig {
  // before_prepare: called with the controller before prepare() (start-up set-up).
  explicit Rig(hardware::DeviceModel m, sim::SimParams p, std::function<void(control::ControlConfig&)> tweak = {},
               std::function<void(control::DeviceController&)> before_prepare = {}) {
    p.model = m;
    hardware::HardwareConfig hc;
    hc.model = m;
    auto sys = sim::make_sim_system(p, hc, &world);
    sys_ = std::move(*sys);
    (void)sys_->configure();
    cfg = control::default_control_config(m, sys_->info());
    cfg.safety.clinic_link = control::ClinicLinkPolicy::kOff;
    if (tweak) tweak(cfg);
    ctl = std::make_unique<control::DeviceController>(*sys_, control::make_task_model(m), cfg, link);
    if (before_prepare) before_prepare(*ctl);
    auto st = ctl->prepare();
    ok = st.has_value();
    if (!ok) message = st.error().message;
    planner = control::make_task_model(m);
    period_ns = static_cast<std::int64_t>(1e9 / cfg.rate_hz);
  }
  static sim::SimParams params(hardware::DeviceModel m) { return sim::default_sim_params(m); }

  // One cycle.
  bool step() {
    control::CycleInfo ci;
    ci.cycle = cycle;
    ci.period_ns = period_ns;
    ci.scheduled_ns = 1'000'000'000 + static_cast<std::int64_t>(cycle) * period_ns;
    ci.woke_ns = ci.scheduled_ns;
    ci.overrun_streak = overrun_streak;
    ci.last_overran = overrun_streak > 0;
    ++cycle;
    if (feed_display)
      world->plant.patient().set_display_target(world->plant.time_s(), ctl->has_task_reference()
                                                                           ? ctl->task_reference()
                                                                           : ctl->task_state().q);
    const bool r = ctl->cycle(ci);
    drain();
    return r;
  }
  void run(double seconds) {
    const auto n = static_cast<std::uint64_t>(seconds * cfg.rate_hz + 0.5);
    for (std::uint64_t i = 0; i < n; ++i) step();
  }
  std::int64_t now_ns() const { return 1'000'000'000 + static_cast<std::int64_t>(cycle) * period_ns; }

  void drain() {
    control::FaultRecord f;
    while (link.faults.try_pop(f)) faults.push_back(f);
    control::SessionEventRecord s;
    while (link.sessions.try_pop(s)) sessions.push_back(s);
    control::CommandAck a;
    while (link.acks.try_pop(a)) acks.push_back(a);
    control::StateSample x;
    while (link.state.try_pop(x)) ++states;
    const control::Plan* p;
    while (link.retired.try_pop(p)) std::erase_if(plans, [p](const auto& u) { return u.get() == p; });
  }

  const control::Plan* plan(std::vector<control::BlockSpec> blocks, control::SafetyLimits lim = {},
                            bool prescription = true) {
    control::PlanRequest rq;
    rq.blocks = std::move(blocks);
    rq.limits = lim;
    rq.prescription = prescription;
    auto p = control::build_plan(rq, cfg, *planner, ++plan_id);
    if (!p) {
      message = p.error().message;
      return nullptr;
    }
    plans.push_back(std::move(*p));
    return plans.back().get();
  }
  void command(control::CommandKind k, const control::Plan* p = nullptr) {
    control::ControlRequest r;
    r.kind = control::ControlRequest::Kind::kCommand;
    r.command = k;
    r.command_sequence = ++cmd_seq;
    r.plan = p;
    r.session_number = 7;
    link.last_command_ns.store(now_ns());
    (void)link.requests.try_push(r);
  }
  void set_mode(const control::BlockSpec& b) { command(control::CommandKind::kSetMode, plan({b}, {}, false)); }
  void prescribe(const control::Plan* p) {
    control::ControlRequest r;
    r.kind = control::ControlRequest::Kind::kSetPrescription;
    r.plan = p;
    (void)link.requests.try_push(r);
  }
  bool has_fault(hardware::FaultCode c) const {
    for (const auto& f : faults)
      if (f.code == c && f.active) return true;
    return false;
  }
  std::size_t count_events(control::SessionEventKind k) const {
    std::size_t n = 0;
    for (const auto& s : sessions) n += s.kind == k;
    return n;
  }
  const control::CommandAck* last_ack() const { return acks.empty() ? nullptr : &acks.back(); }
  sim::SimPlant& plant() { return world->plant; }
  double max_true_speed() const {
    double v = 0.0;
    for (double w : world->plant.motor_velocity()) v = std::max(v, std::abs(w));
    return v;
  }

  std::shared_ptr<sim::SimWorld> world;
  std::unique_ptr<hardware::HardwareSystem> sys_;
  control::ControlConfig cfg;
  control::ControllerLink link;
  std::unique_ptr<control::DeviceController> ctl;
  std::unique_ptr<control::TaskModel> planner;
  std::vector<std::unique_ptr<control::Plan>> plans;
  std::vector<control::FaultRecord> faults;
  std::vector<control::SessionEventRecord> sessions;
  std::vector<control::CommandAck> acks;
  std::uint64_t states = 0;
  std::uint64_t cycle = 0;
  std::uint32_t overrun_streak = 0;
  std::uint64_t cmd_seq = 0;
  std::uint64_t plan_id = 0;
  std::int64_t period_ns = 1'000'000;
  bool ok = false;
  bool feed_display = false;
  std::string message;
};

}  // namespace rehab::testing
