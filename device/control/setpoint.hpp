#pragma once
// The setpoint: what the active mode (or the stop generator) asks of the
// output stage each cycle. It persists across cycles; a mode's update()
// changes what it owns and leaves the rest as it was.
//
// Real-time safety: a fixed-size value type.
#include "device/control/sensing.hpp"
#include "device/control/values.hpp"

namespace rehab::control {

struct Setpoint {
  // Joint servo: PD + feed-forward to theta_ref on the axes of servo_axis.
  // servo = false: a transparent mode; the axes of servo_axis are held
  // where the mode began (braked axes), the others are friction-compensated.
  bool servo = true;
  AxisMask servo_axis{true, true, true};
  JointPositions theta_ref;
  JointVelocities theta_dot_ref;
  // Gravity feed-forward on the axes outside servo_axis (false: torque-free,
  // as in idle and after an emergency stop).
  bool free_axes_powered = true;
  // Task-space reference (tracked and/or shown) and the guide (the motion a
  // cooperative mode shows the patient to imitate).
  TaskPose q_ref;
  TaskVelocity qd_ref;
  bool has_task_ref = false;
  TaskPose guide;
  bool has_guide = false;
  bool track_metrics = false;  // MD / RMSD against the guide, else the reference
  // Task force added through J_task^T (assistance).
  TaskForce force;

  // What the patient display shows: the guide, else the reference, else the
  // measured pose.
  const TaskPose& displayed_target(const SensedState& s) const noexcept {
    return has_guide ? guide : has_task_ref ? q_ref : s.q;
  }
  // The state every mode starts from: the servo on all axes at the measured
  // joint state, the reference at the measured pose, nothing shown.
  void reset_to(const SensedState& s) noexcept {
    servo = true;
    servo_axis = {true, true, true};
    theta_ref = s.theta;
    theta_dot_ref = s.theta_dot;
    free_axes_powered = true;
    q_ref = s.q;
    qd_ref = s.qd;
    has_task_ref = false;
    has_guide = false;
    track_metrics = false;
    force = TaskForce{};
  }
};

}  // namespace rehab::control
