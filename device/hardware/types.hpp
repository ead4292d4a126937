#pragma once
// Typed, fixed-size values exchanged with the robot hardware.
//
// Everything here is trivially copyable, allocation-free and SI:
// joint positions in rad (revolute) or m (prismatic: the ULRR lift), joint
// velocities in rad/s or m/s, joint efforts in Nm or N, handle forces in N,
// handle torques in Nm. Per-axis arrays carry the suffix _si for that reason.
//
// Axes of the two robots (idl/common.idl):
//   SPINDLE: joints 0..2 = the three motors (rad), all revolute;
//   ULRR:    joint 0 = drive unit 1 (rad), joint 1 = drive unit 2 (rad),
//            joint 2 = the vertical lift (m, prismatic).
//
// Axes, DeviceModel and FaultCode are the contract's (idl/contract/device.hpp,
// idl/contract/enums.hpp): the mirrors of the IDL types, so that the real-time
// code never includes DDS headers; the DDS side converts with a static_cast.
#include <array>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <string_view>

#include "idl/contract/device.hpp"
#include "idl/contract/enums.hpp"

namespace rehab::hardware {

using contract::Axes;
using contract::DeviceModel;
using contract::kAxes;

enum class JointKind : std::uint8_t { kRevolute, kPrismatic };

// Measured joint state (joint sensors: encoders, drive current).
struct JointState {
  Axes position_si{};  // rad or m, as the encoder reports it (no calibration offset applied)
  Axes velocity_si{};  // rad/s or m/s
  Axes effort_si{};    // Nm or N: effort the actuator actually applies (after saturation)
};

// Interaction wrench at the handle, base frame, sensor bias not removed
// unless the backend says so (HardwareInfo::wrench_tared).
struct Wrench {
  std::array<double, 3> force_N{};
  std::array<double, 3> torque_Nm{};
};

// Command interfaces of an actuator set, in the manner of ros2_control's
// position / velocity / effort command interfaces.
enum class CommandMode : std::uint8_t {
  kNone = 0,      // no command: drives torque-free (disabled or zero torque)
  kPosition = 1,  // position_si (velocity_si and effort_si used as feed-forward)
  kVelocity = 2,  // velocity_si (effort_si used as feed-forward)
  kEffort = 3,    // effort_si: joint torque (Nm) or force (N)
};

// Bit set of CommandMode values an actuator set supports.
constexpr std::uint32_t mode_bit(CommandMode m) noexcept { return 1u << static_cast<unsigned>(m); }

struct JointCommand {
  CommandMode mode = CommandMode::kNone;
  Axes position_si{};  // rad or m (encoder frame, i.e. calibration offset removed)
  Axes velocity_si{};  // rad/s or m/s
  Axes effort_si{};    // Nm or N
  // What the patient display shows now (task coordinates: SPINDLE rad, ULRR m).
  // Not a drive command: real drives ignore it; the simulation's virtual
  // patient imitates it (intent "display").
  Axes displayed_target_task_si{};
  // A target is displayed (a reference or a guide). False in idle and hold,
  // where the screen shows only the cursor, and for tests driving a backend
  // directly.
  bool displayed_target_valid = false;
};

using contract::FaultCode;
using contract::kFaultCodeCount;

// Stable lower-case name ("joint_velocity_limit"), for logs and messages.
std::string_view to_string(FaultCode c) noexcept;

inline constexpr std::uint32_t kNoAxis = 0xFFFFFFFFu;

// A fault as a value: what tripped, on which axis, by how much.
struct HardwareFault {
  FaultCode code = FaultCode::kNone;
  std::uint32_t axis = kNoAxis;  // 0..2, or kNoAxis
  double measured_si = 0.0;      // the value that tripped (SI, or a backend code)
  double limit_si = 0.0;         // the limit it crossed
  std::uint32_t detail = 0;      // backend-specific code (e.g. CiA 402 error code, EMCY code)
};

// Static description of one joint (from the backend's configuration).
struct JointLimits {
  double position_min_si = -std::numeric_limits<double>::infinity();
  double position_max_si = std::numeric_limits<double>::infinity();
  double max_velocity_si = std::numeric_limits<double>::infinity();
  double max_effort_si = std::numeric_limits<double>::infinity();  // saturation at the joint
};

struct JointInfo {
  JointKind kind = JointKind::kRevolute;
  JointLimits limits;
  double encoder_resolution_si = 0.0;  // one count, rad or m (0: unknown / continuous)
};

}  // namespace rehab::hardware
