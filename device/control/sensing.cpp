#include "device/control/sensing.hpp"

#include <algorithm>
#include <string>

#include <Eigen/LU>

#include "device/core/clock.hpp"
#include "device/core/units.hpp"

namespace rehab::control {

Status SensingStage::prepare(hardware::HardwareSystem& hw, TaskModel& model) {
  const auto period = std::chrono::nanoseconds(static_cast<std::int64_t>(std::llround(1e9 * cfg_.dt_s)));
  if (auto r = hw.read(hardware::TimePoint(mono_ns()), period); !r)
    return error("hardware read failed at start-up: " + std::string(hardware::to_string(r.error().code)));
  const auto& js = hw.joint_state();
  s_.theta = JointPositions(js.position_si) + offsets_;
  if (auto r = model.reset(s_.theta.axes()); !r)
    return error("the kinematics found no assembly for the start-up joint angles");
  if (auto r = model.forward(s_.theta.axes(), hardware::Axes{}, s_.task); !r)
    return error("forward kinematics failed at start-up");
  s_.q = TaskPose(s_.task.q);
  s_.qd = TaskVelocity(s_.task.qd);
  s_.tared = hw.info().wrench_tared || !hw.has_ft_sensor() || cfg_.tare_s <= 0.0;
  for (auto& h : history_) h = s_.theta;
  return {};
}

hardware::HwResult SensingStage::read(hardware::HardwareSystem& hw, TaskModel& model, hardware::TimePoint t,
                                      hardware::Duration period) noexcept {
  const auto rd = hw.read(t, period);
  const auto& js = hw.joint_state();
  s_.theta = JointPositions(js.position_si) + offsets_;
  s_.theta_dot = JointVelocities(js.velocity_si);
  s_.effort = JointEfforts(js.effort_si);
  {
    // Into a scratch state: on success forward() writes every field it ever
    // writes, so the scratch need not start as a copy of the last state.
    TaskState& k = scratch_;
    auto fr = model.forward(s_.theta.axes(), s_.theta_dot.axes(), k);
    if (fr) {
      s_.task = k;
      s_.fk_ok = true;
    } else if (fr.error().reason == TaskFailure::kSingular) {
      // The pose is known, the Jacobian is not: keep the pose, flag the margin.
      s_.task.q = k.q;
      s_.task.R = k.R;
      s_.task.pose = k.pose;
      s_.task.singularity_margin = 0.0;
      s_.task.condition = k.condition;
      s_.fk_ok = true;
    } else {
      s_.fk_ok = false;
      s_.fk_value = fr.error().value;
    }
  }
  s_.q = TaskPose(s_.task.q);
  s_.qd = TaskVelocity(s_.task.qd);
  tare_and_force(hw.wrench());
  head_ = (head_ + 1) % kHistory;
  history_[head_] = s_.theta;
  return rd;
}

void SensingStage::tare_and_force(const hardware::Wrench& raw) noexcept {
  if (!s_.tared) {
    // Bias: the mean over tare_s with the hand off the handle (start-up).
    for (std::size_t i = 0; i < 3; ++i) {
      bias_.force_N[i] += raw.force_N[i];
      bias_.torque_Nm[i] += raw.torque_Nm[i];
    }
    ++tare_n_;
    tare_acc_s_ += cfg_.dt_s;
    if (tare_acc_s_ >= cfg_.tare_s) {
      for (std::size_t i = 0; i < 3; ++i) {
        bias_.force_N[i] /= static_cast<double>(tare_n_);
        bias_.torque_Nm[i] /= static_cast<double>(tare_n_);
      }
      s_.tared = true;
    }
    s_.wrench = hardware::Wrench{};
  } else {
    for (std::size_t i = 0; i < 3; ++i) {
      s_.wrench.force_N[i] = raw.force_N[i] - bias_.force_N[i];
      s_.wrench.torque_Nm[i] = raw.torque_Nm[i] - bias_.torque_Nm[i];
    }
  }
  s_.force = s_.tared ? measured_task_force() : TaskForce{};
  const double a = std::min(1.0, 2.0 * kPi * cfg_.force_filter_hz * cfg_.dt_s);
  for (std::size_t i = 0; i < 3; ++i) s_.force_filtered[i] += a * (s_.force[i] - s_.force_filtered[i]);
}

TaskForce SensingStage::measured_task_force() const noexcept {
  if (cfg_.model == DeviceModel::kSpindle) {
    // Task force f with G^T f = M (the handle torque in the base frame).
    const Vec3 M(s_.wrench.torque_Nm[0], s_.wrench.torque_Nm[1], s_.wrench.torque_Nm[2]);
    const Eigen::FullPivLU<Mat3> lu(s_.task.G.transpose());
    if (!lu.isInvertible()) return TaskForce{};
    return TaskForce::from(lu.solve(M));
  }
  return TaskForce(s_.wrench.force_N[0], s_.wrench.force_N[1], s_.wrench.force_N[2]);
}

JointPositions SensingStage::change_offsets(const JointPositions& offsets, std::uint32_t version) noexcept {
  const JointPositions d = offsets - offsets_;
  s_.theta += d;
  for (auto& h : history_) h += d;
  offsets_ = offsets;
  calibration_version_ = version;
  return d;
}

}  // namespace rehab::control
