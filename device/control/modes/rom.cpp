// rom (assessment): transparent (friction compensated); the block metrics
// record the extremes per task axis; one repetition per excursion.
#include <memory>

#include "device/control/control_config.hpp"
#include "device/control/modes/common.hpp"

namespace rehab::control::modes {
namespace {

class RomMode final : public ExerciseMode {
 public:
  explicit RomMode(const ModeSetup& s) : brake_(s.config.brake) {}
  Mode id() const noexcept override { return Mode::kRomAssessment; }
  void enter(const ModeContext& ctx, const PreparedBlock* b, Setpoint& sp) noexcept override {
    sp.servo = false;
    sp.servo_axis = brake_;  // braked axes held where the mode began
    block_ = b;
    anchor_ = ctx.sensed.q;
    excursion_.reset();
  }
  ModeEvents update(const ModeContext& ctx, Setpoint&) noexcept override {
    ModeEvents ev;
    ev.repetitions = excursion_.update(ctx, block_, anchor_);
    return ev;
  }

 private:
  AxisMask brake_;
  const PreparedBlock* block_ = nullptr;
  TaskPose anchor_;
  ExcursionCounter excursion_;
};

}  // namespace

std::unique_ptr<ExerciseMode> make_rom_mode(const ModeSetup& s) { return std::make_unique<RomMode>(s); }

}  // namespace rehab::control::modes
