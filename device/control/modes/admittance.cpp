// admittance: M qdd + B qd + K (q - q_eq) = f per task axis, integrated
// exactly (zero-order hold on f) from the state at the mode's start; the
// ROM as virtual walls; tracked by the servo. SPINDLE uses the ADL object
// presets (docs/adl-profiles.md), a block's values override the object's
// own axes. With an ADL task or a path the guide shows the task.
#include <algorithm>
#include <array>
#include <memory>

#include <Eigen/Core>

#include "device/control/control_config.hpp"
#include "device/control/modes/common.hpp"

namespace rehab::control::modes {
namespace {

// exp([[A, b], [0, 0]] dt) for the 2x2 system of one admittance axis, by
// scaling and squaring of a Taylor series (fixed size, no allocation).
void zoh(double M, double B, double K, double dt, std::array<double, 4>& phi, std::array<double, 2>& gamma) noexcept {
  Eigen::Matrix3d X = Eigen::Matrix3d::Zero();
  X(0, 1) = 1.0;
  X(1, 0) = -K / M;
  X(1, 1) = -B / M;
  X(1, 2) = 1.0 / M;
  X *= dt;
  int s = 0;
  double n = X.cwiseAbs().rowwise().sum().maxCoeff();
  while (n > 0.25 && s < 30) {
    X *= 0.5;
    n *= 0.5;
    ++s;
  }
  Eigen::Matrix3d E = Eigen::Matrix3d::Identity(), term = Eigen::Matrix3d::Identity();
  for (int k = 1; k <= 14; ++k) {
    term = term * X / static_cast<double>(k);
    E += term;
  }
  for (int k = 0; k < s; ++k) E = E * E;
  phi = {E(0, 0), E(0, 1), E(1, 0), E(1, 1)};
  gamma = {E(0, 2), E(1, 2)};
}

class AdmittanceMode final : public ExerciseMode {
 public:
  explicit AdmittanceMode(const ModeSetup& s)
      : spindle_(s.config.model == DeviceModel::kSpindle), default_(s.config.admittance) {}
  Mode id() const noexcept override { return Mode::kAdmittance; }
  void enter(const ModeContext& ctx, const PreparedBlock* b, Setpoint&) noexcept override {
    block_ = b;
    const BlockSpec* spec = b ? &b->spec : nullptr;
    p_ = spindle_ ? adl_object_preset(spec ? spec->adl_task : AdlTask::kNone) : default_;
    if (spec) {
      const double I = spindle_ ? spec->admittance_inertia_kgm2 : spec->admittance_mass_kg;
      const double B = spindle_ ? spec->admittance_damping_Nms_rad : spec->admittance_damping_Ns_m;
      const double K = spindle_ ? spec->admittance_stiffness_Nm_rad : spec->admittance_stiffness_N_m;
      for (std::size_t i = 0; i < 3; ++i) {
        if (!p_.object_axis[i]) continue;
        if (I > 0.0) p_.inertia[i] = I;
        if (B > 0.0) p_.damping[i] = B;
        if (K > 0.0) p_.stiffness[i] = K;
      }
    }
    const SensedState& s = ctx.sensed;
    for (std::size_t i = 0; i < 3; ++i) {
      x_[i] = s.q[i];
      v_[i] = s.qd[i];
      anchor_[i] = p_.stiffness[i] > 0.0 ? s.q[i] - s.force_filtered[i] / p_.stiffness[i] : s.q[i];
      zoh(p_.inertia[i], p_.damping[i], p_.stiffness[i], ctx.dt_s, phi_[i], gamma_[i]);
    }
    guide_.enter(s.q);
    excursion_.reset();
  }
  ModeEvents update(const ModeContext& ctx, Setpoint& sp) noexcept override {
    ModeEvents ev;
    TaskPose q;
    TaskVelocity qd;
    for (std::size_t i = 0; i < 3; ++i) {
      // Deviation from the equilibrium: y = x - x_eq; y' = Phi y + Gamma f.
      const double y = x_[i] - anchor_[i], v = v_[i];
      const auto& P = phi_[i];
      const auto& G = gamma_[i];
      const double u = ctx.sensed.force_filtered[i];
      const double y1 = P[0] * y + P[1] * v + G[0] * u;
      double v1 = P[2] * y + P[3] * v + G[1] * u;
      double x1 = anchor_[i] + y1;
      // ROM as virtual walls.
      const AxisRange r = ctx.safety.rom(i);
      if (r.set()) {
        const double lo = r.lower_si + ctx.limits.rom_margin_si, hi = r.upper_si - ctx.limits.rom_margin_si;
        if (lo < hi) {
          if (x1 < lo) {
            x1 = lo;
            v1 = std::max(0.0, v1);
          } else if (x1 > hi) {
            x1 = hi;
            v1 = std::min(0.0, v1);
          }
        }
      }
      q[i] = x1;
      qd[i] = v1;
    }
    limit_joint_rate(ctx, sp, q, qd);
    x_ = q;
    v_ = qd;
    if (!track_task_reference(ctx, q, qd, sp, ev)) return ev;
    guide_.update(ctx, block_, sp);
    sp.track_metrics = true;
    ev.repetitions = excursion_.update(ctx, block_, anchor_);
    return ev;
  }

 private:
  bool spindle_;
  AdmittanceParams default_;  // the ULRR's object (SPINDLE: the ADL presets)
  const PreparedBlock* block_ = nullptr;
  AdmittanceParams p_{};
  TaskPose x_, anchor_;
  TaskVelocity v_;
  std::array<std::array<double, 4>, 3> phi_{};  // ZOH: [x v] <- Phi [x v] + Gamma u
  std::array<std::array<double, 2>, 3> gamma_{};
  Guide guide_;
  ExcursionCounter excursion_;
};

}  // namespace

std::unique_ptr<ExerciseMode> make_admittance_mode(const ModeSetup& s) {
  return std::make_unique<AdmittanceMode>(s);
}

}  // namespace rehab::control::modes
