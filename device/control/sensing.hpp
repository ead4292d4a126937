#pragma once
// The sensing stage of the control loop: hardware read, encoder offsets
// (theta = theta_encoder + delta), forward kinematics, F/T tare, the task
// force and its filter, and a short joint history (for the stop
// generator's retreat after a singularity). Produces one SensedState per
// cycle, which the modes, the safety supervisor and the output stage read.
//
// Thread and real-time safety: prepare() is set-up (cold FK, may allocate);
// everything else runs on the control thread, allocation-free, bounded and
// noexcept.
#include <array>
#include <cstddef>
#include <cstdint>

#include "device/control/task_space.hpp"
#include "device/control/values.hpp"
#include "device/core/result.hpp"
#include "device/hardware/system.hpp"

namespace rehab::control {

struct SensedState {
  JointPositions theta;         // calibrated (encoder + offset)
  JointVelocities theta_dot;
  JointEfforts effort;          // as the drives report it
  TaskState task;               // kinematics (untyped Axes: task_space.hpp)
  TaskPose q;                   // = task.q, typed
  TaskVelocity qd;              // = task.qd, typed
  bool fk_ok = true;            // false: FK failed (fk_value holds its residual)
  double fk_value = 0.0;
  hardware::Wrench wrench{};    // tared; zero until the tare is complete
  bool tared = false;
  TaskForce force;              // measured: SPINDLE G^-T M (Nm), ULRR F (N)
  TaskForce force_filtered;     // first-order low-pass (spring, admittance input)
};

struct SensingConfig {
  DeviceModel model = DeviceModel::kSpindle;
  double dt_s = 1e-3;
  double tare_s = 0.2;            // F/T bias averaged at start-up, hand off the handle
  double force_filter_hz = 20.0;
};

class SensingStage {
 public:
  // Joint history length (0.5 s at 1 kHz).
  static constexpr std::size_t kHistory = 512;

  explicit SensingStage(const SensingConfig& c) noexcept : cfg_(c) {}

  // Set-up: the calibration in force before the first reading.
  void set_offsets(const JointPositions& offsets, std::uint32_t version) noexcept {
    offsets_ = offsets;
    calibration_version_ = version;
  }
  // Set-up, not real-time: reads the hardware once and synchronises the
  // kinematics (cold FK). The hardware must be active.
  Status prepare(hardware::HardwareSystem& hw, TaskModel& model);

  // RT: one cycle's reading. Returns the hardware's read result; the state
  // is updated from what the hardware holds either way.
  hardware::HwResult read(hardware::HardwareSystem& hw, TaskModel& model, hardware::TimePoint t,
                          hardware::Duration period) noexcept;

  // RT: new encoder offsets (calibration accepted or rolled back). Same
  // encoder reading, new joint value: returns the change, which every
  // joint-space reference must follow so that the torque does not step.
  JointPositions change_offsets(const JointPositions& offsets, std::uint32_t version) noexcept;

  const SensedState& state() const noexcept { return s_; }
  const JointPositions& offsets() const noexcept { return offsets_; }
  std::uint32_t calibration_version() const noexcept { return calibration_version_; }
  // The joint angles `cycles_ago` cycles back (< kHistory).
  const JointPositions& history(std::size_t cycles_ago) const noexcept {
    return history_[(head_ + kHistory - cycles_ago) % kHistory];
  }

 private:
  void tare_and_force(const hardware::Wrench& raw) noexcept;
  TaskForce measured_task_force() const noexcept;

  SensingConfig cfg_;
  SensedState s_{};
  TaskState scratch_{};  // forward kinematics' output before it is accepted
  JointPositions offsets_{};
  std::uint32_t calibration_version_ = 0;
  hardware::Wrench bias_{};
  double tare_acc_s_ = 0.0;
  std::uint64_t tare_n_ = 0;
  std::array<JointPositions, kHistory> history_{};
  std::size_t head_ = 0;
};

}  // namespace rehab::control
