// spring (ULRR paper eq. 13): x_d = anchor + f / K, the anchor set so that
// the reference starts at the current pose. The reference approaches x_d
// with a first-order lag, its speed and acceleration limited, so a sudden
// push never asks the servo for a jump (the paper's drives interpolate
// linearly between positions for the same reason); clamped inside the ROM.
// With the cooperative circle one repetition is a lap around the anchor.
#include <algorithm>
#include <memory>

#include "device/control/control_config.hpp"
#include "device/control/modes/common.hpp"

namespace rehab::control::modes {
namespace {

class SpringMode final : public ExerciseMode {
 public:
  explicit SpringMode(const ModeSetup& s)
      : spindle_(s.config.model == DeviceModel::kSpindle),
        default_k_(s.config.spring_stiffness),
        lag_s_(s.config.spring_lag_s),
        max_speed_si_(s.config.spring_max_speed_si),
        max_accel_si_(s.config.spring_max_accel_si) {}
  Mode id() const noexcept override { return Mode::kCooperativeSpring; }
  void enter(const ModeContext& ctx, const PreparedBlock* b, Setpoint&) noexcept override {
    block_ = b;
    laps_ = b != nullptr && b->spec.trajectory == TrajectoryKind::kCooperativeCircle;
    for (std::size_t i = 0; i < 3; ++i) {
      double k = default_k_[i];
      if (b) {
        const double bk = spindle_ ? b->spec.spring_stiffness_Nm_rad : b->spec.spring_stiffness_N_m;
        if (bk > 0.0) k = bk;
      }
      k_[i] = k;
      anchor_[i] = ctx.sensed.q[i] - ctx.sensed.force_filtered[i] / k;
    }
    guide_.enter(ctx.sensed.q);
    excursion_.reset();
    lap_.reset();
  }
  ModeEvents update(const ModeContext& ctx, Setpoint& sp) noexcept override {
    ModeEvents ev;
    const double dt = ctx.dt_s;
    TaskPose xd;
    for (std::size_t i = 0; i < 3; ++i) xd[i] = anchor_[i] + ctx.sensed.force_filtered[i] / k_[i];
    xd = ctx.clamp_rom(xd);
    TaskPose q;
    TaskVelocity qd;
    for (std::size_t i = 0; i < 3; ++i) {
      double v = (xd[i] - sp.q_ref[i]) / lag_s_;
      v = std::clamp(v, -max_speed_si_, max_speed_si_);
      const double dv = max_accel_si_ * dt;
      v = std::clamp(v, sp.qd_ref[i] - dv, sp.qd_ref[i] + dv);
      q[i] = sp.q_ref[i] + v * dt;
      qd[i] = v;
    }
    limit_joint_rate(ctx, sp, q, qd);
    if (!track_task_reference(ctx, q, qd, sp, ev)) return ev;
    guide_.update(ctx, block_, sp);
    sp.track_metrics = true;
    ev.repetitions = laps_ ? lap_.update(ctx, block_, anchor_) : excursion_.update(ctx, block_, anchor_);
    return ev;
  }

 private:
  bool spindle_;
  hardware::Axes default_k_;  // Nm/rad (SPINDLE) or N/m (ULRR)
  double lag_s_, max_speed_si_, max_accel_si_;
  const PreparedBlock* block_ = nullptr;
  bool laps_ = false;
  hardware::Axes k_{};
  TaskPose anchor_;
  Guide guide_;
  ExcursionCounter excursion_;
  LapCounter lap_;
};

}  // namespace

std::unique_ptr<ExerciseMode> make_spring_mode(const ModeSetup& s) { return std::make_unique<SpringMode>(s); }

}  // namespace rehab::control::modes
