// DDS messages <-> controller values for the device service
// (device_messages.hpp), and the compile-time check that the C++ mirrors of
// the idl enums map value for value.
#include "device/service/device_messages.hpp"

#include "rehab/msg/calibrationPubSubTypes.h"
#include "rehab/msg/devicePubSubTypes.h"
#include "rehab/msg/sessionPubSubTypes.h"
#include "device/service/device_service.hpp"

namespace rehab::device {

namespace msg = rehab::msg;

// The C++ mirrors of the idl enums map value for value: idl/contract_check.cpp
// checks every enumerator against the generated types.

msg::Stamp stamp(std::int64_t utc, std::int64_t mono) {
  msg::Stamp s;
  s.utc_ns(utc);
  s.mono_ns(mono);
  return s;
}

control::BlockSpec to_block(const msg::ExerciseBlock& b) {
  control::BlockSpec s;
  s.mode = static_cast<control::Mode>(b.mode());
  s.trajectory = static_cast<control::TrajectoryKind>(b.trajectory());
  s.adl_task = static_cast<control::AdlTask>(b.adl_task());
  s.path_size_m = b.path_size_m();
  s.path_speed_m_s = b.path_speed_m_s();
  s.rotation_amplitude_rad = b.rotation_amplitude_rad();
  s.rotation_speed_rad_s = b.rotation_speed_rad_s();
  s.spring_stiffness_N_m = b.spring_stiffness_N_m();
  s.spring_stiffness_Nm_rad = b.spring_stiffness_Nm_rad();
  s.admittance_mass_kg = b.admittance_mass_kg();
  s.admittance_damping_Ns_m = b.admittance_damping_Ns_m();
  s.admittance_stiffness_N_m = b.admittance_stiffness_N_m();
  s.admittance_inertia_kgm2 = b.admittance_inertia_kgm2();
  s.admittance_damping_Nms_rad = b.admittance_damping_Nms_rad();
  s.admittance_stiffness_Nm_rad = b.admittance_stiffness_Nm_rad();
  s.assist_gain = b.assist_gain();
  s.assist_deadband_si = b.assist_deadband_si();
  s.repetitions = b.repetitions();
  s.duration_s = b.duration_s();
  s.rest_s = b.rest_s();
  return s;
}

control::SafetyLimits to_limits(const msg::SafetyLimits& l) {
  control::SafetyLimits s;
  for (std::size_t i = 0; i < 3; ++i) s.rom[i] = control::AxisRange{l.rom_si()[i].lower_si(), l.rom_si()[i].upper_si()};
  s.max_angular_speed_rad_s = l.max_angular_speed_rad_s();
  s.max_linear_speed_m_s = l.max_linear_speed_m_s();
  s.max_force_N = l.max_force_N();
  s.max_torque_Nm = l.max_torque_Nm();
  return s;
}

}  // namespace rehab::device
