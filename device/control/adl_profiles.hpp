#pragma once
// SPINDLE rotation profiles of the six ADL tasks of the SPINDLE paper
// (jar, ladle, pitcher, book, cup, screwdriver) and the admittance presets
// of their virtual objects. Definitions and their justification:
// docs/adl-profiles.md.
//
// A profile is a periodic reference in the SPINDLE task chart
// q = (a_x, a_y, phi) [rad] (task_space.hpp), one period = one repetition:
//   kOutAndBack   q = A (1 - cos 2 pi s) / 2          (pour and return)
//   kAlternating  q = A (sin x - sin(2x) / 2) / c,  x = 2 pi s, c = 3 sqrt3 / 4
//                                                     (turn one way, then the other)
//   kCircular     (a_x, a_y) = A_xy e(t) (cos x, sin x) (stir counter-clockwise
//                 seen from above; the radius e(t) A_xy grows smoothly over the
//                 first period and shrinks over the last, so it starts and ends
//                 at home); phi = 0.
// Every shape starts and ends a repetition at rest (q, qd, qdd continuous).
//
// Thread and real-time safety: all functions are pure, allocation-free and
// noexcept; AdlProfile is a small value type.
#include <array>
#include <cstdint>
#include <optional>
#include <string_view>

#include "idl/contract/catalogue.hpp"
#include "device/hardware/types.hpp"

namespace rehab::control {

using hardware::Axes;

using contract::AdlTask;  // = msg::AdlTask
using contract::kAdlTaskCount;

std::string_view to_string(AdlTask t) noexcept;
std::optional<AdlTask> parse_adl_task(std::string_view name) noexcept;

using contract::AdlShape;

struct AdlProfile {
  AdlTask task = AdlTask::kNone;
  AdlShape shape = AdlShape::kOutAndBack;
  Axes amplitude_rad{};  // per task axis; for kCircular, [0] is the cone radius
  double period_s = 4.0;
  std::uint32_t repetitions = 0;  // 0: unbounded (no ramp-down envelope)

  // Peak of |dq/dt| over the largest axis at these amplitudes and period.
  double peak_speed_rad_s() const noexcept;
  // The main amplitude (largest axis), rad.
  double main_amplitude_rad() const noexcept;
  double duration_s() const noexcept { return period_s * repetitions; }
};

// The preset of a task (contract::adl_motion, docs/adl-profiles.md); kNone
// gives a zero profile.
AdlProfile adl_preset(AdlTask t) noexcept;
// The preset scaled: amplitude_rad > 0 sets the main amplitude; speed > 0
// sets the peak angular speed by changing the period. Zero keeps the preset.
AdlProfile adl_scaled(AdlTask t, double amplitude_rad, double peak_speed_rad_s,
                      std::uint32_t repetitions) noexcept;

struct ReferenceSample {
  Axes q{};
  Axes qd{};
  Axes qdd{};
};

// The profile at time t >= 0 since its start (clamped to the end when
// repetitions > 0).
ReferenceSample sample(const AdlProfile& p, double t_s) noexcept;

// Admittance M qdd + B qd + K (q - q0) = f per task axis: the virtual object.
struct AdmittanceParams {
  Axes inertia{};    // kg m^2 (SPINDLE) or kg (ULRR)
  Axes damping{};    // Nm s/rad or N s/m
  Axes stiffness{};  // Nm/rad or N/m (0: no spring, the object stays where it is put)
  // Axes that are the object's own degrees of freedom (a block's admittance
  // values apply to these); the others hold the handle near neutral.
  std::array<bool, 3> object_axis{true, true, true};
};
// Presets of the six ADL objects (contract::adl_object, SPINDLE task axes),
// docs/adl-profiles.md.
AdmittanceParams adl_object_preset(AdlTask t) noexcept;

// Quintic rest-to-rest-capable move: from (q0, v0, a0) to (q1, 0, 0) in T.
struct QuinticMove {
  Axes c0{}, c1{}, c2{}, c3{}, c4{}, c5{};
  double duration_s = 0.0;
  static QuinticMove make(const Axes& q0, const Axes& v0, const Axes& a0, const Axes& q1,
                          double duration_s) noexcept;
  // Duration for a move of distance d with peak speed <= v and accel <= a
  // (rest to rest, quintic: v_peak = 1.875 d / T, a_peak = 5.77 d / T^2).
  static double duration_for(double distance, double v_max, double a_max, double t_min = 0.05) noexcept;
  ReferenceSample at(double t_s) const noexcept;
};

// 0 -> 1 quintic smoothstep with zero first and second derivatives at the ends.
double smoothstep5(double u) noexcept;

}  // namespace rehab::control
