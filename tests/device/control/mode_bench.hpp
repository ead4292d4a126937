#pragma once
// One exercise mode in isolation, driven through its ExerciseMode interface
// with a hand-made sensed state (no controller, no simulated plant): the
// device's configuration, kinematics and supervisor as the controller would
// give them, and an ideal plant on request (the joints follow the
// setpoint's reference exactly).
#include <memory>
#include <stdexcept>
#include <vector>

#include "device/control/control_config.hpp"
#include "device/control/modes/registry.hpp"
#include "device/control/plan.hpp"
#include "device/sim/sim_backend.hpp"

namespace rehab::testing {

inline control::ControlConfig device_config(hardware::DeviceModel m) {
  auto p = sim::default_sim_params(m);
  p.model = m;
  hardware::HardwareConfig hc;
  hc.model = m;
  auto sys = sim::make_sim_system(p, hc);
  if (!sys || !(*sys)->configure()) throw std::runtime_error("sim system");
  return control::default_control_config(m, (*sys)->info());
}

struct ModeBench {
  ModeBench(hardware::DeviceModel m, control::Mode which)
      : cfg(device_config(m)),
        model(control::make_task_model(m)),
        limits{cfg.rom_margin_si,
               control::JointVelocities(cfg.safety.joints[0].max_velocity_si, cfg.safety.joints[1].max_velocity_si,
                                        cfg.safety.joints[2].max_velocity_si)},
        ctx{sensed, *model, sup, limits, m, 1.0 / cfg.rate_hz} {
    sup.configure(cfg.safety);
    mode = control::make_mode(which, control::ModeSetup{cfg});
    at_joints(control::JointPositions(model->home_joints()));
  }

  // The sensed state at these joints (forward kinematics), force kept.
  void at_joints(const control::JointPositions& th, const control::JointVelocities& v = {}) {
    sensed.theta = th;
    sensed.theta_dot = v;
    if (!model->reset(th.axes()) || !model->forward(th.axes(), v.axes(), sensed.task))
      throw std::runtime_error("forward kinematics");
    sensed.q = control::TaskPose(sensed.task.q);
    sensed.qd = control::TaskVelocity(sensed.task.qd);
  }
  // The sensed state at a task pose (inverse kinematics).
  void at_pose(const control::TaskPose& q) {
    auto th = model->inverse(q.axes(), sensed.theta.axes());
    if (!th) throw std::runtime_error("inverse kinematics");
    at_joints(control::JointPositions(*th));
  }
  void enter(const control::PreparedBlock* b = nullptr) {
    sp.reset_to(sensed);
    mode->enter(ctx, b, sp);
  }
  control::ModeEvents step() { return mode->update(ctx, sp); }
  // One cycle with an ideal plant: the joints reach the reference.
  control::ModeEvents step_following() {
    const auto ev = step();
    at_joints(sp.theta_ref, sp.theta_dot_ref);
    return ev;
  }
  // A validated block of this device (owned by the bench).
  const control::PreparedBlock* block(const control::BlockSpec& b) {
    control::PlanRequest rq;
    rq.blocks = {b};
    rq.prescription = false;
    auto planner = control::make_task_model(cfg.model);
    auto p = control::build_plan(rq, cfg, *planner, 1);
    if (!p) throw std::runtime_error(p.error().message);
    plans.push_back(std::move(*p));
    return &plans.back()->blocks[0];
  }

  control::ControlConfig cfg;
  std::unique_ptr<control::TaskModel> model;
  control::SafetySupervisor sup;
  control::MotionLimits limits;
  control::SensedState sensed{};
  control::ModeContext ctx;
  control::Setpoint sp{};
  std::unique_ptr<control::ExerciseMode> mode;
  std::vector<std::unique_ptr<control::Plan>> plans;
};

}  // namespace rehab::testing
