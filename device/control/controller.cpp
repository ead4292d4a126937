#include "device/control/controller.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include <Eigen/Geometry>

#include "device/core/clock.hpp"

namespace rehab::control {
namespace {

SensingConfig sensing_config(const ControlConfig& c) {
  SensingConfig s;
  s.model = c.model;
  s.dt_s = 1.0 / c.rate_hz;
  s.tare_s = c.tare_s;
  s.force_filter_hz = c.force_filter_hz;
  return s;
}

MotionLimits motion_limits(const ControlConfig& c) {
  MotionLimits l;
  l.rom_margin_si = c.rom_margin_si;
  for (std::size_t i = 0; i < 3; ++i) l.max_joint_velocity[i] = c.safety.joints[i].max_velocity_si;
  return l;
}

OutputConfig output_config(const ControlConfig& c) {
  OutputConfig o;
  o.model = c.model;
  o.command_mode = c.command_mode;
  o.kp = c.kp;
  o.kd = c.kd;
  o.coulomb_ff = JointEfforts(c.coulomb_ff);
  o.gravity_ff = JointEfforts(c.gravity_ff);
  o.viscous_ff = c.viscous_ff;
  o.transparency_coulomb_fraction = c.transparency_coulomb_fraction;
  o.blend_s = c.blend_s;
  o.stop.model = c.model;
  o.stop.decel_si = c.stop_decel_si;
  o.stop.brake = c.brake;
  o.stop.retreat_speed_si = c.retreat_speed_si;
  o.stop.retreat_accel_si = c.approach_accel_si;
  o.stop.joints = c.safety.joints;
  return o;
}

}  // namespace

DeviceController::DeviceController(hardware::HardwareSystem& hw, std::unique_ptr<TaskModel> model,
                                   const ControlConfig& cfg, ControllerLink& link)
    : hw_(hw),
      model_(std::move(model)),
      cfg_(cfg),
      link_(link),
      dt_(1.0 / cfg.rate_hz),
      sensing_(sensing_config(cfg)),
      limits_(motion_limits(cfg)),
      ctx_{sensing_.state(), *model_, sup_, limits_, cfg.model, 1.0 / cfg.rate_hz},
      modes_(ModeSetup{cfg_}),
      output_(output_config(cfg)),
      seq_(*this) {
  sup_.configure(cfg_.safety);
  state_decimation_ = static_cast<std::uint32_t>(std::max(1.0, std::round(cfg_.rate_hz / cfg_.state_rate_hz)));
}

DeviceController::~DeviceController() = default;

Status DeviceController::prepare() {
  if (hw_.lifecycle_state() == hardware::LifecycleState::kUnconfigured) {
    if (auto s = hw_.configure(); !s) return s;
  }
  if (hw_.lifecycle_state() == hardware::LifecycleState::kInactive) {
    if (auto s = hw_.activate(); !s) return s;
  }
  if (hw_.lifecycle_state() != hardware::LifecycleState::kActive)
    return error("hardware is not active (state " + std::string(hardware::to_string(hw_.lifecycle_state())) + ")");
  if (auto s = sensing_.prepare(hw_, *model_); !s) return s;
  if (cfg_.command_mode == hardware::CommandMode::kPosition &&
      (hw_.info().command_modes & hardware::mode_bit(hardware::CommandMode::kPosition)) == 0)
    return error("the hardware does not support position commands (control.command_mode)");
  if ((hw_.info().command_modes & hardware::mode_bit(hardware::CommandMode::kEffort)) == 0 &&
      cfg_.command_mode == hardware::CommandMode::kEffort)
    return error("the hardware does not support effort commands (set control.command_mode = \"position\")");
  JointEfforts max_effort;
  for (std::size_t i = 0; i < 3; ++i) max_effort[i] = hw_.info().joints[i].limits.max_effort_si;
  output_.set_effort_limits(max_effort);
  switch_mode(Mode::kIdle, nullptr, false);
  return {};
}

// ---------------------------------------------------------------- to the non-RT side

void DeviceController::emit(const FaultRecord& r) noexcept { (void)link_.faults.try_push(r); }

void DeviceController::retire_plan(const Plan* p) noexcept { (void)link_.retired.try_push(p); }

void DeviceController::emit_session_event(SessionEventRecord& e) noexcept {
  e.event_sequence = ++session_seq_;
  e.stamp_mono_ns = now_ns_;
  e.stamp_utc_ns = utc_ns();
  e.mode = mode_;
  e.state_sequence_number = state_seq_;
  (void)link_.sessions.try_push(e);
}

void DeviceController::ack(const ControlRequest& r, CommandAck::Reason why, FaultCode f) noexcept {
  CommandAck a;
  a.command_sequence = r.command_sequence;
  a.command = r.command;
  a.accepted = why == CommandAck::Reason::kNone;
  a.reason = why;
  a.blocking_fault = f;
  if (!a.accepted) ++commands_refused_;
  (void)link_.acks.try_push(a);
}

SafetyInputs DeviceController::safety_inputs(std::int64_t now) const noexcept {
  const SensedState& s = sensing_.state();
  SafetyInputs in;
  in.now_ns = now;
  in.dt_s = dt_;
  in.theta = &s.theta.axes();
  in.theta_dot = &s.theta_dot.axes();
  in.task = &s.task;
  in.fk_ok = s.fk_ok;
  in.fk_value = s.fk_value;
  in.wrench = &s.wrench;
  in.wrench_valid = s.tared && hw_.has_ft_sensor();
  in.hw_ok = hw_ok_;
  in.hw_fault = hw_fault_;
  in.overrun_streak = overrun_streak_;
  in.last_heartbeat_ns = link_.last_heartbeat_ns.load(std::memory_order_relaxed);
  in.last_command_ns = link_.last_command_ns.load(std::memory_order_relaxed);
  in.exercise_mode = exercise_;
  in.in_session = seq_.in_session();
  in.device_is_spindle = cfg_.model == DeviceModel::kSpindle;
  return in;
}

// ---------------------------------------------------------------- modes

void DeviceController::switch_mode(Mode m, const PreparedBlock* block, bool blend) noexcept {
  if (active_) active_->exit();
  mode_ = m;
  exercise_ = is_exercise(m);
  t_mode_ = 0.0;
  sp_.reset_to(sensing_.state());
  active_ = modes_.get(m);
  if (active_) active_->enter(ctx_, block, sp_);
  if (blend) {
    output_.request_blend();
  } else {
    output_.cancel_blend();
  }
}

void DeviceController::enter_mode(Mode m, const PreparedBlock* block) noexcept {
  if (sup_.stopped()) return;  // the stop generator owns the output until re-arm
  switch_mode(m, block, true);
}

void DeviceController::enter_stop(bool emergency) noexcept {
  if (mode_ == Mode::kProtectiveStop) {
    if (emergency) output_.stop().escalate();
    return;
  }
  if (active_) active_->exit();
  active_ = nullptr;
  mode_ = Mode::kProtectiveStop;
  exercise_ = false;
  t_mode_ = 0.0;
  output_.stop().enter(sensing_.state(), emergency, now_ns_, sp_);
  output_.cancel_blend();
  // The session: an emergency stop aborts it, a protective stop pauses it.
  seq_.on_stop(emergency, sup_.active_fault());
}

void DeviceController::update_mode(double dt) noexcept {
  if (mode_ == Mode::kProtectiveStop) {
    output_.stop().update(ctx_, sensing_, sp_, dt);
  } else if (active_ != nullptr) {
    const ModeEvents ev = active_->update(ctx_, sp_);
    if (ev.run_started) seq_.restart_tracking();
    if (ev.blend) output_.request_blend();
    if (ev.repetitions) seq_.count_repetitions(ev.repetitions);
    if (ev.unreachable)
      sup_.raise(FaultCode::kRangeOfMotion, hardware::kNoAxis, ev.unreachable_value, 0.0, now_ns_, *this, 1);
  }
  // The reference may have raised a fault (unreachable): stop now.
  if (sup_.stopped() && mode_ != Mode::kProtectiveStop) {
    enter_stop(sup_.emergency());
    output_.stop().update(ctx_, sensing_, sp_, dt);
  }
  seq_.observe(sensing_.state(), sp_);
  t_mode_ += dt;
}

// ---------------------------------------------------------------- requests

void DeviceController::handle_request(const ControlRequest& r) noexcept {
  switch (r.kind) {
    case ControlRequest::Kind::kCommand:
      handle_command(r);
      return;
    case ControlRequest::Kind::kSetPrescription:
      sup_.set_patient_limits(r.plan ? r.plan->limits : SafetyLimits{});
      seq_.set_prescription(r.plan);
      ack(r, CommandAck::Reason::kNone);
      return;
    case ControlRequest::Kind::kCalibration:
      apply_calibration(r);
      return;
  }
}

void DeviceController::apply_calibration(const ControlRequest& r) noexcept {
  if (seq_.block_active() || exercise_) {
    ack(r, CommandAck::Reason::kBusy);
    return;
  }
  // Same encoder reading, new joint value: shift every joint-space reference
  // by the change so the servo error (and the torque) stays.
  const JointPositions d = sensing_.change_offsets(JointPositions(r.offsets), r.calibration_version);
  sp_.theta_ref += d;
  if (mode_ == Mode::kProtectiveStop) {
    output_.stop().shift_joints(d);
  } else if (active_ != nullptr) {
    active_->shift_joints(d);
  }
  sup_.skip_jump_check_once();
  ack(r, CommandAck::Reason::kNone);
}

void DeviceController::handle_command(const ControlRequest& r) noexcept {
  using Reason = CommandAck::Reason;
  switch (r.command) {
    case CommandKind::kNone:
    case CommandKind::kHeartbeat:
    case CommandKind::kAcceptCalibration:
    case CommandKind::kRollbackCalibration:
      return;
    case CommandKind::kEmergencyStop:
      sup_.command_stop(FaultCode::kEmergencyStop, now_ns_, *this);
      enter_stop(true);
      ack(r, Reason::kNone);
      return;
    case CommandKind::kProtectiveStop:
      sup_.command_stop(FaultCode::kProtectiveStopCommanded, now_ns_, *this);
      enter_stop(false);
      ack(r, Reason::kNone);
      return;
    case CommandKind::kRearm: {
      if (!sup_.stopped()) {
        ack(r, Reason::kNone);
        return;
      }
      // Drive faults latched in the hardware (CiA 402 fault state) are reset
      // here, on the operator's re-arm, if their cause is gone.
      if (!hw_ok_ && hw_.reset_faults()) hw_ok_ = true;
      const FaultCode f = sup_.try_rearm(safety_inputs(now_ns_), now_ns_, *this);
      if (f != FaultCode::kNone) {
        ack(r, Reason::kCauseStillPresent, f);
        return;
      }
      switch_mode(Mode::kHold, nullptr, true);
      ack(r, Reason::kNone);
      return;
    }
    default:
      break;
  }
  // STOP_SESSION is allowed while stopped: it ends the (paused) session.
  if (sup_.stopped() && r.command != CommandKind::kStopSession) {
    ack(r, Reason::kNotArmed, sup_.active_fault());
    return;
  }
  switch (r.command) {
    case CommandKind::kStartSession: ack(r, seq_.start(r.session_number)); return;
    case CommandKind::kPause: ack(r, seq_.pause()); return;
    case CommandKind::kResume: ack(r, seq_.resume()); return;
    case CommandKind::kStopSession: ack(r, seq_.stop()); return;
    case CommandKind::kSetMode: ack(r, seq_.set_mode(r.plan)); return;
    default: return;
  }
}

// ---------------------------------------------------------------- cycle

void DeviceController::publish(const CycleInfo& ci, std::int64_t utc) noexcept {
  if (cycle_ % state_decimation_ != 0) return;
  if (!link_.publish_state.load(std::memory_order_relaxed)) return;
  const SensedState& m = sensing_.state();
  const TaskState& ts = m.task;
  StateSample s;
  s.sequence_number = ++state_seq_;
  s.cycle = ci.cycle;
  s.stamp_mono_ns = ci.scheduled_ns;
  s.stamp_utc_ns = utc;
  s.joint_position_si = m.theta.axes();
  s.joint_velocity_si = m.theta_dot.axes();
  s.joint_effort_si = output_.command().axes();
  s.joint_reference_si = sp_.theta_ref.axes();
  s.pose_x = ts.pose.x;
  s.pose_y = ts.pose.y;
  s.pose_phi_rad = ts.pose.phi_rad;
  if (cfg_.model == DeviceModel::kSpindle) {
    const Eigen::Quaterniond qn(ts.R);
    s.orientation_wxyz = {qn.w(), qn.x(), qn.y(), qn.z()};
    s.angular_velocity_rad_s = to_axes(ts.omega);
  } else {
    s.position_m = to_axes(ts.position_m);
    s.linear_velocity_m_s = to_axes(ts.velocity_m_s);
  }
  s.reference_task_si = displayed_target();
  s.task_si = ts.q;
  s.force_N = m.wrench.force_N;
  s.torque_Nm = m.wrench.torque_Nm;
  s.mode = mode_;
  s.safety = sup_.status();
  s.active_fault = sup_.active_fault();
  s.session_number = seq_.session_number();
  s.block_index = seq_.block_index();
  s.repetition = seq_.repetition();
  s.tracking_md_si = tracking_md();
  s.tracking_rmsd_si = tracking_rmsd();
  s.condition_number = ts.condition;
  s.fk_residual = ts.fk_residual;
  s.loop_overruns = loop_overruns_;
  s.loop_period_error_ns = last_period_error_ns_;
  s.in_rest = seq_.resting();
  s.paused = seq_.paused();
  s.pushed_mono_ns = mono_ns();
  if (link_.state.try_push(s)) link_.state_ready.notify();
}

// Shutdown: stop the session, hold, come to rest, then torque-free.
void DeviceController::shutdown_step() noexcept {
  if (link_.shutdown_requested.load(std::memory_order_relaxed) && !shutting_down_) {
    shutting_down_ = true;
    t_shutdown_ = 0.0;
    seq_.end_for_shutdown();
    if (mode_ != Mode::kProtectiveStop && mode_ != Mode::kIdle) switch_mode(Mode::kHold, nullptr, true);
  }
  if (!shutting_down_) return;
  t_shutdown_ += dt_;
  if (mode_ != Mode::kIdle) {
    double v = 0.0;
    for (std::size_t i = 0; i < 3; ++i) v = std::max(v, std::abs(sensing_.state().theta_dot[i]));
    if ((t_mode_ > 0.2 && v < 0.01) || t_shutdown_ > 2.0) switch_mode(Mode::kIdle, nullptr, true);
  } else if (t_mode_ >= cfg_.blend_s || t_shutdown_ > 3.0) {
    shutdown_done_ = true;
  }
  // A latched stop (fault, emergency stop) re-enters the stop mode every
  // cycle and never reaches idle: end anyway once the deadline has passed;
  // deactivation then disables the drives with the brakes on.
  if (t_shutdown_ > 3.5) shutdown_done_ = true;
}

bool DeviceController::cycle(const CycleInfo& ci) noexcept {
  now_ns_ = ci.scheduled_ns;
  cycle_ = ci.cycle;
  overrun_streak_ = ci.last_overran ? ci.overrun_streak : 0;
  loop_overruns_ = ci.overruns;
  last_period_error_ns_ = ci.period_error_ns;
  const hardware::Duration period(ci.period_ns > 0 ? ci.period_ns : static_cast<std::int64_t>(dt_ * 1e9));
  const hardware::TimePoint t(now_ns_);

  // 1. Sensing.
  if (const auto rd = sensing_.read(hw_, *model_, t, period); !rd) {
    hw_ok_ = false;
    hw_fault_ = rd.error();
  } else if (hw_.lifecycle_state() == hardware::LifecycleState::kActive) {
    hw_ok_ = true;
  }

  // 2. Safety on the measured state.
  if (sup_.check_state(safety_inputs(now_ns_), *this)) enter_stop(sup_.emergency());
  if (sup_.emergency()) enter_stop(true);

  // 3. Requests, shutdown.
  ControlRequest req;
  for (int k = 0; k < 8 && link_.requests.try_pop(req); ++k) handle_request(req);
  shutdown_step();

  // 4. Session and mode.
  if (!sup_.stopped()) seq_.update(dt_);
  update_mode(dt_);

  // 5. Output: the joint command.
  output_.shape(sp_, sensing_.state(), dt_);
  // 6. Safety on the command; a new fault stops in this same cycle.
  if (sup_.check_command(output_.demand().axes(), dt_, now_ns_, *this) && mode_ != Mode::kProtectiveStop) {
    enter_stop(sup_.emergency());
    update_mode(0.0);
    output_.shape(sp_, sensing_.state(), 0.0);
  }
  if (mode_ == Mode::kProtectiveStop) output_.stop().observe_rest(sensing_.state(), now_ns_);
  output_.fill(hw_.command(), sp_, sensing_.state(), sensing_.offsets());
  if (auto wr = hw_.write(t, period); !wr) {
    hw_ok_ = false;
    hw_fault_ = wr.error();
  }

  // 7. To the non-RT side.
  publish(ci, utc_ns());
  return !shutdown_done_;
}

std::string_view to_string(CommandAck::Reason r) noexcept {
  switch (r) {
    case CommandAck::Reason::kNone: return "no reason";
    case CommandAck::Reason::kNotArmed: return "a stop is active: re-arm first";
    case CommandAck::Reason::kCauseStillPresent: return "the fault's cause has not cleared";
    case CommandAck::Reason::kNoPrescription: return "no accepted prescription";
    case CommandAck::Reason::kNoSession: return "no session";
    case CommandAck::Reason::kBusy: return "the device is moving";
    case CommandAck::Reason::kBadRequest: return "bad request";
  }
  return "unknown reason";
}

}  // namespace rehab::control
