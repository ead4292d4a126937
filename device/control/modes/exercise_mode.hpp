#pragma once
// One exercise mode of the device controller, as an object: the mode owns
// its parameters (copied from the configuration at set-up) and its state
// (fixed size), and turns the sensed state into a setpoint once a cycle, in
// the manner of libfranka's control callback and of ros2_control's small
// lifecycle interfaces:
//
//   enter(ctx, block, sp)   the mode becomes active: (re)initialise from the
//                           measured state; sp has been reset_to() it
//   update(ctx, sp)         one cycle: update the setpoint, report events
//   exit()                  the mode is left (another one, or the stop)
//
// The controller owns the modes (one instance of each, built by the
// registry at set-up), the sensing stage before them and the output stage
// after them (servo, feed-forward, blending, the stop generator, limits).
// A mode never writes the hardware, never latches a fault and never emits a
// session event: it reports them in ModeEvents and the controller acts.
//
// Units: task values in the task chart of the device (values.hpp),
// joint values per joint; dt in s.
// Threads and real-time safety: construction is set-up (may allocate);
// enter(), update(), exit() and shift_joints() run on the control thread
// and are allocation-free, bounded and noexcept.
#include <cstdint>

#include "device/control/safety.hpp"
#include "device/control/sensing.hpp"
#include "device/control/setpoint.hpp"
#include "device/control/task_space.hpp"
#include "device/control/types.hpp"
#include "device/control/values.hpp"

namespace rehab::control {

struct ControlConfig;

// Limits every reference obeys (from the configuration).
struct MotionLimits {
  double rom_margin_si = 0.02;        // references stay this far inside the ROM
  JointVelocities max_joint_velocity;  // the device's joint speed limits
};

// What a mode sees in a cycle (read only). Built once by the controller;
// the referenced objects change from cycle to cycle.
struct ModeContext {
  const SensedState& sensed;
  const TaskModel& kinematics;     // inverse kinematics (RT-safe, const)
  const SafetySupervisor& safety;  // the effective ROM (device ∩ prescription)
  const MotionLimits& limits;
  DeviceModel model = DeviceModel::kSpindle;
  double dt_s = 1e-3;

  // q clamped into the effective ROM, rom_margin_si inside it.
  TaskPose clamp_rom(const TaskPose& q) const noexcept;
};

// What happened in one update (the controller acts on it).
struct ModeEvents {
  std::uint32_t repetitions = 0;   // repetitions completed in this cycle
  bool run_started = false;        // the reference phase began: block metrics restart
  bool blend = false;              // restart the bumpless torque blend
  bool unreachable = false;        // the reference left the reachable set (range-of-motion fault)
  double unreachable_value = 0.0;  // the IK's excess
};

// Set-up values for building a mode.
struct ModeSetup {
  const ControlConfig& config;
};

class ExerciseMode {
 public:
  virtual ~ExerciseMode() = default;
  virtual Mode id() const noexcept = 0;
  // `block` is the running block (null outside one: e.g. hold after a pause).
  virtual void enter(const ModeContext& ctx, const PreparedBlock* block, Setpoint& sp) noexcept = 0;
  virtual ModeEvents update(const ModeContext& ctx, Setpoint& sp) noexcept = 0;
  virtual void exit() noexcept {}
  // New encoder offsets while this mode is active: shift the joint-space
  // state it keeps by d (the setpoint itself is shifted by the controller).
  virtual void shift_joints(const JointPositions& d) noexcept { (void)d; }
};

}  // namespace rehab::control
