#pragma once
// The output stage of the control loop: turns the setpoint of the active
// mode (or of the stop generator) into the joint command.
//   shape()  joint servo (PD + Coulomb / viscous friction feed-forward on the
//            reference velocity), transparency (friction compensation), braked
//            axes held, gravity feed-forward, the task force through
//            J_task^T; the bumpless blend after a switch (the difference to
//            the previous command decays with a quintic smoothstep over
//            blend_s); saturation at the drives' effort limits. With
//            position commands the same blend applies to the position sent
//            (from the last position command into the new mode's reference):
//            a drive that closes the position loop itself would otherwise
//            see the reference jump, e.g. by the deflection a patient pushed
//            into a hold, and drop the torque that held it at once.
//   fill()   the hardware command: position (with velocity and gravity
//            feed-forward) when configured and the setpoint servoes, effort
//            otherwise; and the displayed target.
// The stop generator lives here too: it overrides the mode's setpoint.
//
// Units: joint efforts per joint (Nm or N). Real-time safety: everything
// but the constructor is allocation-free, bounded and noexcept.
#include <limits>

#include "device/control/sensing.hpp"
#include "device/control/setpoint.hpp"
#include "device/control/stop_generator.hpp"
#include "device/control/values.hpp"
#include "device/hardware/types.hpp"

namespace rehab::control {

struct OutputConfig {
  DeviceModel model = DeviceModel::kSpindle;
  hardware::CommandMode command_mode = hardware::CommandMode::kEffort;
  hardware::Axes kp{}, kd{};                          // joint servo gains
  JointEfforts coulomb_ff, gravity_ff;                // per joint
  hardware::Axes viscous_ff{};                        // Nm s/rad or N s/m
  double transparency_coulomb_fraction = 0.5;
  double blend_s = 0.25;
  StopConfig stop{};
};

class OutputStage {
  static constexpr double kInf = std::numeric_limits<double>::infinity();

 public:
  explicit OutputStage(const OutputConfig& c) noexcept
      : cfg_(c), vel_scale_(friction_velocity_scale(c.model)), stop_(c.stop) {}
  // Set-up: the drives' saturation per joint (infinite: none), known once
  // the hardware is configured.
  void set_effort_limits(const JointEfforts& max_effort) noexcept { max_effort_ = max_effort; }

  // A mode switch: blend from the last command into the new mode's.
  void request_blend() noexcept {
    if (cfg_.blend_s > 0.0) blend_pending_ = true;
  }
  // The stop: switch at once, no blend.
  void cancel_blend() noexcept {
    blend_pending_ = false;
    blend_t_ = 1e9;
  }
  // The effort demand and the saturated command of this cycle (dt: the
  // time the blend advances).
  void shape(const Setpoint& sp, const SensedState& s, double dt) noexcept;
  // The hardware command from the setpoint and the last shaped effort.
  void fill(hardware::JointCommand& cmd, const Setpoint& sp, const SensedState& s,
             const JointPositions& offsets) const noexcept;

  const JointEfforts& demand() const noexcept { return demand_; }    // before saturation
  const JointEfforts& command() const noexcept { return command_; }  // saturated
  StopGenerator& stop() noexcept { return stop_; }
  const StopGenerator& stop() const noexcept { return stop_; }

 private:
  OutputConfig cfg_;
  JointVelocities vel_scale_;
  StopGenerator stop_;
  JointEfforts demand_, command_;
  JointEfforts max_effort_{kInf, kInf, kInf};
  JointEfforts blend_offset_;
  JointPositions position_blend_offset_;  // position commands: the last one minus the new reference
  JointPositions position_command_;       // the position of this cycle's command (reference + blend)
  bool position_sent_ = false;            // the last command was a position command
  double blend_t_ = 1e9;
  bool blend_pending_ = false;
};

}  // namespace rehab::control
