#include "device/control/modes/common.hpp"

#include <algorithm>
#include <cmath>

#include "device/core/units.hpp"

namespace rehab::control {

TaskPose ModeContext::clamp_rom(const TaskPose& q) const noexcept {
  TaskPose o = q;
  for (std::size_t i = 0; i < 3; ++i) {
    const AxisRange r = safety.rom(i);
    if (!r.set()) continue;
    const double lo = r.lower_si + limits.rom_margin_si, hi = r.upper_si - limits.rom_margin_si;
    if (lo < hi) o[i] = std::clamp(o[i], lo, hi);
  }
  return o;
}

namespace modes {

bool track_task_reference(const ModeContext& ctx, const TaskPose& q, const TaskVelocity& qd, Setpoint& sp,
                          ModeEvents& ev) noexcept {
  auto th = ctx.kinematics.inverse(q.axes(), sp.theta_ref.axes());
  if (!th) {
    ev.unreachable = true;
    ev.unreachable_value = th.error().value;
    return false;
  }
  auto rate = ctx.kinematics.inverse_rate(q.axes(), qd.axes(), *th);
  sp.theta_ref = JointPositions(*th);
  sp.theta_dot_ref = rate ? JointVelocities(*rate) : JointVelocities{};
  sp.q_ref = q;
  sp.qd_ref = qd;
  sp.has_task_ref = true;
  return true;
}

void limit_joint_rate(const ModeContext& ctx, const Setpoint& sp, TaskPose& q, TaskVelocity& qd) noexcept {
  auto th = ctx.kinematics.inverse(q.axes(), sp.theta_ref.axes());
  if (!th) return;  // track_task_reference() reports it
  double k = 1.0;
  for (std::size_t i = 0; i < 3; ++i) {
    const double rate = std::abs((*th)[i] - sp.theta_ref[i]) / ctx.dt_s;
    const double lim = 0.5 * ctx.limits.max_joint_velocity[i];
    if (rate > lim) k = std::min(k, lim / rate);
  }
  if (k >= 1.0) return;
  for (std::size_t i = 0; i < 3; ++i) {
    q[i] = sp.q_ref[i] + (q[i] - sp.q_ref[i]) * k;
    qd[i] *= k;
  }
}

bool sample_block_reference(const ModeContext& ctx, const PreparedBlock& b, double t_run_s, double t_path_s,
                            TaskPose& q, TaskVelocity& qd) noexcept {
  if (ctx.model == DeviceModel::kSpindle) {
    const auto s = sample(b.adl, t_run_s);
    const TaskPose home(ctx.kinematics.home_task());
    for (std::size_t i = 0; i < 3; ++i) {
      q[i] = home[i] + s.q[i];
      qd[i] = s.qd[i];
    }
    return true;
  }
  if (b.path) {
    const auto s = b.path->sample(t_path_s);
    q[0] = s.p_m[0];
    q[1] = s.p_m[1];
    qd[0] = s.v_m_s[0];
    qd[1] = s.v_m_s[1];
    return true;
  }
  return false;
}

void Guide::update(const ModeContext& ctx, const PreparedBlock* b, Setpoint& sp) noexcept {
  if (b == nullptr || b->repetition_s <= 0.0) return;
  t_run_ += ctx.dt_s;
  TaskPose target(0.0, 0.0, ctx.sensed.q[2]);
  TaskVelocity rate{};
  if (!sample_block_reference(ctx, *b, t_run_, std::fmod(t_run_, b->repetition_s), target, rate)) return;
  constexpr double kGuideBlendS = 2.0;
  const double w = std::min(1.0, t_run_ / kGuideBlendS), sw = w * w * (3.0 - 2.0 * w);
  for (std::size_t i = 0; i < 3; ++i) sp.guide[i] = start_[i] + sw * (target[i] - start_[i]);
  sp.has_guide = true;
}

void ReferenceFollower::enter(const ModeContext& ctx, const PreparedBlock* b) noexcept {
  block_ = b;
  phase_ = Phase::kApproach;
  t_ = t_rep_ = t_run_ = 0.0;
  const TaskPose& q = ctx.sensed.q;
  TaskPose start{};
  if (ctx.model == DeviceModel::kSpindle) {
    start = TaskPose(ctx.kinematics.home_task());
    if (b) {
      const auto s0 = sample(b->adl, 0.0);
      for (std::size_t i = 0; i < 3; ++i) start[i] += s0.q[i];
    }
  } else {
    start = q;
    if (b && b->path) {
      const auto p0 = b->path->sample(0.0);
      start[0] = p0.p_m[0];
      start[1] = p0.p_m[1];
    }
  }
  anchor_ = start;
  double d = 0.0;
  for (std::size_t i = 0; i < 3; ++i) d = std::max(d, std::abs(start[i] - q[i]));
  const double T = QuinticMove::duration_for(d, p_.approach_speed_si, p_.approach_accel_si, 0.2);
  move_ = QuinticMove::make(q.axes(), ctx.sensed.qd.axes(), hardware::Axes{}, start.axes(), T);
}

ModeEvents ReferenceFollower::update(const ModeContext& ctx, Setpoint& sp, bool servo_reference) noexcept {
  ModeEvents ev;
  const double dt = ctx.dt_s;
  const double t = t_;
  t_ += dt;
  if (phase_ == Phase::kApproach) {
    const auto s = move_.at(t);
    if (!track_task_reference(ctx, TaskPose(s.q), TaskVelocity(s.qd), sp, ev)) return ev;
    if (t >= move_.duration_s) {
      phase_ = Phase::kRun;
      t_rep_ = 0.0;
      t_run_ = 0.0;
      ev.run_started = true;
    }
    return ev;
  }
  t_rep_ += dt;
  t_run_ += dt;
  TaskPose q = anchor_;
  TaskVelocity qd{};
  const PreparedBlock* b = block_;
  if (b != nullptr && b->repetition_s > 0.0) {
    (void)sample_block_reference(ctx, *b, t_run_, std::min(t_rep_, b->repetition_s), q, qd);
    if (t_rep_ >= b->repetition_s) {
      t_rep_ -= b->repetition_s;
      ev.repetitions = 1;
    }
  }
  if (servo_reference) {
    if (!track_task_reference(ctx, q, qd, sp, ev)) return ev;
  } else {
    sp.q_ref = q;
    sp.qd_ref = qd;
    sp.has_task_ref = true;
  }
  sp.track_metrics = true;
  return ev;
}

std::uint32_t ExcursionCounter::update(const ModeContext& ctx, const PreparedBlock* b,
                                       const TaskPose& anchor) noexcept {
  if (b == nullptr) return 0;
  const double E = b->expected_excursion_si;
  if (E <= 0.0) return 0;
  const TaskPose& q = ctx.sensed.q;
  double d = 0.0;
  if (ctx.model == DeviceModel::kUlrr) {
    d = std::hypot(q[0] - anchor[0], q[1] - anchor[1]);
  } else {
    for (std::size_t i = 0; i < 3; ++i) d = std::max(d, std::abs(q[i] - anchor[i]));
  }
  if (!high_ && d > 0.5 * E) high_ = true;
  if (high_ && d < 0.2 * E) {
    high_ = false;
    return 1;
  }
  return 0;
}

std::uint32_t LapCounter::update(const ModeContext& ctx, const PreparedBlock* b, const TaskPose& anchor) noexcept {
  if (b == nullptr) return 0;
  const TaskPose& q = ctx.sensed.q;
  const double dx = q[0] - anchor[0], dy = q[1] - anchor[1];
  if (std::hypot(dx, dy) < 0.3 * std::max(1e-3, b->expected_excursion_si)) return 0;
  const double a = std::atan2(dy, dx);
  if (!init_) {
    prev_ = a;
    init_ = true;
    return 0;
  }
  angle_ += std::remainder(a - prev_, 2.0 * kPi);
  prev_ = a;
  if (std::abs(angle_) < 2.0 * kPi) return 0;
  angle_ -= (angle_ > 0.0 ? 1.0 : -1.0) * 2.0 * kPi;
  return 1;
}

}  // namespace modes
}  // namespace rehab::control
