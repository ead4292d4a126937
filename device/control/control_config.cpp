#include "device/control/control_config.hpp"

#include <cmath>
#include <string>

#include "device/core/units.hpp"

namespace rehab::control {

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

}  // namespace rehab::control
