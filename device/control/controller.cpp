#include "device/control/controller.hpp"

#include <algorithm>
#include <cmath>

#include <Eigen/LU>

#include "device/core/clock.hpp"
#include "device/core/units.hpp"

namespace rehab::control {
namespace {

double sgn(double v) { return v > 0.0 ? 1.0 : (v < 0.0 ? -1.0 : 0.0); }

// exp([[A, b], [0, 0]] dt) for the 2x2 system of one admittance axis, by
// scaling and squaring of a Taylor series (fixed size, no allocation).
void zoh(double M, double B, double K, double dt, std::array<double, 4>& phi, std::array<double, 2>& gamma) {
  Eigen::Matrix3d X = Eigen::Matrix3d::Zero();
  X(0, 1) = 1.0;
  X(1, 0) = -K / M;
  X(1, 1) = -B / M;
  X(1, 2) = 1.0 / M;
  X *= dt;
  int s = 0;
  double n = X.cwiseAbs().rowwise().sum().maxCoeff();
  while (n > 0.25 && s < 30) {
    X *= 0.5;
    n *= 0.5;
    ++s;
  }
  Eigen::Matrix3d E = Eigen::Matrix3d::Identity(), term = Eigen::Matrix3d::Identity();
  for (int k = 1; k <= 14; ++k) {
    term = term * X / static_cast<double>(k);
    E += term;
  }
  for (int k = 0; k < s; ++k) E = E * E;
  phi = {E(0, 0), E(0, 1), E(1, 0), E(1, 1)};
  gamma = {E(0, 2), E(1, 2)};
}

constexpr std::array<double, 3> kVelScaleSpindle{0.05, 0.05, 0.05};
constexpr std::array<double, 3> kVelScaleUlrr{0.02, 0.02, 0.002};

}  // namespace

std::string_view to_string(Mode m) noexcept {
  switch (m) {
    case Mode::kIdle: return "idle";
    case Mode::kHold: return "hold";
    case Mode::kPassive: return "passive";
    case Mode::kSpring: return "spring";
    case Mode::kAdmittance: return "admittance";
    case Mode::kAssist: return "assist";
    case Mode::kRom: return "rom";
    case Mode::kProtectiveStop: return "protective_stop";
  }
  return "idle";
}

// ---------------------------------------------------------------- config

ControlConfig default_control_config(DeviceModel m, const hardware::HardwareInfo& info) {
  ControlConfig c;
  c.model = m;
  auto& s = c.safety;
  for (std::size_t i = 0; i < 3; ++i) {
    const auto& jl = info.joints[i].limits;
    auto& sj = s.joints[i];
    // Software range a little inside the mechanical stops.
    const double margin = info.joints[i].kind == hardware::JointKind::kPrismatic ? 0.002 : deg_to_rad(5.0);
    sj.position_min_si = std::isfinite(jl.position_min_si) ? jl.position_min_si + margin : -1e9;
    sj.position_max_si = std::isfinite(jl.position_max_si) ? jl.position_max_si - margin : 1e9;
    sj.max_velocity_si = std::isfinite(jl.max_velocity_si) ? jl.max_velocity_si : 1e9;
    // A sustained demand above 80 % of the drive's peak is a torque fault.
    sj.max_effort_si = std::isfinite(jl.max_effort_si) ? 0.8 * jl.max_effort_si : 1e9;
  }
  if (m == DeviceModel::kSpindle) {
    c.kp = {40.0, 40.0, 40.0};
    c.kd = {0.5, 0.5, 0.5};
    c.coulomb_ff = {0.05, 0.05, 0.05};
    c.viscous_ff = {0.002, 0.002, 0.002};
    c.stop_decel_si = {150.0, 150.0, 150.0};
    c.hold_decel_si = 5.0;
    c.assist_kp = {8.0, 8.0, 8.0};
    c.assist_kd = {0.2, 0.2, 0.2};
    c.spring_stiffness = {1.0, 1.0, 1.0};
    c.admittance = adl_object_preset(AdlTask::kNone);
    c.spring_max_speed_si = 2.0;
    c.spring_max_accel_si = 20.0;
    c.approach_speed_si = 0.5;
    c.approach_accel_si = 2.0;
    c.retreat_speed_si = 0.2;
    c.rom_margin_si = 0.02;
    for (auto& r : s.device_rom) r = AxisRange{deg_to_rad(-90.0), deg_to_rad(90.0)};  // paper: -90..90 deg per axis
    s.max_handle_torque_Nm = 5.0;   // ATI Mini45 torque range
    s.max_handle_force_N = 100.0;
    s.singularity_margin = kin::kDefaultSingularityMargin;
    s.max_pose_step_si = 0.05;
  } else {
    c.kp = {800.0, 800.0, 2.0e6};
    c.kd = {20.0, 20.0, 4.0e4};
    c.coulomb_ff = {1.2, 1.2, 20.0};
    c.viscous_ff = {0.5, 0.5, 200.0};
    c.gravity_ff = {0.0, 0.0, 10.0 * 9.81};
    c.brake = {false, false, true};
    c.stop_decel_si = {20.0, 20.0, 0.5};
    c.hold_decel_si = 1.0;
    c.assist_kp = {300.0, 300.0, 300.0};
    c.assist_kd = {15.0, 15.0, 15.0};
    c.spring_stiffness = {20.0, 20.0, 20.0};  // ULRR eq. 13, K = 0.02 N/mm
    c.spring_max_speed_si = 0.25;
    c.spring_max_accel_si = 2.0;
    c.admittance.inertia = {2.0, 2.0, 10.0};
    c.admittance.damping = {20.0, 20.0, 400.0};
    c.admittance.stiffness = {0.0, 0.0, 2000.0};
    c.admittance.object_axis = {true, true, false};
    c.approach_speed_si = 0.1;  // the paper's path speed
    c.approach_accel_si = 0.5;
    c.retreat_speed_si = 0.02;
    c.rom_margin_si = 0.005;
    s.device_rom = {AxisRange{-0.30, 0.30}, AxisRange{0.10, 0.60}, AxisRange{0.0, 0.30}};
    s.max_handle_force_N = 60.0;
    s.max_handle_torque_Nm = 0.0;
    s.singularity_margin = 0.1;  // kin::UlrrLimits default
    s.max_pose_step_si = 0.01;
  }
  return c;
}

Result<ControlConfig> read_control_config(DeviceModel m, const hardware::HardwareInfo& info,
                                          hardware::ConfigFile& file) {
  ControlConfig c = default_control_config(m, info);
  auto s = file.section("control");
  c.rate_hz = s.number("rate_hz", c.rate_hz, 10.0, 10000.0);
  c.state_rate_hz = s.number("state_rate_hz", c.state_rate_hz, 0.1, 10000.0);
  const std::string mode = s.choice("command_mode", "effort", {"effort", "position"});
  c.command_mode = mode == "position" ? hardware::CommandMode::kPosition : hardware::CommandMode::kEffort;
  c.kp = s.triple("kp", c.kp, 0.0, 1e9);
  c.kd = s.triple("kd", c.kd, 0.0, 1e9);
  c.coulomb_ff = s.triple("coulomb_ff", c.coulomb_ff, 0.0, 1e5);
  c.viscous_ff = s.triple("viscous_ff", c.viscous_ff, 0.0, 1e6);
  c.gravity_ff = s.triple("gravity_ff", c.gravity_ff, -1e5, 1e5);
  c.blend_s = s.number("blend_s", c.blend_s, 0.0, 5.0);
  c.approach_speed_si = s.number("approach_speed", c.approach_speed_si, 1e-4, 10.0);
  c.approach_accel_si = s.number("approach_accel", c.approach_accel_si, 1e-4, 100.0);
  c.retreat_speed_si = s.number("retreat_speed", c.retreat_speed_si, 1e-4, 10.0);
  c.rom_margin_si = s.number("rom_margin", c.rom_margin_si, 0.0, 1.0);
  c.stop_decel_si = s.triple("stop_decel", c.stop_decel_si, 1e-3, 1e5);
  c.hold_decel_si = s.number("hold_decel", c.hold_decel_si, 1e-3, 1e5);
  c.assist_kp = s.triple("assist_kp", c.assist_kp, 0.0, 1e7);
  c.assist_kd = s.triple("assist_kd", c.assist_kd, 0.0, 1e6);
  c.spring_stiffness = s.triple("spring_stiffness", c.spring_stiffness, 1e-6, 1e7);
  c.force_filter_hz = s.number("force_filter_hz", c.force_filter_hz, 0.1, 1000.0);
  c.spring_lag_s = s.number("spring_lag_s", c.spring_lag_s, 1e-3, 10.0);
  c.spring_max_speed_si = s.number("spring_max_speed", c.spring_max_speed_si, 1e-4, 10.0);
  c.spring_max_accel_si = s.number("spring_max_accel", c.spring_max_accel_si, 1e-3, 1e3);
  c.tare_s = s.number("tare_s", c.tare_s, 0.0, 10.0);
  auto f = file.section("safety");
  auto& sf = c.safety;
  sf.max_handle_force_N = f.number("max_handle_force_N", sf.max_handle_force_N, 0.0, 1e4);
  sf.max_handle_torque_Nm = f.number("max_handle_torque_Nm", sf.max_handle_torque_Nm, 0.0, 1e3);
  sf.torque_persist_s = f.number("torque_persist_s", sf.torque_persist_s, 0.0, 10.0);
  sf.force_persist_s = f.number("force_persist_s", sf.force_persist_s, 0.0, 10.0);
  sf.velocity_persist_s = f.number("velocity_persist_s", sf.velocity_persist_s, 0.0, 10.0);
  sf.singularity_margin = f.number("singularity_margin", sf.singularity_margin, 0.0, 1.0);
  sf.fk_residual_limit = f.number("fk_residual_limit", sf.fk_residual_limit, 1e-14, 1.0);
  sf.max_pose_step_si = f.number("max_pose_step", sf.max_pose_step_si, 1e-6, 10.0);
  const std::string link = f.choice("clinic_link", std::string(to_string(sf.clinic_link)), {"off", "monitor", "required"});
  sf.clinic_link = link == "off" ? ClinicLinkPolicy::kOff
                                 : (link == "required" ? ClinicLinkPolicy::kRequired : ClinicLinkPolicy::kMonitor);
  sf.clinic_deadline_s = f.number("clinic_deadline_s", sf.clinic_deadline_s, 0.01, 3600.0);
  sf.command_deadline_s = f.number("command_deadline_s", sf.command_deadline_s, 0.0, 3600.0);
  sf.overrun_streak_limit = static_cast<std::uint32_t>(f.integer("overrun_streak_limit", sf.overrun_streak_limit, 0, 100000));
  for (std::size_t i = 0; i < 3; ++i) {
    const std::string k = "joint" + std::to_string(i);
    auto js = file.section("safety." + k);
    auto& j = sf.joints[i];
    j.position_min_si = js.number("position_min", j.position_min_si, -1e9, 1e9);
    j.position_max_si = js.number("position_max", j.position_max_si, -1e9, 1e9);
    j.max_velocity_si = js.number("max_velocity", j.max_velocity_si, 1e-6, 1e9);
    j.max_effort_si = js.number("max_effort", j.max_effort_si, 1e-6, 1e9);
    if (!(j.position_min_si < j.position_max_si))
      return error(file.path() + ": [safety." + k + "] position_min must be below position_max");
    auto rs = f.triple("rom_" + std::to_string(i), {sf.device_rom[i].lower_si, sf.device_rom[i].upper_si, 0.0}, -1e3, 1e3);
    sf.device_rom[i] = AxisRange{rs[0], rs[1]};
  }
  if (!file.ok()) return error(file.finish().error().message);
  if (c.state_rate_hz > c.rate_hz) return error(file.path() + ": [control] state_rate_hz must not exceed rate_hz");
  return c;
}

// ---------------------------------------------------------------- controller

DeviceController::DeviceController(hardware::HardwareSystem& hw, std::unique_ptr<TaskModel> model,
                                   const ControlConfig& cfg, ControllerLink& link)
    : hw_(hw), model_(std::move(model)), cfg_(cfg), link_(link) {
  sup_.configure(cfg_.safety);
  dt_ = 1.0 / cfg_.rate_hz;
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
  const auto period = std::chrono::nanoseconds(static_cast<std::int64_t>(std::llround(1e9 * dt_)));
  if (auto r = hw_.read(hardware::TimePoint(mono_ns()), period); !r)
    return error("hardware read failed at start-up: " + std::string(hardware::to_string(r.error().code)));
  const auto& js = hw_.joint_state();
  for (std::size_t i = 0; i < 3; ++i) theta_[i] = js.position_si[i] + offsets_[i];
  if (auto r = model_->reset(theta_); !r) return error("the kinematics found no assembly for the start-up joint angles");
  if (auto r = model_->forward(theta_, Axes{}, ts_); !r)
    return error("forward kinematics failed at start-up");
  if (hw_.info().wrench_tared || !hw_.has_ft_sensor() || cfg_.tare_s <= 0.0) tared_ = true;
  for (auto& h : history_) h = theta_;
  hold_theta_ = theta_;
  theta_ref_ = theta_;
  if (cfg_.command_mode == hardware::CommandMode::kPosition &&
      (hw_.info().command_modes & hardware::mode_bit(hardware::CommandMode::kPosition)) == 0)
    return error("the hardware does not support position commands (control.command_mode)");
  if ((hw_.info().command_modes & hardware::mode_bit(hardware::CommandMode::kEffort)) == 0 &&
      cfg_.command_mode == hardware::CommandMode::kEffort)
    return error("the hardware does not support effort commands (set control.command_mode = \"position\")");
  enter_mode(Mode::kIdle, nullptr, false);
  return {};
}

void DeviceController::emit(const FaultRecord& r) noexcept { (void)link_.faults.try_push(r); }

void DeviceController::retire(const Plan* p) noexcept {
  if (p == nullptr || p == prescription_ || p == adhoc_ || p == running_plan_) return;
  (void)link_.retired.try_push(p);
}

void DeviceController::ack(const ControlRequest& r, bool ok, CommandAck::Reason why, FaultCode f) noexcept {
  CommandAck a;
  a.command_sequence = r.command_sequence;
  a.command = r.command;
  a.accepted = ok;
  a.reason = why;
  a.blocking_fault = f;
  if (!ok) ++commands_refused_;
  (void)link_.acks.try_push(a);
}

void DeviceController::session_event(SessionEventKind k, FaultCode cause) noexcept {
  SessionRecord e;
  e.event_sequence = ++session_seq_;
  e.stamp_mono_ns = now_ns_;
  e.stamp_utc_ns = utc_ns();
  e.kind = k;
  e.session_number = session_;
  e.plan_id = running_plan_ ? running_plan_->id : 0;
  e.block_index = block_;
  e.repetition = reps_;
  e.mode = mode_;
  e.state_sequence_number = state_seq_;
  e.cause = cause;
  e.range_min = rom_min_;
  e.range_max = rom_max_;
  e.tracking_md_si = tracking_md();
  e.tracking_rmsd_si = tracking_rmsd();
  (void)link_.sessions.try_push(e);
}

bool DeviceController::is_exercise(Mode m) const noexcept {
  return m == Mode::kPassive || m == Mode::kSpring || m == Mode::kAdmittance || m == Mode::kAssist || m == Mode::kRom;
}

SafetyInputs DeviceController::safety_inputs(std::int64_t now) const noexcept {
  SafetyInputs in;
  in.now_ns = now;
  in.dt_s = dt_;
  in.theta = &theta_;
  in.theta_dot = &theta_dot_;
  in.task = &ts_;
  in.fk_ok = fk_ok_;
  in.fk_value = fk_value_;
  in.wrench = &wrench_;
  in.wrench_valid = tared_ && hw_.has_ft_sensor();
  in.hw_ok = hw_ok_;
  in.hw_fault = hw_fault_;
  in.overrun_streak = overrun_streak_;
  in.last_heartbeat_ns = link_.last_heartbeat_ns.load(std::memory_order_relaxed);
  in.last_command_ns = link_.last_command_ns.load(std::memory_order_relaxed);
  in.exercise_mode = is_exercise(mode_) || (mode_ == Mode::kProtectiveStop && false);
  in.in_session = session_ != 0;
  in.device_is_spindle = cfg_.model == DeviceModel::kSpindle;
  return in;
}

Axes DeviceController::measured_task_force() const noexcept {
  if (cfg_.model == DeviceModel::kSpindle) {
    // Task force f with G^T f = M (the handle torque in the base frame).
    const Vec3 M(wrench_.torque_Nm[0], wrench_.torque_Nm[1], wrench_.torque_Nm[2]);
    const Eigen::FullPivLU<Mat3> lu(ts_.G.transpose());
    if (!lu.isInvertible()) return Axes{};
    return to_axes(lu.solve(M));
  }
  return Axes{wrench_.force_N[0], wrench_.force_N[1], wrench_.force_N[2]};
}

Axes DeviceController::tracking_md() const noexcept {
  Axes r{};
  if (metric_n_ == 0) return r;
  for (std::size_t i = 0; i < 3; ++i) r[i] = md_sum_[i] / static_cast<double>(metric_n_);
  return r;
}

Axes DeviceController::tracking_rmsd() const noexcept {
  Axes r{};
  if (metric_n_ == 0) return r;
  for (std::size_t i = 0; i < 3; ++i) r[i] = std::sqrt(ms_sum_[i] / static_cast<double>(metric_n_));
  return r;
}

Axes DeviceController::clamp_rom(const Axes& q) const noexcept {
  Axes o = q;
  for (std::size_t i = 0; i < 3; ++i) {
    const AxisRange r = sup_.rom(i);
    if (!r.set()) continue;
    const double lo = r.lower_si + cfg_.rom_margin_si, hi = r.upper_si - cfg_.rom_margin_si;
    if (lo < hi) o[i] = std::clamp(o[i], lo, hi);
  }
  return o;
}

bool DeviceController::reference_to_joints(const Axes& q, const Axes& qd) noexcept {
  auto th = model_->inverse(q, theta_ref_);
  if (!th) {
    sup_.raise(FaultCode::kRangeOfMotion, hardware::kNoAxis, th.error().value, 0.0, now_ns_, *this, 1);
    return false;
  }
  auto rate = model_->inverse_rate(q, qd, *th);
  theta_ref_ = *th;
  theta_dot_ref_ = rate ? *rate : Axes{};
  q_ref_ = q;
  qd_ref_ = qd;
  has_task_ref_ = true;
  return true;
}

void DeviceController::limit_joint_rate(Axes& q, Axes& qd, double dt) noexcept {
  // Scale the step from the previous reference so that no joint needs more
  // than half its velocity limit (near the ULRR's inner workspace a small
  // handle speed is a large joint speed).
  auto th = model_->inverse(q, theta_ref_);
  if (!th) return;  // reference_to_joints() reports it
  double k = 1.0;
  for (std::size_t i = 0; i < 3; ++i) {
    const double rate = std::abs((*th)[i] - theta_ref_[i]) / dt;
    const double lim = 0.5 * cfg_.safety.joints[i].max_velocity_si;
    if (rate > lim) k = std::min(k, lim / rate);
  }
  if (k >= 1.0) return;
  for (std::size_t i = 0; i < 3; ++i) {
    q[i] = q_ref_[i] + (q[i] - q_ref_[i]) * k;
    qd[i] *= k;
  }
}

// ---------------------------------------------------------------- modes

void DeviceController::enter_mode(Mode m, const PreparedBlock* block, bool blend) noexcept {
  mode_ = m;
  block_spec_ = block;
  t_mode_ = 0.0;
  phase_ = 0;
  t_phase_ = 0.0;
  t_rep_ = 0.0;
  t_run_ = 0.0;
  has_task_ref_ = false;
  has_guide_ = false;
  guide_start_ = ts_.q;
  track_metrics_ = false;
  task_force_cmd_ = Axes{};
  servo_axis_ = {true, true, true};
  theta_ref_ = theta_;
  theta_dot_ref_ = theta_dot_;
  q_ref_ = ts_.q;
  qd_ref_ = ts_.qd;
  q_ref_prev_ = ts_.q;
  excursion_high_ = false;
  lap_init_ = false;
  lap_angle_ = 0.0;
  blend_pending_ = blend && cfg_.blend_s > 0.0;
  if (!blend) blend_t_ = 1e9;
  const BlockSpec* spec = block ? &block->spec : nullptr;
  switch (m) {
    case Mode::kIdle:
      servo_ = true;
      servo_axis_ = cfg_.brake;  // only braked axes are held
      theta_dot_ref_ = Axes{};
      break;
    case Mode::kHold: {
      servo_ = true;
      double vmax = 0.0;
      for (double v : theta_dot_) vmax = std::max(vmax, std::abs(v));
      const double T = std::max(0.05, 2.0 * vmax / cfg_.hold_decel_si);
      Axes target;
      for (std::size_t i = 0; i < 3; ++i) target[i] = theta_[i] + 0.5 * theta_dot_[i] * T;
      move_ = QuinticMove::make(theta_, theta_dot_, Axes{}, target, T);
      break;
    }
    case Mode::kPassive:
    case Mode::kAssist: {
      servo_ = true;
      Axes start{};
      if (cfg_.model == DeviceModel::kSpindle) {
        start = model_->home_task();
        if (block) {
          const auto s0 = sample(block->adl, 0.0);
          for (std::size_t i = 0; i < 3; ++i) start[i] += s0.q[i];
        }
      } else {
        start = ts_.q;
        if (block && block->path) {
          const auto p0 = block->path->sample(0.0);
          start[0] = p0.p_m[0];
          start[1] = p0.p_m[1];
        }
      }
      anchor_ = start;
      double d = 0.0;
      for (std::size_t i = 0; i < 3; ++i) d = std::max(d, std::abs(start[i] - ts_.q[i]));
      const double T = QuinticMove::duration_for(d, cfg_.approach_speed_si, cfg_.approach_accel_si, 0.2);
      move_ = QuinticMove::make(ts_.q, ts_.qd, Axes{}, start, T);
      break;
    }
    case Mode::kSpring: {
      servo_ = true;
      for (std::size_t i = 0; i < 3; ++i) {
        double k = cfg_.spring_stiffness[i];
        if (spec) {
          const double b = cfg_.model == DeviceModel::kSpindle ? spec->spring_stiffness_Nm_rad : spec->spring_stiffness_N_m;
          if (b > 0.0) k = b;
        }
        spring_k_[i] = k;
        // The reference starts at the current pose: anchor = q - f / K.
        anchor_[i] = ts_.q[i] - f_filt_[i] / k;
      }
      break;
    }
    case Mode::kAdmittance: {
      servo_ = true;
      adm_ = cfg_.model == DeviceModel::kSpindle ? adl_object_preset(spec ? spec->adl_task : AdlTask::kNone)
                                                 : cfg_.admittance;
      if (spec) {
        const bool sp = cfg_.model == DeviceModel::kSpindle;
        const double I = sp ? spec->admittance_inertia_kgm2 : spec->admittance_mass_kg;
        const double B = sp ? spec->admittance_damping_Nms_rad : spec->admittance_damping_Ns_m;
        const double K = sp ? spec->admittance_stiffness_Nm_rad : spec->admittance_stiffness_N_m;
        for (std::size_t i = 0; i < 3; ++i) {
          if (!adm_.object_axis[i]) continue;
          if (I > 0.0) adm_.inertia[i] = I;
          if (B > 0.0) adm_.damping[i] = B;
          if (K > 0.0) adm_.stiffness[i] = K;
        }
      }
      for (std::size_t i = 0; i < 3; ++i) {
        adm_x_[i] = ts_.q[i];
        adm_v_[i] = ts_.qd[i];
        anchor_[i] = adm_.stiffness[i] > 0.0 ? ts_.q[i] - f_filt_[i] / adm_.stiffness[i] : ts_.q[i];
        zoh(adm_.inertia[i], adm_.damping[i], adm_.stiffness[i], dt_, adm_phi_[i], adm_gamma_[i]);
      }
      break;
    }
    case Mode::kRom:
      servo_ = false;
      servo_axis_ = cfg_.brake;
      anchor_ = ts_.q;
      break;
    case Mode::kProtectiveStop:
      break;
  }
}

void DeviceController::enter_stop(bool emergency) noexcept {
  if (mode_ == Mode::kProtectiveStop) {
    stop_emergency_ = stop_emergency_ || emergency;
    return;
  }
  const bool was_exercising = block_active_ && !paused_ && !resting_;
  mode_ = Mode::kProtectiveStop;
  block_spec_ = nullptr;
  stop_emergency_ = emergency;
  stop_theta0_ = theta_;
  stop_v0_ = theta_dot_;
  stop_T_ = 1e-3;
  for (std::size_t i = 0; i < 3; ++i) stop_T_ = std::max(stop_T_, std::abs(stop_v0_[i]) / cfg_.stop_decel_si[i]);
  stop_retreat_ = false;
  stop_started_ns_ = now_ns_;
  stop_rest_ns_ = 0;
  servo_ = true;
  servo_axis_ = {true, true, true};
  task_force_cmd_ = Axes{};
  has_task_ref_ = false;
  t_mode_ = 0.0;
  phase_ = 0;
  theta_ref_ = theta_;
  theta_dot_ref_ = theta_dot_;
  blend_pending_ = false;
  blend_t_ = 1e9;
  // The session: an emergency stop aborts it, a protective stop pauses it.
  if (session_ != 0 || block_active_) {
    if (emergency) {
      session_event(SessionEventKind::kAbort, sup_.active_fault());
      session_ = 0;
      block_active_ = false;
      paused_ = false;
      resting_ = false;
      const Plan* old = running_plan_;
      running_plan_ = nullptr;
      retire(old);
    } else if (!paused_) {
      paused_ = true;
      if (was_exercising || resting_) session_event(SessionEventKind::kPause, sup_.active_fault());
    }
  }
}

void DeviceController::start_block(std::uint32_t index) noexcept {
  if (running_plan_ == nullptr || index >= running_plan_->blocks.size()) return;
  block_ = index;
  reps_ = 0;
  t_block_ = 0.0;
  resting_ = false;
  paused_ = false;
  block_active_ = true;
  md_sum_ = ms_sum_ = Axes{};
  metric_n_ = 0;
  rom_init_ = false;
  const PreparedBlock& b = running_plan_->blocks[index];
  enter_mode(b.spec.mode, &b, true);
  session_event(SessionEventKind::kBlockStart);
}

void DeviceController::finish_block() noexcept {
  session_event(SessionEventKind::kBlockEnd);
  block_active_ = false;
  const double rest = running_plan_ ? running_plan_->blocks[block_].spec.rest_s : 0.0;
  enter_mode(Mode::kHold, nullptr, true);
  if (session_ == 0) {
    // A single block (SET_MODE) ends in hold.
    const Plan* old = running_plan_;
    running_plan_ = nullptr;
    retire(old);
    return;
  }
  if (rest > 0.0) {
    resting_ = true;
    t_rest_ = 0.0;
    session_event(SessionEventKind::kRestStart);
    return;
  }
  if (block_ + 1 < running_plan_->blocks.size()) {
    start_block(block_ + 1);
  } else {
    session_event(SessionEventKind::kStop);
    session_ = 0;
    const Plan* old = running_plan_;
    running_plan_ = nullptr;
    retire(old);
  }
}

void DeviceController::update_session(double dt) noexcept {
  if (sup_.stopped() || paused_ || running_plan_ == nullptr) return;
  if (resting_) {
    t_rest_ += dt;
    if (t_rest_ >= running_plan_->blocks[block_].spec.rest_s) {
      resting_ = false;
      session_event(SessionEventKind::kRestEnd);
      if (block_ + 1 < running_plan_->blocks.size()) {
        start_block(block_ + 1);
      } else {
        session_event(SessionEventKind::kStop);
        session_ = 0;
        const Plan* old = running_plan_;
        running_plan_ = nullptr;
        retire(old);
      }
    }
    return;
  }
  if (!block_active_) return;
  t_block_ += dt;
  const BlockSpec& s = running_plan_->blocks[block_].spec;
  if (s.repetitions > 0 && reps_ >= s.repetitions) {
    finish_block();
    return;
  }
  if (s.duration_s > 0.0 && t_block_ >= s.duration_s) finish_block();
}

void DeviceController::count_excursion() noexcept {
  if (!block_active_ || block_spec_ == nullptr) return;
  const PreparedBlock& b = *block_spec_;
  if (mode_ == Mode::kSpring && b.spec.trajectory == TrajectoryKind::kCoopCircle) {
    // Laps around the spring's anchor (the cooperative circle's centre).
    const double dx = ts_.q[0] - anchor_[0], dy = ts_.q[1] - anchor_[1];
    if (std::hypot(dx, dy) < 0.3 * std::max(1e-3, b.expected_excursion_si)) return;
    const double a = std::atan2(dy, dx);
    if (!lap_init_) {
      lap_prev_ = a;
      lap_init_ = true;
      return;
    }
    lap_angle_ += std::remainder(a - lap_prev_, 2.0 * kPi);
    lap_prev_ = a;
    if (std::abs(lap_angle_) >= 2.0 * kPi) {
      lap_angle_ -= sgn(lap_angle_) * 2.0 * kPi;
      ++reps_;
      session_event(SessionEventKind::kRepetition);
    }
    return;
  }
  const double E = b.expected_excursion_si;
  if (E <= 0.0) return;
  double d = 0.0;
  if (cfg_.model == DeviceModel::kUlrr) {
    d = std::hypot(ts_.q[0] - anchor_[0], ts_.q[1] - anchor_[1]);
  } else {
    for (std::size_t i = 0; i < 3; ++i) d = std::max(d, std::abs(ts_.q[i] - anchor_[i]));
  }
  if (!excursion_high_ && d > 0.5 * E) excursion_high_ = true;
  if (excursion_high_ && d < 0.2 * E) {
    excursion_high_ = false;
    ++reps_;
    session_event(SessionEventKind::kRepetition);
  }
}

void DeviceController::mode_hold(double dt) noexcept {
  (void)dt;
  const auto s = move_.at(t_mode_);
  theta_ref_ = s.q;
  theta_dot_ref_ = s.qd;
}

void DeviceController::mode_reference_passive(double dt) noexcept {
  // Phase 0: approach to the reference's start; phase 1: the reference.
  if (phase_ == 0) {
    const auto s = move_.at(t_mode_);
    if (!reference_to_joints(s.q, s.qd)) return;
    if (t_mode_ >= move_.duration_s) {
      phase_ = 1;
      t_rep_ = 0.0;
      t_run_ = 0.0;
      md_sum_ = ms_sum_ = Axes{};
      metric_n_ = 0;
      if (mode_ == Mode::kAssist) {
        servo_ = false;
        blend_pending_ = cfg_.blend_s > 0.0;
      }
    }
    return;
  }
  t_rep_ += dt;
  t_run_ += dt;
  const PreparedBlock* b = block_spec_;
  Axes q = anchor_, qd{};
  if (b != nullptr && b->repetition_s > 0.0) {
    (void)sample_block_reference(*b, t_run_, std::min(t_rep_, b->repetition_s), q, qd);
    if (t_rep_ >= b->repetition_s) {
      t_rep_ -= b->repetition_s;
      if (block_active_) {
        ++reps_;
        session_event(SessionEventKind::kRepetition);
      }
    }
  }
  if (mode_ == Mode::kPassive) {
    if (!reference_to_joints(q, qd)) return;
  } else {
    q_ref_ = q;
    qd_ref_ = qd;
    has_task_ref_ = true;
  }
  track_metrics_ = true;
}

bool DeviceController::sample_block_reference(const PreparedBlock& b, double t_run_s, double t_path_s, Axes& q,
                                              Axes& qd) const noexcept {
  if (cfg_.model == DeviceModel::kSpindle) {
    const auto s = sample(b.adl, t_run_s);
    const Axes home = model_->home_task();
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

void DeviceController::update_guide(double dt) noexcept {
  const PreparedBlock* b = block_spec_;
  if (b == nullptr || b->repetition_s <= 0.0) return;
  t_run_ += dt;
  Axes target{0.0, 0.0, ts_.q[2]}, rate{};
  if (!sample_block_reference(*b, t_run_, std::fmod(t_run_, b->repetition_s), target, rate)) return;
  // Blend from where the handle was when the mode began (smoothstep over
  // kGuideBlendS): a guide that jumps makes a cooperating patient jerk.
  constexpr double kGuideBlendS = 2.0;
  const double w = std::min(1.0, t_run_ / kGuideBlendS), sw = w * w * (3.0 - 2.0 * w);
  for (std::size_t i = 0; i < 3; ++i) guide_[i] = guide_start_[i] + sw * (target[i] - guide_start_[i]);
  has_guide_ = true;
}

void DeviceController::mode_spring(double dt) noexcept {
  // x_d = anchor + f / K (ULRR eq. 13). The reference approaches x_d with a
  // first-order lag spring_lag_s, its speed and acceleration limited, so a
  // sudden push never asks the servo for a jump (the paper's drives
  // interpolate linearly between positions for the same reason).
  Axes q, qd;
  const Axes xd = clamp_rom([&] {
    Axes x;
    for (std::size_t i = 0; i < 3; ++i) x[i] = anchor_[i] + f_filt_[i] / spring_k_[i];
    return x;
  }());
  for (std::size_t i = 0; i < 3; ++i) {
    double v = (xd[i] - q_ref_[i]) / cfg_.spring_lag_s;
    v = std::clamp(v, -cfg_.spring_max_speed_si, cfg_.spring_max_speed_si);
    const double dv = cfg_.spring_max_accel_si * dt;
    v = std::clamp(v, qd_ref_[i] - dv, qd_ref_[i] + dv);
    q[i] = q_ref_[i] + v * dt;
    qd[i] = v;
  }
  limit_joint_rate(q, qd, dt);
  if (!reference_to_joints(q, qd)) return;
  update_guide(dt);
  track_metrics_ = true;
  count_excursion();
}

void DeviceController::mode_admittance(double dt) noexcept {
  Axes q, qd;
  for (std::size_t i = 0; i < 3; ++i) {
    // Deviation from the equilibrium: y = x - x_eq; y' = Phi y + Gamma f.
    const double y = adm_x_[i] - anchor_[i], v = adm_v_[i];
    const auto& P = adm_phi_[i];
    const auto& G = adm_gamma_[i];
    const double u = f_filt_[i];
    double y1 = P[0] * y + P[1] * v + G[0] * u;
    double v1 = P[2] * y + P[3] * v + G[1] * u;
    double x1 = anchor_[i] + y1;
    // ROM as virtual walls.
    const AxisRange r = sup_.rom(i);
    if (r.set()) {
      const double lo = r.lower_si + cfg_.rom_margin_si, hi = r.upper_si - cfg_.rom_margin_si;
      if (lo < hi) {
        if (x1 < lo) {
          x1 = lo;
          v1 = std::max(0.0, v1);
        } else if (x1 > hi) {
          x1 = hi;
          v1 = std::min(0.0, v1);
        }
      }
    }
    q[i] = x1;
    qd[i] = v1;
  }
  limit_joint_rate(q, qd, dt);
  adm_x_ = q;
  adm_v_ = qd;
  if (!reference_to_joints(q, qd)) return;
  update_guide(dt);
  track_metrics_ = true;
  count_excursion();
}

void DeviceController::mode_assist(double dt) noexcept {
  mode_reference_passive(dt);
  if (phase_ == 0) return;
  // Assist only when the patient lags the reference beyond the deadband.
  const BlockSpec* s = block_spec_ ? &block_spec_->spec : nullptr;
  const double gain = s ? std::clamp(s->assist_gain, 0.0, 1.0) : 0.5;
  const double db = s ? std::max(0.0, s->assist_deadband_si) : 0.0;
  Vec3 e = to_vec(q_ref_) - to_vec(ts_.q);
  const Vec3 vr = to_vec(qd_ref_);
  const double vn = vr.norm();
  if (vn > 1e-9) {
    // Ahead of the reference along the path: no pull back.
    const Vec3 t = vr / vn;
    const double along = e.dot(t);
    if (along < 0.0) e -= along * t;
  }
  const double d = e.norm();
  Axes f{};
  if (d > db && d > 1e-12) {
    const double excess = d - db;
    // Ramp the damping in with the excess so the force is continuous at the deadband.
    const double w = db > 0.0 ? std::min(1.0, excess / db) : 1.0;
    for (std::size_t i = 0; i < 3; ++i)
      f[i] = gain * (cfg_.assist_kp[i] * excess * e[static_cast<int>(i)] / d +
                     w * cfg_.assist_kd[i] * (qd_ref_[i] - ts_.qd[i]));
  }
  task_force_cmd_ = f;
}

void DeviceController::mode_stop(double dt) noexcept {
  (void)dt;
  const double t = t_mode_;
  if (phase_ == 0) {
    if (t < stop_T_) {
      for (std::size_t i = 0; i < 3; ++i) {
        const double a = stop_v0_[i] / stop_T_;
        theta_ref_[i] = stop_theta0_[i] + stop_v0_[i] * t - 0.5 * a * t * t;
        theta_dot_ref_[i] = stop_v0_[i] - a * t;
      }
      return;
    }
    for (std::size_t i = 0; i < 3; ++i) {
      hold_theta_[i] = stop_theta0_[i] + 0.5 * stop_v0_[i] * stop_T_;
      theta_ref_[i] = hold_theta_[i];
      theta_dot_ref_[i] = 0.0;
    }
    phase_ = 1;
    t_phase_ = t;
    // Position-type faults: retreat slowly into the allowed range so the cause can clear.
    Axes target = hold_theta_;
    bool retreat = false;
    if (sup_.latched(FaultCode::kJointPositionLimit)) {
      for (std::size_t i = 0; i < 3; ++i) {
        const auto& j = cfg_.safety.joints[i];
        const double m = std::min(0.05 * (j.position_max_si - j.position_min_si), deg_to_rad(3.0));
        target[i] = std::clamp(target[i], j.position_min_si + m, j.position_max_si - m);
      }
      retreat = true;
    }
    if (sup_.latched(FaultCode::kSingularity)) {
      target = history_[(history_head_ + kHistory - 300) % kHistory];  // 0.3 s before, at 1 kHz
      retreat = true;
    }
    if (sup_.latched(FaultCode::kRangeOfMotion) && fk_ok_) {
      const Axes q = clamp_rom(ts_.q);
      if (auto th = model_->inverse(q, target); th) target = *th;
      retreat = true;
    }
    if (retreat) {
      double d = 0.0;
      for (std::size_t i = 0; i < 3; ++i) d = std::max(d, std::abs(target[i] - hold_theta_[i]));
      const double T = QuinticMove::duration_for(d, cfg_.retreat_speed_si, cfg_.approach_accel_si, 0.2);
      move_ = QuinticMove::make(hold_theta_, Axes{}, Axes{}, target, T);
      stop_retreat_ = true;
    }
  }
  if (phase_ == 1 && stop_retreat_) {
    const auto s = move_.at(t - t_phase_);
    theta_ref_ = s.q;
    theta_dot_ref_ = s.qd;
  }
  if (stop_emergency_ && t >= stop_T_) servo_axis_ = cfg_.brake;  // Category 1: torque off after the stop
}

void DeviceController::update_mode(double dt) noexcept {
  switch (mode_) {
    case Mode::kIdle:
      theta_dot_ref_ = Axes{};
      break;
    case Mode::kHold: mode_hold(dt); break;
    case Mode::kPassive: mode_reference_passive(dt); break;
    case Mode::kAssist: mode_assist(dt); break;
    case Mode::kSpring: mode_spring(dt); break;
    case Mode::kAdmittance: mode_admittance(dt); break;
    case Mode::kRom:
      count_excursion();
      break;
    case Mode::kProtectiveStop: mode_stop(dt); break;
  }
  // The reference may have raised a fault (unreachable): stop now.
  if (sup_.stopped() && mode_ != Mode::kProtectiveStop) {
    enter_stop(sup_.emergency());
    mode_stop(dt);
  }
  if (block_active_ && fk_ok_) {
    if (!rom_init_) {
      rom_min_ = rom_max_ = ts_.q;
      rom_init_ = true;
    }
    for (std::size_t i = 0; i < 3; ++i) {
      rom_min_[i] = std::min(rom_min_[i], ts_.q[i]);
      rom_max_[i] = std::max(rom_max_[i], ts_.q[i]);
    }
  }
  if (track_metrics_ && has_task_ref_ && block_active_) {
    for (std::size_t i = 0; i < 3; ++i) {
      // Against the guide where there is one: how closely the patient imitates the task.
      double e = (has_guide_ ? guide_[i] : q_ref_[i]) - ts_.q[i];
      md_sum_[i] += std::abs(e);
      ms_sum_[i] += e * e;
    }
    ++metric_n_;
  }
  t_mode_ += dt;
}

void DeviceController::compute_effort(double dt) noexcept {
  const auto& vs = cfg_.model == DeviceModel::kSpindle ? kVelScaleSpindle : kVelScaleUlrr;
  const bool transparent = !servo_ && (mode_ == Mode::kRom || mode_ == Mode::kAssist);
  Axes tau{};
  for (std::size_t i = 0; i < 3; ++i) {
    if (servo_ && servo_axis_[i]) {
      tau[i] = cfg_.kp[i] * (theta_ref_[i] - theta_[i]) + cfg_.kd[i] * (theta_dot_ref_[i] - theta_dot_[i]) +
               cfg_.coulomb_ff[i] * std::tanh(theta_dot_ref_[i] / vs[i]) + cfg_.viscous_ff[i] * theta_dot_ref_[i];
    } else if (!servo_ && servo_axis_[i]) {
      // Braked axis in a transparent mode: hold where the mode began.
      tau[i] = cfg_.kp[i] * (theta_ref_[i] - theta_[i]) - cfg_.kd[i] * theta_dot_[i];
    } else if (transparent) {
      tau[i] = cfg_.transparency_coulomb_fraction * cfg_.coulomb_ff[i] * std::tanh(theta_dot_[i] / vs[i]);
    }
    const bool powered = servo_axis_[i] || mode_ != Mode::kIdle;
    const bool estop_off = mode_ == Mode::kProtectiveStop && stop_emergency_ && t_mode_ >= stop_T_ && !servo_axis_[i];
    if (powered && !estop_off) tau[i] += cfg_.gravity_ff[i];
  }
  if (task_force_cmd_[0] != 0.0 || task_force_cmd_[1] != 0.0 || task_force_cmd_[2] != 0.0) {
    const Vec3 t = ts_.J_task.transpose() * to_vec(task_force_cmd_);
    for (std::size_t i = 0; i < 3; ++i) tau[i] += t[static_cast<int>(i)];
  }
  if (blend_pending_) {
    for (std::size_t i = 0; i < 3; ++i) blend_offset_[i] = tau_out_[i] - tau[i];
    blend_t_ = 0.0;
    blend_pending_ = false;
  }
  if (blend_t_ < cfg_.blend_s) {
    const double w = 1.0 - smoothstep5(blend_t_ / cfg_.blend_s);
    for (std::size_t i = 0; i < 3; ++i) tau[i] += w * blend_offset_[i];
    blend_t_ += dt;
  }
  tau_demand_ = tau;
  for (std::size_t i = 0; i < 3; ++i) {
    const double lim = hw_.info().joints[i].limits.max_effort_si;
    double v = std::isfinite(tau[i]) ? tau[i] : 0.0;
    if (std::isfinite(lim)) v = std::clamp(v, -lim, lim);
    tau_out_[i] = v;
  }
}

// ---------------------------------------------------------------- requests

void DeviceController::handle_request(const ControlRequest& r) noexcept {
  switch (r.kind) {
    case ControlRequest::Kind::kCommand:
      handle_command(r);
      return;
    case ControlRequest::Kind::kSetPrescription: {
      const Plan* old = prescription_;
      prescription_ = r.plan;
      sup_.set_patient_limits(r.plan ? r.plan->limits : SafetyLimits{});
      if (r.plan == nullptr && running_plan_ == old && old != nullptr && session_ != 0) {
        // Revoked while running: stop the session, hold.
        session_event(SessionEventKind::kStop);
        session_ = 0;
        block_active_ = false;
        paused_ = resting_ = false;
        running_plan_ = nullptr;
        if (!sup_.stopped()) enter_mode(Mode::kHold, nullptr, true);
      }
      retire(old);
      ack(r, true, CommandAck::Reason::kNone);
      return;
    }
    case ControlRequest::Kind::kCalibration: {
      const bool quiet = !block_active_ && (mode_ == Mode::kIdle || mode_ == Mode::kHold || mode_ == Mode::kProtectiveStop);
      if (!quiet) {
        ack(r, false, CommandAck::Reason::kBusy);
        return;
      }
      for (std::size_t i = 0; i < 3; ++i) {
        const double d = r.offsets[i] - offsets_[i];
        // Same encoder reading, new joint value: shift every joint-space
        // reference by the change so the servo error (and the torque) stays.
        theta_[i] += d;
        theta_ref_[i] += d;
        hold_theta_[i] += d;
        stop_theta0_[i] += d;
        move_.c0[i] += mode_ == Mode::kHold || mode_ == Mode::kProtectiveStop ? d : 0.0;
        for (auto& h : history_) h[i] += d;
      }
      offsets_ = r.offsets;
      calibration_version_ = r.calibration_version;
      sup_.skip_jump_check_once();
      ack(r, true, CommandAck::Reason::kNone);
      return;
    }
  }
}

void DeviceController::handle_command(const ControlRequest& r) noexcept {
  switch (r.command) {
    case CommandKind::kNone:
    case CommandKind::kHeartbeat:
    case CommandKind::kAcceptCalibration:
    case CommandKind::kRollbackCalibration:
      return;
    case CommandKind::kEmergencyStop:
      sup_.command_stop(FaultCode::kEmergencyStop, now_ns_, *this);
      enter_stop(true);
      ack(r, true, CommandAck::Reason::kNone);
      return;
    case CommandKind::kProtectiveStop:
      sup_.command_stop(FaultCode::kProtectiveStopCommanded, now_ns_, *this);
      enter_stop(false);
      ack(r, true, CommandAck::Reason::kNone);
      return;
    case CommandKind::kRearm: {
      if (!sup_.stopped()) {
        ack(r, true, CommandAck::Reason::kNone);
        return;
      }
      // Drive faults latched in the hardware (CiA 402 fault state) are reset
      // here, on the operator's re-arm, if their cause is gone.
      if (!hw_ok_ && hw_.reset_faults()) hw_ok_ = true;
      const FaultCode f = sup_.try_rearm(safety_inputs(now_ns_), now_ns_, *this);
      if (f != FaultCode::kNone) {
        ack(r, false, CommandAck::Reason::kCauseStillPresent, f);
        return;
      }
      enter_mode(Mode::kHold, nullptr, true);
      ack(r, true, CommandAck::Reason::kNone);
      return;
    }
    default:
      break;
  }
  if (sup_.stopped()) {
    // STOP_SESSION is allowed while stopped: it ends the (paused) session.
    if (r.command != CommandKind::kStopSession) {
      ack(r, false, CommandAck::Reason::kNotArmed, sup_.active_fault());
      return;
    }
  }
  switch (r.command) {
    case CommandKind::kStartSession: {
      if (prescription_ == nullptr || prescription_->blocks.empty()) {
        ack(r, false, CommandAck::Reason::kNoPrescription);
        return;
      }
      if (session_ != 0) {
        ack(r, false, CommandAck::Reason::kBadRequest);
        return;
      }
      const Plan* old = running_plan_;
      running_plan_ = prescription_;
      retire(old);
      session_ = r.session_number != 0 ? r.session_number : 1;
      paused_ = resting_ = false;
      block_ = 0;
      reps_ = 0;
      session_event(SessionEventKind::kStart);
      start_block(0);
      ack(r, true, CommandAck::Reason::kNone);
      return;
    }
    case CommandKind::kPause:
      if (!block_active_ && !resting_) {
        ack(r, false, CommandAck::Reason::kNoSession);
        return;
      }
      if (!paused_) {
        paused_ = true;
        enter_mode(Mode::kHold, nullptr, true);
        session_event(SessionEventKind::kPause);
      }
      ack(r, true, CommandAck::Reason::kNone);
      return;
    case CommandKind::kResume:
      if (!paused_) {
        ack(r, paused_ || block_active_ || resting_, block_active_ || resting_ ? CommandAck::Reason::kNone
                                                                                : CommandAck::Reason::kNoSession);
        return;
      }
      paused_ = false;
      session_event(SessionEventKind::kResume);
      if (block_active_ && running_plan_ != nullptr) {
        // The interrupted repetition starts again from the current pose.
        const PreparedBlock& b = running_plan_->blocks[block_];
        enter_mode(b.spec.mode, &b, true);
      }
      ack(r, true, CommandAck::Reason::kNone);
      return;
    case CommandKind::kStopSession: {
      if (session_ == 0 && !block_active_) {
        ack(r, true, CommandAck::Reason::kNone);
        return;
      }
      session_event(SessionEventKind::kStop);
      session_ = 0;
      block_active_ = paused_ = resting_ = false;
      const Plan* old = running_plan_;
      running_plan_ = nullptr;
      retire(old);
      if (!sup_.stopped()) enter_mode(Mode::kHold, nullptr, true);
      ack(r, true, CommandAck::Reason::kNone);
      return;
    }
    case CommandKind::kSetMode: {
      if (r.plan == nullptr || r.plan->blocks.empty()) {
        ack(r, false, CommandAck::Reason::kBadRequest);
        return;
      }
      if (session_ != 0 || block_active_) {
        session_event(SessionEventKind::kStop);
        session_ = 0;
        block_active_ = paused_ = resting_ = false;
      }
      const Plan* old_adhoc = adhoc_;
      const Plan* old_run = running_plan_;
      const Mode m = r.plan->blocks[0].spec.mode;
      if (m == Mode::kIdle || m == Mode::kHold || m == Mode::kProtectiveStop) {
        adhoc_ = nullptr;
        running_plan_ = nullptr;
        retire(old_adhoc);
        retire(old_run);
        enter_mode(m == Mode::kIdle ? Mode::kIdle : Mode::kHold, nullptr, true);
        (void)link_.retired.try_push(r.plan);
      } else {
        adhoc_ = r.plan;
        running_plan_ = r.plan;
        retire(old_adhoc);
        retire(old_run);
        start_block(0);
      }
      ack(r, true, CommandAck::Reason::kNone);
      return;
    }
    default:
      return;
  }
}

// ---------------------------------------------------------------- cycle

void DeviceController::publish(const CycleInfo& ci, std::int64_t utc) noexcept {
  if (cycle_ % state_decimation_ != 0) return;
  if (!link_.publish_state.load(std::memory_order_relaxed)) return;
  StateSample s;
  s.sequence_number = ++state_seq_;
  s.cycle = ci.cycle;
  s.stamp_mono_ns = ci.scheduled_ns;
  s.stamp_utc_ns = utc;
  s.joint_position_si = theta_;
  s.joint_velocity_si = theta_dot_;
  s.joint_effort_si = tau_out_;
  s.joint_reference_si = theta_ref_;
  s.pose_x = ts_.pose.x;
  s.pose_y = ts_.pose.y;
  s.pose_phi_rad = ts_.pose.phi_rad;
  if (cfg_.model == DeviceModel::kSpindle) {
    const Eigen::Quaterniond qn(ts_.R);
    s.orientation_wxyz = {qn.w(), qn.x(), qn.y(), qn.z()};
    s.angular_velocity_rad_s = to_axes(ts_.omega);
  } else {
    s.position_m = to_axes(ts_.position_m);
    s.linear_velocity_m_s = to_axes(ts_.velocity_m_s);
  }
  s.reference_task_si = displayed_target();
  s.task_si = ts_.q;
  s.force_N = wrench_.force_N;
  s.torque_Nm = wrench_.torque_Nm;
  s.mode = mode_;
  s.safety = sup_.status();
  s.active_fault = sup_.active_fault();
  s.session_number = session_;
  s.block_index = block_;
  s.repetition = reps_;
  s.tracking_md_si = tracking_md();
  s.tracking_rmsd_si = tracking_rmsd();
  s.condition_number = ts_.condition;
  s.fk_residual = ts_.fk_residual;
  s.loop_overruns = loop_overruns_;
  s.loop_period_error_ns = last_period_error_ns_;
  s.in_rest = resting_;
  s.paused = paused_;
  (void)link_.state.try_push(s);
}

bool DeviceController::cycle(const CycleInfo& ci) noexcept {
  now_ns_ = ci.scheduled_ns;
  cycle_ = ci.cycle;
  overrun_streak_ = ci.last_overran ? ci.overrun_streak : 0;
  loop_overruns_ = ci.overruns;
  last_period_error_ns_ = ci.period_error_ns;
  const hardware::Duration period(ci.period_ns > 0 ? ci.period_ns : static_cast<std::int64_t>(dt_ * 1e9));
  const hardware::TimePoint t(now_ns_);

  // 1. Sensors.
  const auto rd = hw_.read(t, period);
  if (!rd) {
    hw_ok_ = false;
    hw_fault_ = rd.error();
  } else if (hw_.lifecycle_state() == hardware::LifecycleState::kActive) {
    hw_ok_ = true;
  }
  const auto& js = hw_.joint_state();
  for (std::size_t i = 0; i < 3; ++i) {
    theta_[i] = js.position_si[i] + offsets_[i];
    theta_dot_[i] = js.velocity_si[i];
    effort_meas_[i] = js.effort_si[i];
  }
  {
    TaskState s = ts_;
    auto fr = model_->forward(theta_, theta_dot_, s);
    if (fr) {
      ts_ = s;
      fk_ok_ = true;
    } else if (fr.error().reason == TaskFailure::kSingular) {
      // The pose is known, the Jacobian is not: keep the pose, flag the margin.
      ts_.q = s.q;
      ts_.R = s.R;
      ts_.pose = s.pose;
      ts_.singularity_margin = 0.0;
      ts_.condition = s.condition;
      fk_ok_ = true;
    } else {
      fk_ok_ = false;
      fk_value_ = fr.error().value;
    }
  }
  wrench_raw_ = hw_.wrench();
  if (!tared_) {
    // Bias: the mean over tare_s with the hand off the handle (start-up).
    for (std::size_t i = 0; i < 3; ++i) {
      bias_.force_N[i] += wrench_raw_.force_N[i];
      bias_.torque_Nm[i] += wrench_raw_.torque_Nm[i];
    }
    ++tare_n_;
    tare_acc_s_ += dt_;
    if (tare_acc_s_ >= cfg_.tare_s) {
      for (std::size_t i = 0; i < 3; ++i) {
        bias_.force_N[i] /= static_cast<double>(tare_n_);
        bias_.torque_Nm[i] /= static_cast<double>(tare_n_);
      }
      tared_ = true;
    }
    wrench_ = hardware::Wrench{};
  } else {
    for (std::size_t i = 0; i < 3; ++i) {
      wrench_.force_N[i] = wrench_raw_.force_N[i] - bias_.force_N[i];
      wrench_.torque_Nm[i] = wrench_raw_.torque_Nm[i] - bias_.torque_Nm[i];
    }
  }
  f_task_ = tared_ ? measured_task_force() : Axes{};
  {
    const double a = std::min(1.0, 2.0 * kPi * cfg_.force_filter_hz * dt_);
    for (std::size_t i = 0; i < 3; ++i) f_filt_[i] += a * (f_task_[i] - f_filt_[i]);
  }
  history_head_ = (history_head_ + 1) % kHistory;
  history_[history_head_] = theta_;

  // 2. Safety on the measured state.
  if (sup_.check_state(safety_inputs(now_ns_), *this)) enter_stop(sup_.emergency());
  if (sup_.emergency()) enter_stop(true);

  // 3. Requests.
  ControlRequest req;
  for (int k = 0; k < 8 && link_.requests.try_pop(req); ++k) handle_request(req);

  // Shutdown: stop the session, hold, come to rest, then torque-free.
  if (link_.shutdown_requested.load(std::memory_order_relaxed) && !shutting_down_) {
    shutting_down_ = true;
    t_shutdown_ = 0.0;
    if (session_ != 0 || block_active_) {
      session_event(SessionEventKind::kStop);
      session_ = 0;
      block_active_ = paused_ = resting_ = false;
      running_plan_ = nullptr;
    }
    if (mode_ != Mode::kProtectiveStop && mode_ != Mode::kIdle) enter_mode(Mode::kHold, nullptr, true);
  }
  if (shutting_down_) {
    t_shutdown_ += dt_;
    if (mode_ != Mode::kIdle) {
      double v = 0.0;
      for (double w : theta_dot_) v = std::max(v, std::abs(w));
      if ((t_mode_ > 0.2 && v < 0.01) || t_shutdown_ > 2.0) enter_mode(Mode::kIdle, nullptr, true);
    } else if (t_mode_ >= cfg_.blend_s || t_shutdown_ > 3.0) {
      shutdown_done_ = true;
    }
    // A latched stop (fault, emergency stop) re-enters the stop mode every
    // cycle and never reaches idle: end anyway once the deadline has passed;
    // deactivation then disables the drives with the brakes on.
    if (t_shutdown_ > 3.5) shutdown_done_ = true;
  }

  // 4. Session and mode.
  update_session(dt_);
  update_mode(dt_);

  // 5. Joint command.
  compute_effort(dt_);
  // 6. Safety on the command; a new fault stops in this same cycle.
  if (sup_.check_command(tau_demand_, dt_, now_ns_, *this) && mode_ != Mode::kProtectiveStop) {
    enter_stop(sup_.emergency());
    update_mode(0.0);
    compute_effort(0.0);
  }
  if (mode_ == Mode::kProtectiveStop && stop_rest_ns_ == 0 && stop_started_ns_ != 0) {
    bool rest = true;
    const auto& vs = cfg_.model == DeviceModel::kSpindle ? kVelScaleSpindle : kVelScaleUlrr;
    for (std::size_t i = 0; i < 3; ++i) rest = rest && std::abs(theta_dot_[i]) < 0.2 * vs[i];
    if (rest) stop_rest_ns_ = now_ns_;
  }
  auto& cmd = hw_.command();
  if (cfg_.command_mode == hardware::CommandMode::kPosition && servo_) {
    cmd.mode = hardware::CommandMode::kPosition;
    for (std::size_t i = 0; i < 3; ++i) {
      cmd.position_si[i] = theta_ref_[i] - offsets_[i];
      cmd.velocity_si[i] = theta_dot_ref_[i];
      cmd.effort_si[i] = cfg_.gravity_ff[i];
    }
  } else {
    cmd.mode = hardware::CommandMode::kEffort;
    cmd.effort_si = tau_out_;
    cmd.position_si = Axes{};
    cmd.velocity_si = Axes{};
  }
  cmd.displayed_target_task_si = displayed_target();
  // Only a reference or a guide is a target; in idle or hold the screen shows
  // the cursor alone, which a patient does not chase.
  cmd.displayed_target_valid = has_guide_ || has_task_ref_;
  if (auto wr = hw_.write(t, period); !wr) {
    hw_ok_ = false;
    hw_fault_ = wr.error();
  }

  // 7. To the non-RT side.
  publish(ci, utc_ns());
  return !shutdown_done_;
}

}  // namespace rehab::control
