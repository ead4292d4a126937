#include "device/sim/patient.hpp"

#include <algorithm>
#include <cmath>

namespace rehab::sim {

VirtualPatient::VirtualPatient(const PatientParams& p, DeviceModel model, const Axes& home)
    : model_(model), home_(home) {
  set_params(p);
}

void VirtualPatient::set_params(const PatientParams& p) {
  p_ = p;
  path_.reset();
  if (p_.intent == PatientIntent::kUlrrPath && model_ == DeviceModel::kUlrr) {
    const auto e = static_cast<kin::UlrrExercise>(std::min<std::uint8_t>(p_.ulrr_exercise, 4));
    auto t = kin::make_ulrr_trajectory(e);
    if (t) path_ = std::make_shared<const kin::Trajectory>(std::move(*t));
  }
  adl_ = control::adl_preset(static_cast<control::AdlTask>(std::min<std::uint8_t>(p_.adl_task, 6)));
  Random r(p_.seed);
  for (auto& ph : tremor_phase_) ph = 6.283185307179586 * r.uniform();
  grabbed_ = false;
  display_head_ = display_count_ = 0;
  last_t_ = -1.0;
}

double VirtualPatient::strength(double t_s) const noexcept {
  double s = p_.strength;
  if (p_.fatigue_time_constant_s > 0.0)
    s *= p_.fatigue_floor + (1.0 - p_.fatigue_floor) * std::exp(-std::max(0.0, t_s) / p_.fatigue_time_constant_s);
  return s;
}

void VirtualPatient::clear_display_target() noexcept { no_target_ = true; }

void VirtualPatient::set_display_target(double t_s, const Axes& q) noexcept {
  no_target_ = false;
  rest_valid_ = false;
  display_head_ = (display_head_ + 1) % kHistory;
  display_q_[display_head_] = q;
  display_t_[display_head_] = t_s;
  display_count_ = std::min(display_count_ + 1, kHistory);
}

Axes VirtualPatient::intended(double t_s) const noexcept {
  switch (p_.intent) {
    case PatientIntent::kHome:
      return home_;
    case PatientIntent::kAdl: {
      const auto s = control::sample(adl_, t_s);
      Axes h = home_;
      for (std::size_t i = 0; i < 3; ++i) h[i] += s.q[i];
      return h;
    }
    case PatientIntent::kUlrrPath: {
      if (!path_) return home_;
      const double d = path_->duration_s();
      const double tt = d > 0.0 ? std::fmod(std::max(0.0, t_s), d) : 0.0;
      const auto s = path_->sample(tt);
      return Axes{s.p_m[0], s.p_m[1], home_[2]};
    }
    case PatientIntent::kDisplay: {
      if (display_count_ == 0) return home_;
      const double want = t_s - p_.reaction_lag_s;
      std::size_t idx = display_head_;
      for (std::size_t k = 0; k + 1 < display_count_; ++k) {
        if (display_t_[idx] <= want) break;
        idx = (idx + kHistory - 1) % kHistory;
      }
      return display_q_[idx];
    }
  }
  return home_;
}

Axes VirtualPatient::wrench(double t_s, const Axes& q, const Axes& qd) noexcept {
  Axes f{};
  if (!gripping(t_s) || p_.behaviour == PatientBehaviour::kAbsent) {
    last_t_ = -1.0;
    return f;
  }
  if (!grabbed_) {
    grabbed_ = true;
    grab_q_ = q;
  }
  switch (p_.behaviour) {
    case PatientBehaviour::kAbsent:
      return f;
    case PatientBehaviour::kPassive:
      for (std::size_t i = 0; i < 3; ++i) f[i] = -p_.passive_damping[i] * qd[i];
      return f;
    case PatientBehaviour::kForce:
      return p_.constant_force;
    case PatientBehaviour::kFollow:
    case PatientBehaviour::kResist: {
      Axes h{};
      if (p_.behaviour == PatientBehaviour::kResist) {
        h = grab_q_;
      } else if (p_.intent == PatientIntent::kDisplay && no_target_) {
        if (!rest_valid_) {
          rest_q_ = q;
          rest_valid_ = true;
        }
        h = rest_q_;
      } else {
        h = intended(t_s);
      }
      if (p_.tremor_amplitude_si > 0.0) {
        const double w = 6.283185307179586 * p_.tremor_frequency_hz * t_s;
        // SPINDLE trembles mostly about the tilt axes, the ULRR in the plane.
        const double gains[3] = {1.0, 0.8, model_ == DeviceModel::kUlrr ? 0.0 : 0.5};
        for (std::size_t i = 0; i < 3; ++i) h[i] += p_.tremor_amplitude_si * gains[i] * std::sin(w + tremor_phase_[i]);
      }
      Axes hd{};
      if (last_t_ >= 0.0 && t_s > last_t_) {
        for (std::size_t i = 0; i < 3; ++i) hd[i] = (h[i] - last_h_[i]) / (t_s - last_t_);
      }
      last_h_ = h;
      last_t_ = t_s;
      const double fmax = strength(t_s) * p_.max_effort;
      for (std::size_t i = 0; i < 3; ++i) {
        const double v = p_.coupling_stiffness[i] * (h[i] - q[i]) + p_.coupling_damping[i] * (hd[i] - qd[i]);
        f[i] = std::clamp(v, -fmax, fmax);
      }
      return f;
    }
  }
  return f;
}

}  // namespace rehab::sim
