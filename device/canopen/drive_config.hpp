#pragma once
// Configuration of one CiA 402 axis and the scaling between drive units
// (encoder counts, counts/s, per-mille of rated torque) and joint units
// (rad, rad/s, Nm for rotary joints; m, m/s, N for linear joints).
//
//   joint = direction * counts / (counts_per_rev * gear_ratio) * U + offset
//   U = 2 pi rad (rotary) or lead_m (linear: travel per output revolution)
//   effort = torque_permille / 1000 * rated_torque_Nm * gear_ratio * (2 pi / lead_m for linear)
// Gear efficiency is not modelled (ideal transmission).
#include <chrono>
#include <cstdint>
#include <limits>
#include <memory>
#include <string>

#include "device/canopen/cia402.hpp"
#include "device/canopen/eds.hpp"
#include "device/canopen/protocol.hpp"
#include "device/core/result.hpp"

namespace rehab::canopen {

enum class AxisKind : std::uint8_t { rotary, linear };

struct DriveConfig {
  std::string joint;                 // joint name in the robot model
  NodeId node = 0;                   // CANopen node id 1..127
  cia402::Mode mode = cia402::Mode::interpolated_position;
  AxisKind kind = AxisKind::rotary;
  double counts_per_rev = 10000.0;   // encoder counts per MOTOR revolution (after x4 decoding)
  double gear_ratio = 1.0;           // motor revolutions per output revolution
  int direction = 1;                 // +1 or -1: sign of joint motion per positive count
  double lead_m = 0.0;               // linear only: output travel per output revolution [m]
  double offset = 0.0;               // joint value at zero counts [rad or m]
  double rated_torque_Nm = 1.0;      // motor rated torque (0x6076 scales 0x6071 / 0x6077)
  // Limits in joint units (rad, rad/s, Nm or m, m/s, N).
  double position_min = -1e9;
  double position_max = 1e9;
  double max_velocity = 1.0;         // targets are slew-limited to this
  double max_effort = 1.0;           // torque targets are clamped to this
  double homing_velocity = 0.1;      // profile-position moves (0x6081)
  std::uint32_t following_error_window_counts = 0;  // 0x6065; 0 keeps the drive's value
  std::int16_t quick_stop_option = 6;  // 0x605A: 6 = ramp down and stay in quick stop active (holds the arm)
  std::chrono::milliseconds heartbeat_producer{20};
  std::chrono::milliseconds heartbeat_timeout{60};
  // The drive faults when the master's heartbeat stops for this long (0x1016); 0: off.
  std::chrono::milliseconds master_heartbeat_timeout{100};
  std::chrono::microseconds cycle_period{1000};  // SYNC period = IP interpolation period 0x60C2
  std::uint8_t tpdo2_every_n_sync = 1;  // velocity / mode display TPDO rate (bus load)
  // The drive's EDS (bus file: eds = "file.eds"); its configuration is checked
  // against it before anything is written (Cia402Axis::add_to_master). Null: unchecked.
  std::shared_ptr<const Eds> eds;
  // Virtual bus only: the simulated drive powers up at this joint position
  // [rad | m] (NaN: the robot's home posture, filled in by the backend).
  double sim_initial_position = std::numeric_limits<double>::quiet_NaN();
};

// One-line error naming the offending field, e.g. "drive 'lift': gear_ratio must be > 0".
[[nodiscard]] Status validate(const DriveConfig& cfg);

class Scaling {
 public:
  explicit Scaling(const DriveConfig& cfg) noexcept;
  [[nodiscard]] double counts_per_unit() const noexcept { return counts_per_unit_; }
  [[nodiscard]] double position(std::int32_t counts) const noexcept;
  [[nodiscard]] std::int32_t position_counts(double joint) const noexcept;  // saturating
  [[nodiscard]] double velocity(std::int32_t counts_per_s) const noexcept;
  [[nodiscard]] std::int32_t velocity_counts(double joint_per_s) const noexcept;
  [[nodiscard]] double effort(std::int16_t permille) const noexcept;
  [[nodiscard]] std::int16_t effort_permille(double effort) const noexcept;  // saturating
  void set_offset(double offset) noexcept { offset_ = offset; }
  [[nodiscard]] double offset() const noexcept { return offset_; }

 private:
  double counts_per_unit_;   // signed: includes direction
  double effort_per_permille_;
  double offset_;
};

}  // namespace rehab::canopen
