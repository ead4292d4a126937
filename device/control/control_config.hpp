#pragma once
// Configuration of the device controller: the [control] and [safety]
// tables of the device's configuration file over per-device defaults.
// Units: joint values per joint (rad or m, Nm or N), task values in the
// task chart (rad for SPINDLE, m for the ULRR; "_si" below).
// Set-up only (not real-time): the controller copies what each stage and
// each mode needs at construction.
#include <array>

#include "device/control/adl_profiles.hpp"
#include "device/control/safety.hpp"
#include "device/control/task_space.hpp"
#include "device/core/result.hpp"
#include "device/hardware/config_reader.hpp"
#include "device/hardware/hardware_interface.hpp"

namespace rehab::control {

struct ControlConfig {
  DeviceModel model = DeviceModel::kSpindle;
  double rate_hz = 1000.0;
  double state_rate_hz = 100.0;
  hardware::CommandMode command_mode = hardware::CommandMode::kEffort;
  // Joint servo (joint units).
  Axes kp{}, kd{};
  // Feed-forward: Coulomb / viscous friction on the reference velocity,
  // constant gravity load, per joint (the identified model).
  Axes coulomb_ff{}, viscous_ff{}, gravity_ff{};
  std::array<bool, 3> brake{};   // axes held in idle / after an emergency stop
  double transparency_coulomb_fraction = 0.5;  // friction compensation in transparent modes
  double blend_s = 0.25;
  // Task-space motion limits for approaches and retreats.
  double approach_speed_si = 0.3;   // rad/s or m/s
  double approach_accel_si = 1.0;
  double retreat_speed_si = 0.1;
  double rom_margin_si = 0.02;      // references stay this far inside the ROM
  // Decelerations of the protective stop per joint.
  Axes stop_decel_si{};
  double hold_decel_si = 3.0;       // comfortable stop when entering hold
  // Assist-as-needed task impedance.
  Axes assist_kp{}, assist_kd{};
  // Defaults of the modes when a block leaves them at 0.
  Axes spring_stiffness{};          // Nm/rad (SPINDLE) or N/m (ULRR: 0.02 N/mm = 20 N/m)
  AdmittanceParams admittance{};    // ULRR default object (SPINDLE: ADL presets)
  double force_filter_hz = 20.0;    // spring / admittance input filter
  // Spring mode: the reference approaches anchor + f / K with this lag,
  // speed and acceleration (task units).
  double spring_lag_s = 0.05;
  double spring_max_speed_si = 1.0;
  double spring_max_accel_si = 10.0;
  double tare_s = 0.2;              // F/T bias averaged at start-up, hand off the handle
  SafetyConfig safety{};
};

// Defaults from the hardware's description (limits) and the device model.
ControlConfig default_control_config(DeviceModel m, const hardware::HardwareInfo& info);
// [control] and [safety] of the configuration file over the defaults.
Result<ControlConfig> read_control_config(DeviceModel m, const hardware::HardwareInfo& info,
                                          hardware::ConfigFile& file);

}  // namespace rehab::control
