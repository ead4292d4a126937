// idle: torque-free; axes with a holding brake (the ULRR lift) are held as
// by the brake, where the mode began.
#include <memory>

#include "device/control/control_config.hpp"
#include "device/control/modes/exercise_mode.hpp"

namespace rehab::control::modes {
namespace {

class IdleMode final : public ExerciseMode {
 public:
  explicit IdleMode(const ModeSetup& s) : brake_(s.config.brake) {}
  Mode id() const noexcept override { return Mode::kIdle; }
  void enter(const ModeContext&, const PreparedBlock*, Setpoint& sp) noexcept override {
    sp.servo_axis = brake_;  // only braked axes are held
    sp.theta_dot_ref = JointVelocities{};
    sp.free_axes_powered = false;
  }
  ModeEvents update(const ModeContext&, Setpoint& sp) noexcept override {
    sp.theta_dot_ref = JointVelocities{};
    return {};
  }

 private:
  AxisMask brake_;
};

}  // namespace

std::unique_ptr<ExerciseMode> make_idle_mode(const ModeSetup& s) { return std::make_unique<IdleMode>(s); }

}  // namespace rehab::control::modes
