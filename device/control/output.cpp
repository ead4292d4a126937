#include "device/control/output.hpp"

#include <algorithm>
#include <cmath>

#include "device/control/adl_profiles.hpp"

namespace rehab::control {

void OutputStage::shape(const Setpoint& sp, const SensedState& s, double dt) noexcept {
  const JointVelocities& vs = vel_scale_;
  JointEfforts tau{};
  for (std::size_t i = 0; i < 3; ++i) {
    if (sp.servo && sp.servo_axis[i]) {
      tau[i] = cfg_.kp[i] * (sp.theta_ref[i] - s.theta[i]) + cfg_.kd[i] * (sp.theta_dot_ref[i] - s.theta_dot[i]) +
               cfg_.coulomb_ff[i] * std::tanh(sp.theta_dot_ref[i] / vs[i]) + cfg_.viscous_ff[i] * sp.theta_dot_ref[i];
    } else if (!sp.servo && sp.servo_axis[i]) {
      // Braked axis in a transparent mode: hold where the mode began.
      tau[i] = cfg_.kp[i] * (sp.theta_ref[i] - s.theta[i]) - cfg_.kd[i] * s.theta_dot[i];
    } else if (!sp.servo) {
      tau[i] = cfg_.transparency_coulomb_fraction * cfg_.coulomb_ff[i] * std::tanh(s.theta_dot[i] / vs[i]);
    }
    if (sp.servo_axis[i] || sp.free_axes_powered) tau[i] += cfg_.gravity_ff[i];
  }
  if (!sp.force.is_zero()) {
    const Vec3 t = s.task.J_task.transpose() * sp.force.vec();
    for (std::size_t i = 0; i < 3; ++i) tau[i] += t[static_cast<int>(i)];
  }
  const bool position = cfg_.command_mode == hardware::CommandMode::kPosition && sp.servo;
  if (blend_pending_) {
    blend_offset_ = command_ - tau;
    position_blend_offset_ = position && position_sent_ ? position_command_ - sp.theta_ref : JointPositions{};
    blend_t_ = 0.0;
    blend_pending_ = false;
  }
  position_command_ = sp.theta_ref;
  if (blend_t_ < cfg_.blend_s) {
    const double w = 1.0 - smoothstep5(blend_t_ / cfg_.blend_s);
    for (std::size_t i = 0; i < 3; ++i) tau[i] += w * blend_offset_[i];
    if (position) {
      for (std::size_t i = 0; i < 3; ++i) position_command_[i] += w * position_blend_offset_[i];
    }
    blend_t_ += dt;
  }
  position_sent_ = position;
  demand_ = tau;
  for (std::size_t i = 0; i < 3; ++i) {
    const double lim = max_effort_[i];
    double v = std::isfinite(tau[i]) ? tau[i] : 0.0;
    if (std::isfinite(lim)) v = std::clamp(v, -lim, lim);
    command_[i] = v;
  }
}

void OutputStage::fill(hardware::JointCommand& cmd, const Setpoint& sp, const SensedState& s,
                       const JointPositions& offsets) const noexcept {
  if (cfg_.command_mode == hardware::CommandMode::kPosition && sp.servo) {
    cmd.mode = hardware::CommandMode::kPosition;
    cmd.position_si = (position_command_ - offsets).axes();
    cmd.velocity_si = sp.theta_dot_ref.axes();
    cmd.effort_si = cfg_.gravity_ff.axes();
  } else {
    cmd.mode = hardware::CommandMode::kEffort;
    cmd.effort_si = command_.axes();
    cmd.position_si = hardware::Axes{};
    cmd.velocity_si = hardware::Axes{};
  }
  cmd.displayed_target_task_si = sp.displayed_target(s).axes();
  // Only a reference or a guide is a target; in idle or hold the screen shows
  // the cursor alone, which a patient does not chase.
  cmd.displayed_target_valid = sp.has_guide || sp.has_task_ref;
}

}  // namespace rehab::control
