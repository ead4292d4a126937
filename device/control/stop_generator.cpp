#include "device/control/stop_generator.hpp"

#include <algorithm>
#include <cmath>

#include "device/core/units.hpp"

namespace rehab::control {

JointVelocities friction_velocity_scale(DeviceModel m) noexcept {
  return m == DeviceModel::kSpindle ? JointVelocities(0.05, 0.05, 0.05) : JointVelocities(0.02, 0.02, 0.002);
}

void StopGenerator::enter(const SensedState& s, bool emergency, std::int64_t now_ns, Setpoint& sp) noexcept {
  emergency_ = emergency;
  theta0_ = s.theta;
  v0_ = s.theta_dot;
  T_ = 1e-3;
  for (std::size_t i = 0; i < 3; ++i) T_ = std::max(T_, std::abs(v0_[i]) / cfg_.decel_si[i]);
  retreat_ = false;
  phase_ = Phase::kDecelerate;
  t_ = 0.0;
  started_ns_ = now_ns;
  rest_ns_ = 0;
  // The stop owns the servo on every axis; what the display shows and the
  // metrics' flags stay as they were.
  sp.servo = true;
  sp.servo_axis = {true, true, true};
  sp.force = TaskForce{};
  sp.has_task_ref = false;
  sp.theta_ref = s.theta;
  sp.theta_dot_ref = s.theta_dot;
  sp.free_axes_powered = !emergency_;
}

void StopGenerator::begin_hold(const ModeContext& ctx, const SensingStage& sensing) noexcept {
  // Position-type faults: retreat slowly into the allowed range so the cause can clear.
  JointPositions target = hold_;
  bool retreat = false;
  const SafetySupervisor& sup = ctx.safety;
  if (sup.latched(FaultCode::kJointPositionLimit)) {
    for (std::size_t i = 0; i < 3; ++i) {
      const auto& j = cfg_.joints[i];
      const double m = std::min(0.05 * (j.position_max_si - j.position_min_si), deg_to_rad(3.0));
      target[i] = std::clamp(target[i], j.position_min_si + m, j.position_max_si - m);
    }
    retreat = true;
  }
  if (sup.latched(FaultCode::kSingularity)) {
    target = sensing.history(300);  // 0.3 s before, at 1 kHz
    retreat = true;
  }
  if (sup.latched(FaultCode::kRangeOfMotion) && ctx.sensed.fk_ok) {
    const TaskPose q = ctx.clamp_rom(ctx.sensed.q);
    if (auto th = ctx.kinematics.inverse(q.axes(), target.axes()); th) target = JointPositions(*th);
    retreat = true;
  }
  if (!retreat) return;
  double d = 0.0;
  for (std::size_t i = 0; i < 3; ++i) d = std::max(d, std::abs(target[i] - hold_[i]));
  const double T = QuinticMove::duration_for(d, cfg_.retreat_speed_si, cfg_.retreat_accel_si, 0.2);
  move_ = QuinticMove::make(hold_.axes(), hardware::Axes{}, hardware::Axes{}, target.axes(), T);
  retreat_ = true;
}

void StopGenerator::update(const ModeContext& ctx, const SensingStage& sensing, Setpoint& sp, double dt) noexcept {
  const double t = t_;
  t_ += dt;
  sp.free_axes_powered = !emergency_;
  if (phase_ == Phase::kDecelerate) {
    if (t < T_) {
      for (std::size_t i = 0; i < 3; ++i) {
        const double a = v0_[i] / T_;
        sp.theta_ref[i] = theta0_[i] + v0_[i] * t - 0.5 * a * t * t;
        sp.theta_dot_ref[i] = v0_[i] - a * t;
      }
      return;
    }
    for (std::size_t i = 0; i < 3; ++i) {
      hold_[i] = theta0_[i] + 0.5 * v0_[i] * T_;
      sp.theta_ref[i] = hold_[i];
      sp.theta_dot_ref[i] = 0.0;
    }
    phase_ = Phase::kHold;
    t_hold_ = t;
    begin_hold(ctx, sensing);
  }
  if (retreat_) {
    const auto s = move_.at(t - t_hold_);
    sp.theta_ref = JointPositions(s.q);
    sp.theta_dot_ref = JointVelocities(s.qd);
  }
  if (emergency_ && t >= T_) sp.servo_axis = cfg_.brake;  // category 1: torque off after the stop
}

void StopGenerator::observe_rest(const SensedState& s, std::int64_t now_ns) noexcept {
  if (rest_ns_ != 0 || started_ns_ == 0) return;
  const JointVelocities vs = friction_velocity_scale(cfg_.model);
  bool rest = true;
  for (std::size_t i = 0; i < 3; ++i) rest = rest && std::abs(s.theta_dot[i]) < 0.2 * vs[i];
  if (rest) rest_ns_ = now_ns;
}

void StopGenerator::shift_joints(const JointPositions& d) noexcept {
  theta0_ += d;
  hold_ += d;
  for (std::size_t i = 0; i < 3; ++i) move_.c0[i] += d[i];
}

}  // namespace rehab::control
