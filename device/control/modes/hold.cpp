// hold: a smooth joint-space deceleration (quintic, at hold_decel) to the
// pose it reaches, then held there.
#include <algorithm>
#include <cmath>
#include <memory>

#include "device/control/adl_profiles.hpp"
#include "device/control/control_config.hpp"
#include "device/control/modes/exercise_mode.hpp"

namespace rehab::control::modes {
namespace {

class HoldMode final : public ExerciseMode {
 public:
  explicit HoldMode(const ModeSetup& s) : decel_si_(s.config.hold_decel_si) {}
  Mode id() const noexcept override { return Mode::kHold; }
  void enter(const ModeContext& ctx, const PreparedBlock*, Setpoint&) noexcept override {
    const JointPositions& th = ctx.sensed.theta;
    const JointVelocities& v = ctx.sensed.theta_dot;
    double vmax = 0.0;
    for (std::size_t i = 0; i < 3; ++i) vmax = std::max(vmax, std::abs(v[i]));
    const double T = std::max(0.05, 2.0 * vmax / decel_si_);
    JointPositions target;
    for (std::size_t i = 0; i < 3; ++i) target[i] = th[i] + 0.5 * v[i] * T;
    move_ = QuinticMove::make(th.axes(), v.axes(), hardware::Axes{}, target.axes(), T);
    t_ = 0.0;
  }
  ModeEvents update(const ModeContext& ctx, Setpoint& sp) noexcept override {
    const auto s = move_.at(t_);
    sp.theta_ref = JointPositions(s.q);
    sp.theta_dot_ref = JointVelocities(s.qd);
    t_ += ctx.dt_s;
    return {};
  }
  void shift_joints(const JointPositions& d) noexcept override {
    for (std::size_t i = 0; i < 3; ++i) move_.c0[i] += d[i];
  }

 private:
  double decel_si_;
  QuinticMove move_{};  // joint space
  double t_ = 0.0;
};

}  // namespace

std::unique_ptr<ExerciseMode> make_hold_mode(const ModeSetup& s) { return std::make_unique<HoldMode>(s); }

}  // namespace rehab::control::modes
