#pragma once
// The exercise catalogue: what each device model can run, the geometry of
// the ULRR exercises and the SPINDLE ADL presets. The clinic validates a
// prescription against these (clinic/prescription/capabilities.hpp) and the
// device builds its references from them (device/kinematics/trajectory.cpp,
// device/control/adl_profiles.cpp, device/control/plan.cpp), so both read the
// same numbers instead of keeping two tables equal.
//
// Units SI (m, rad, s); the ULRR base frame of device/kinematics/ulrr.hpp
// (X-Y horizontal); the SPINDLE task chart (a_x, a_y, phi) of
// device/control/task_space.hpp. docs/kinematics.md and docs/adl-profiles.md
// justify the numbers.
// Thread and real-time safety: pure functions over constant tables;
// allocation-free, noexcept.
#include <array>
#include <numbers>
#include <optional>
#include <span>

#include "idl/contract/device.hpp"
#include "idl/contract/enums.hpp"

namespace rehab::contract {

// ------------------------------------------------------------ ULRR exercises
// Every exercise starts at S and runs counter-clockwise
// (device/kinematics/trajectory.hpp draws them):
//  - square: side 200 mm, S at the middle of its lower side;
//  - circle (passive): radius 100 mm about S + (0, 60 mm), entered from S;
//  - cooperative circle: radius 100 mm about S, entered from S;
//  - arc: radius 100 mm about S from 45 to 135 deg;
//  - eight: lemniscate of Bernoulli, half-length 100 mm, from S (its lower
//    tip) to S + (0, 200 mm).
// The points are written as the paper gives them (mm there), not summed
// from S, so the corners are exact.
struct PlanarPoint {
  double x_m = 0.0;
  double y_m = 0.0;
};
inline constexpr PlanarPoint kUlrrExerciseStart{0.0, 0.22};       // S
inline constexpr double kUlrrSquareSide_m = 0.2;
inline constexpr PlanarPoint kUlrrSquareFarCorner{0.1, 0.42};      // the others mirror it and S
inline constexpr double kUlrrCircleRadius_m = 0.1;                 // both circles
inline constexpr PlanarPoint kUlrrPassiveCircleCentre{0.0, 0.28};  // the cooperative circle's is S
inline constexpr double kUlrrArcRadius_m = 0.1;                    // about S
inline constexpr double kUlrrArcStart_rad = 0.25 * std::numbers::pi;  // 45 deg
inline constexpr double kUlrrArcSweep_rad = 0.5 * std::numbers::pi;   // to 135 deg
inline constexpr PlanarPoint kUlrrEightCentre{0.0, 0.32};          // its crossing
inline constexpr double kUlrrEightHalfLength_m = 0.1;              // centre to tip

// The ULRR exercises: square, circle, arc, eight, cooperative circle.
constexpr bool is_ulrr_exercise(TrajectoryKind t) noexcept {
  return t == TrajectoryKind::kSquare || t == TrajectoryKind::kCircle || t == TrajectoryKind::kArc ||
         t == TrajectoryKind::kEight || t == TrajectoryKind::kCooperativeCircle;
}

// The paper's size of an exercise, the length a block's path_size_m replaces
// (the path is scaled about S by path_size_m / paper size): square side,
// circle and cooperative circle diameter, eight length, arc radius. 0 when
// the trajectory is not a ULRR exercise.
constexpr double ulrr_paper_size_m(TrajectoryKind t) noexcept {
  switch (t) {
    case TrajectoryKind::kSquare: return kUlrrSquareSide_m;
    case TrajectoryKind::kCircle:
    case TrajectoryKind::kCooperativeCircle: return 2.0 * kUlrrCircleRadius_m;
    case TrajectoryKind::kEight: return 2.0 * kUlrrEightHalfLength_m;
    case TrajectoryKind::kArc: return kUlrrArcRadius_m;
    default: return 0.0;
  }
}

// Axis-aligned box (m, base frame) holding an exercise's path at the given
// size (scaled about S); nullopt when t is not a ULRR exercise. The eight's
// box is half its length wide, which holds the lemniscate (a / sqrt 8 each
// side of its axis) with room to spare.
struct PathBox {
  double x_min = 0.0, x_max = 0.0, y_min = 0.0, y_max = 0.0;
};
std::optional<PathBox> ulrr_path_box(TrajectoryKind t, double size_m) noexcept;

// ---------------------------------------------------------- SPINDLE ADL tasks
// The reference of an ADL task, one period = one repetition
// (device/control/adl_profiles.hpp gives the shapes' formulas).
enum class AdlShape : std::uint8_t { kOutAndBack, kAlternating, kCircular };
struct AdlMotion {
  AdlShape shape = AdlShape::kOutAndBack;
  Axes amplitude_rad{};  // per task axis; for kCircular, [0] is the cone radius
  double period_s = 4.0;
};
// The preset of a task; kNone gives a zero motion of period 4 s.
AdlMotion adl_motion(AdlTask t) noexcept;
// The main amplitude (largest axis), rad.
double main_amplitude_rad(const AdlMotion& m) noexcept;
// Peak of |dq/dt| over the largest axis, rad/s.
double peak_speed_rad_s(const AdlMotion& m) noexcept;
// The task axes the motion turns (a circular motion turns both tilts).
std::array<bool, 3> moved_axes(const AdlMotion& m) noexcept;

// The virtual object of an ADL task in the admittance mode, per task axis:
// M qdd + B qd + K (q - q0) = f. object_axis marks the object's own degrees
// of freedom; the others hold the handle near neutral.
struct AdlObject {
  Axes inertia_kgm2{};
  Axes damping_Nms_rad{};
  Axes stiffness_Nm_rad{};
  std::array<bool, 3> object_axis{true, true, true};
};
AdlObject adl_object(AdlTask t) noexcept;

// ------------------------------------------------------ model capabilities
// The modes a prescription may ask for (the others are device states).
std::span<const ExerciseMode> prescribable_modes() noexcept;
// References of the passive-trajectory and assist-as-needed modes a model runs.
std::span<const TrajectoryKind> reference_trajectories(DeviceModel m) noexcept;
// References of the cooperative-spring mode (kNone: free).
std::span<const TrajectoryKind> spring_trajectories(DeviceModel m) noexcept;
// ADL tasks a model runs (profiles and admittance objects).
std::span<const AdlTask> adl_tasks(DeviceModel m) noexcept;

}  // namespace rehab::contract
