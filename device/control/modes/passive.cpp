// passive: a quintic approach to the reference's start, then the block's
// reference (ULRR section 4.1 path / SPINDLE ADL profile) tracked by the
// joint servo on the inverse kinematics; MD and RMSD from the run's start.
#include <memory>

#include "device/control/control_config.hpp"
#include "device/control/modes/common.hpp"

namespace rehab::control::modes {
namespace {

class PassiveMode final : public ExerciseMode {
 public:
  explicit PassiveMode(const ModeSetup& s)
      : follow_({s.config.approach_speed_si, s.config.approach_accel_si}) {}
  Mode id() const noexcept override { return Mode::kPassiveTrajectory; }
  void enter(const ModeContext& ctx, const PreparedBlock* b, Setpoint&) noexcept override { follow_.enter(ctx, b); }
  ModeEvents update(const ModeContext& ctx, Setpoint& sp) noexcept override {
    return follow_.update(ctx, sp, /*servo_reference=*/true);
  }

 private:
  ReferenceFollower follow_;
};

}  // namespace

std::unique_ptr<ExerciseMode> make_passive_mode(const ModeSetup& s) { return std::make_unique<PassiveMode>(s); }

}  // namespace rehab::control::modes
