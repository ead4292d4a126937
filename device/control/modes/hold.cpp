// hold: a smooth joint-space deceleration (quintic, at hold_decel) to the
// pose it reaches, then held there. Where that pose would lie outside the
// effective ROM (rom_margin inside it), the stop is shorter: a hold (the
// rest between blocks) must not carry the patient's arm out of the range of
// motion prescribed for it.
#include <algorithm>
#include <cmath>
#include <memory>

#include "device/control/adl_profiles.hpp"
#include "device/control/control_config.hpp"
#include "device/control/modes/exercise_mode.hpp"

namespace rehab::control::modes {
namespace {

// The largest k in [0, 1] with q + k d inside the effective ROM, rom_margin
// inside it, on every axis that d moves towards an edge (an axis already past
// the margin and moving outwards gives 0).
double rom_fraction(const ModeContext& ctx, const TaskPose& q, const Axes& d) noexcept {
  double k = 1.0;
  for (std::size_t i = 0; i < 3; ++i) {
    const AxisRange r = ctx.safety.rom(i);
    if (!r.set() || d[i] == 0.0 || !std::isfinite(d[i])) continue;
    const double lo = r.lower_si + ctx.limits.rom_margin_si, hi = r.upper_si - ctx.limits.rom_margin_si;
    if (!(lo < hi)) continue;
    const double end = q[i] + d[i];
    if (d[i] > 0.0 && end > hi) k = std::min(k, std::max(0.0, (hi - q[i]) / d[i]));
    if (d[i] < 0.0 && end < lo) k = std::min(k, std::max(0.0, (lo - q[i]) / d[i]));
  }
  return k;
}

class HoldMode final : public ExerciseMode {
 public:
  explicit HoldMode(const ModeSetup& s) : decel_si_(s.config.hold_decel_si), stop_decel_si_(s.config.stop_decel_si) {}
  Mode id() const noexcept override { return Mode::kHold; }
  void enter(const ModeContext& ctx, const PreparedBlock*, Setpoint&) noexcept override {
    const SensedState& s = ctx.sensed;
    const JointPositions& th = s.theta;
    const JointVelocities& v = s.theta_dot;
    double vmax = 0.0;
    for (std::size_t i = 0; i < 3; ++i) vmax = std::max(vmax, std::abs(v[i]));
    double T = std::max(0.05, 2.0 * vmax / decel_si_);
    JointPositions target;
    for (std::size_t i = 0; i < 3; ++i) target[i] = th[i] + 0.5 * v[i] * T;
    // The handle coasts 0.5 T qd in task space (to first order). At the end of
    // a cooperative block the patient's last motion can carry that past the
    // ROM (tens of mm on the ULRR at 0.1 m/s): stop in k T instead, the same
    // profile faster, but no harder than the protective stop (stop_decel), and
    // at the task pose it reaches (the IK: the ULRR's joint line is curved in
    // the plane).
    if (s.fk_ok) {
      Axes coast{};
      for (std::size_t i = 0; i < 3; ++i) coast[i] = 0.5 * T * s.qd[i];
      const double k = rom_fraction(ctx, s.q, coast);
      if (k < 1.0) {
        double t_stop = std::max(ctx.dt_s, 1e-3);
        for (std::size_t i = 0; i < 3; ++i)
          if (stop_decel_si_[i] > 0.0) t_stop = std::max(t_stop, std::abs(v[i]) / stop_decel_si_[i]);
        T = std::max(k * T, t_stop);
        Axes goal{};
        for (std::size_t i = 0; i < 3; ++i) {
          goal[i] = s.q[i] + 0.5 * T * s.qd[i];
          target[i] = th[i] + 0.5 * v[i] * T;
        }
        if (auto g = ctx.kinematics.inverse(goal, target.axes()); g) target = JointPositions(*g);
      }
    }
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
  Axes stop_decel_si_{};
  QuinticMove move_{};  // joint space
  double t_ = 0.0;
};

}  // namespace

std::unique_ptr<ExerciseMode> make_hold_mode(const ModeSetup& s) { return std::make_unique<HoldMode>(s); }

}  // namespace rehab::control::modes
