// assist (as needed): the passive approach and reference, but transparent
// (friction compensated) once the reference runs, plus a task force
//   f = gain (Kp (|e| - deadband) e / |e| + w Kd (qd_ref - qd))
// only when the distance e to the reference exceeds the deadband (w ramps
// the damping in so the force is continuous there); the component along
// the path is dropped when the patient is ahead.
#include <algorithm>
#include <memory>

#include "device/control/control_config.hpp"
#include "device/control/modes/common.hpp"

namespace rehab::control::modes {
namespace {

class AssistMode final : public ExerciseMode {
 public:
  explicit AssistMode(const ModeSetup& s)
      : follow_({s.config.approach_speed_si, s.config.approach_accel_si}),
        kp_(s.config.assist_kp),
        kd_(s.config.assist_kd) {}
  Mode id() const noexcept override { return Mode::kAssistAsNeeded; }
  void enter(const ModeContext& ctx, const PreparedBlock* b, Setpoint&) noexcept override {
    block_ = b;
    follow_.enter(ctx, b);
  }
  ModeEvents update(const ModeContext& ctx, Setpoint& sp) noexcept override {
    ModeEvents ev = follow_.update(ctx, sp, /*servo_reference=*/false);
    if (ev.run_started) {
      sp.servo = false;  // transparent from here on, blended
      ev.blend = true;
    }
    if (!follow_.running() || ev.unreachable) return ev;
    sp.force = assistance(ctx, sp);
    return ev;
  }

 private:
  TaskForce assistance(const ModeContext& ctx, const Setpoint& sp) const noexcept {
    const BlockSpec* s = block_ ? &block_->spec : nullptr;
    const double gain = s ? std::clamp(s->assist_gain, 0.0, 1.0) : 0.5;
    const double db = s ? std::max(0.0, s->assist_deadband_si) : 0.0;
    Vec3 e = sp.q_ref.vec() - ctx.sensed.q.vec();
    const Vec3 vr = sp.qd_ref.vec();
    const double vn = vr.norm();
    if (vn > 1e-9) {
      // Ahead of the reference along the path: no pull back.
      const Vec3 t = vr / vn;
      const double along = e.dot(t);
      if (along < 0.0) e -= along * t;
    }
    const double d = e.norm();
    TaskForce f{};
    if (d > db && d > 1e-12) {
      const double excess = d - db;
      const double w = db > 0.0 ? std::min(1.0, excess / db) : 1.0;
      for (std::size_t i = 0; i < 3; ++i)
        f[i] = gain * (kp_[i] * excess * e[static_cast<int>(i)] / d + w * kd_[i] * (sp.qd_ref[i] - ctx.sensed.qd[i]));
    }
    return f;
  }

  ReferenceFollower follow_;
  hardware::Axes kp_, kd_;  // task impedance (N/m or Nm/rad; N s/m or Nm s/rad)
  const PreparedBlock* block_ = nullptr;
};

}  // namespace

std::unique_ptr<ExerciseMode> make_assist_mode(const ModeSetup& s) { return std::make_unique<AssistMode>(s); }

}  // namespace rehab::control::modes
