#pragma once
// The stop generator of the output stage (Mode::kProtectiveStop): a
// joint-space deceleration from the measured joint state to rest at the
// configured deceleration per joint, then a hold. After position-type
// faults (joint position limit, singularity, range of motion) it retreats
// slowly into the allowed range so that the cause can clear. Emergency stop
// (stop category 1): after the deceleration the axes without a brake are
// torque-free.
//
// Units: joint values per joint (rad or m); time in s, stamps in
// CLOCK_MONOTONIC ns. Real-time safety: allocation-free, bounded, noexcept.
#include <array>
#include <cstdint>

#include "device/control/adl_profiles.hpp"
#include "device/control/modes/exercise_mode.hpp"
#include "device/control/sensing.hpp"
#include "device/control/setpoint.hpp"
#include "device/control/values.hpp"

namespace rehab::control {

// Joint speed below which the friction feed-forward is smoothed (tanh); a
// fifth of it counts as at rest. Per joint, joint units.
JointVelocities friction_velocity_scale(DeviceModel m) noexcept;

struct StopConfig {
  DeviceModel model = DeviceModel::kSpindle;
  hardware::Axes decel_si{};                     // per joint, rad/s^2 or m/s^2
  AxisMask brake{};                              // axes held after an emergency stop
  double retreat_speed_si = 0.1;                 // joint units per s
  double retreat_accel_si = 1.0;
  std::array<hardware::JointLimits, 3> joints{};  // the position range a retreat returns into
};

class StopGenerator {
 public:
  explicit StopGenerator(const StopConfig& c) noexcept : cfg_(c) {}

  // The stop begins now, from the measured joint state.
  void enter(const SensedState& s, bool emergency, std::int64_t now_ns, Setpoint& sp) noexcept;
  // An emergency stop while a protective stop runs.
  void escalate() noexcept { emergency_ = true; }
  // One cycle (dt may be 0: a second evaluation in the same cycle).
  void update(const ModeContext& ctx, const SensingStage& sensing, Setpoint& sp, double dt) noexcept;
  // Records the first cycle at rest after the start (all joints below a
  // fifth of the friction velocity scale).
  void observe_rest(const SensedState& s, std::int64_t now_ns) noexcept;
  // New encoder offsets during the stop.
  void shift_joints(const JointPositions& d) noexcept;

  bool emergency() const noexcept { return emergency_; }
  std::int64_t started_ns() const noexcept { return started_ns_; }
  std::int64_t rest_ns() const noexcept { return rest_ns_; }

 private:
  enum class Phase : std::uint8_t { kDecelerate, kHold };
  void begin_hold(const ModeContext& ctx, const SensingStage& sensing) noexcept;

  StopConfig cfg_;
  Phase phase_ = Phase::kDecelerate;
  bool emergency_ = false;
  bool retreat_ = false;
  JointPositions theta0_, hold_;
  JointVelocities v0_;
  double T_ = 0.0;       // deceleration time
  double t_ = 0.0;       // since the start
  double t_hold_ = 0.0;  // when the hold began
  QuinticMove move_{};   // the retreat, joint space
  std::int64_t started_ns_ = 0;
  std::int64_t rest_ns_ = 0;
};

}  // namespace rehab::control
