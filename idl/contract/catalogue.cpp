#include "idl/contract/catalogue.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace rehab::contract {

namespace {
constexpr double kPi = std::numbers::pi;
constexpr double kTwoPi = 2.0 * kPi;
constexpr double deg(double d) noexcept { return d * (kPi / 180.0); }
// 3 sqrt(3) / 4: the maximum of sin x - sin(2x) / 2 (the alternating shape).
constexpr double kAltNorm = 1.299038105676658;
}  // namespace

std::optional<PathBox> ulrr_path_box(TrajectoryKind t, double size_m) noexcept {
  // Boxes at the paper's size, relative to S (the points of catalogue.hpp).
  PathBox rel;
  switch (t) {
    case TrajectoryKind::kSquare: rel = {-0.1, 0.1, 0.0, 0.2}; break;
    case TrajectoryKind::kCircle: rel = {-0.1, 0.1, -0.04, 0.16}; break;  // x^2 + (y - 0.28)^2 = 0.1^2
    case TrajectoryKind::kArc: {
      // 45 .. 135 deg: x within +-r cos 45, y from S (the chords) to r (the top).
      const double h = kUlrrArcRadius_m * std::cos(45.0 * (kPi / 180.0));
      rel = {-h, h, 0.0, kUlrrArcRadius_m};
      break;
    }
    case TrajectoryKind::kEight: rel = {-0.05, 0.05, 0.0, 0.2}; break;  // half its length wide
    case TrajectoryKind::kCooperativeCircle: rel = {-0.1, 0.1, -0.1, 0.1}; break;
    default: return std::nullopt;
  }
  const double k = size_m / ulrr_paper_size_m(t);
  const double sy = kUlrrExerciseStart.y_m;
  return PathBox{k * rel.x_min, k * rel.x_max, sy + k * rel.y_min, sy + k * rel.y_max};
}

AdlMotion adl_motion(AdlTask t) noexcept {
  switch (t) {
    case AdlTask::kNone: break;
    case AdlTask::kJar:  // turn the lid about the handle axis, both ways
      return {AdlShape::kAlternating, {0.0, 0.0, deg(35.0)}, 4.0};
    case AdlTask::kLadle:  // stir counter-clockwise: the handle axis on a cone
      return {AdlShape::kCircular, {deg(15.0), 0.0, 0.0}, 3.0};
    case AdlTask::kPitcher:  // tip about base X and return
      return {AdlShape::kOutAndBack, {deg(35.0), 0.0, 0.0}, 6.0};
    case AdlTask::kBook:  // flip a page: tip about base Y with some turn about Z'
      return {AdlShape::kOutAndBack, {0.0, deg(-40.0), deg(15.0)}, 3.0};
    case AdlTask::kCup:  // tip about base Y and return
      return {AdlShape::kOutAndBack, {0.0, deg(40.0), 0.0}, 4.0};
    case AdlTask::kScrewdriver:  // tighten and loosen: large turns about Z'
      return {AdlShape::kAlternating, {0.0, 0.0, deg(60.0)}, 5.0};
  }
  return {AdlShape::kOutAndBack, {}, 4.0};
}

double main_amplitude_rad(const AdlMotion& m) noexcept {
  double a = 0.0;
  for (double v : m.amplitude_rad) a = std::max(a, std::abs(v));
  return a;
}

double peak_speed_rad_s(const AdlMotion& m) noexcept {
  const double A = main_amplitude_rad(m);
  if (m.period_s <= 0.0) return 0.0;
  switch (m.shape) {
    case AdlShape::kOutAndBack: return A * kPi / m.period_s;                      // A/2 * 2pi/T
    case AdlShape::kAlternating: return A * 2.0 / kAltNorm * kTwoPi / m.period_s;  // |f'| max 2 / c at x = pi
    case AdlShape::kCircular: return A * kTwoPi / m.period_s;                  // steady circle
  }
  return 0.0;
}

std::array<bool, 3> moved_axes(const AdlMotion& m) noexcept {
  if (m.shape == AdlShape::kCircular) return {true, true, false};
  return {m.amplitude_rad[0] != 0.0, m.amplitude_rad[1] != 0.0, m.amplitude_rad[2] != 0.0};
}

AdlObject adl_object(AdlTask t) noexcept {
  // Axes that are not the object's hold the handle near neutral.
  constexpr double kIc = 0.01, kBc = 0.5, kKc = 5.0;
  AdlObject a;
  a.inertia_kgm2 = {kIc, kIc, kIc};
  a.damping_Nms_rad = {kBc, kBc, kBc};
  a.stiffness_Nm_rad = {kKc, kKc, kKc};
  a.object_axis = {false, false, false};
  const auto own = [&a](std::size_t i, double inertia, double damping, double stiffness) {
    a.inertia_kgm2[i] = inertia;
    a.damping_Nms_rad[i] = damping;
    a.stiffness_Nm_rad[i] = stiffness;
    a.object_axis[i] = true;
  };
  switch (t) {
    case AdlTask::kNone:  // a free light object on every axis
      for (std::size_t i = 0; i < 3; ++i) own(i, 0.01, 0.2, 0.0);
      break;
    case AdlTask::kJar: own(2, 0.005, 0.3, 0.0); break;  // lid turning in its thread: damped, no spring
    case AdlTask::kLadle:  // spoon in a thick soup: viscous in both tilts
      own(0, 0.01, 0.6, 0.0);
      own(1, 0.01, 0.6, 0.0);
      break;
    case AdlTask::kPitcher: own(0, 0.03, 0.2, 1.0); break;  // 1 kg of water 0.1 m from the wrist
    case AdlTask::kBook:  // a page: light and springy
      own(1, 0.002, 0.05, 0.3);
      own(2, 0.002, 0.05, 0.3);
      break;
    case AdlTask::kCup: own(1, 0.008, 0.1, 0.4); break;  // a light pitcher
    case AdlTask::kScrewdriver: own(2, 0.003, 0.4, 0.0); break;  // screw friction: damped turning
  }
  return a;
}

namespace {
constexpr ExerciseMode kPrescribable[] = {ExerciseMode::kPassiveTrajectory, ExerciseMode::kCooperativeSpring,
                                          ExerciseMode::kAdmittance, ExerciseMode::kAssistAsNeeded,
                                          ExerciseMode::kRomAssessment};
constexpr TrajectoryKind kUlrrReferences[] = {TrajectoryKind::kSquare, TrajectoryKind::kCircle, TrajectoryKind::kArc,
                                              TrajectoryKind::kEight};
constexpr TrajectoryKind kSpindleReferences[] = {TrajectoryKind::kAdlProfile};
constexpr TrajectoryKind kUlrrSpring[] = {TrajectoryKind::kNone, TrajectoryKind::kCooperativeCircle};
constexpr TrajectoryKind kSpindleSpring[] = {TrajectoryKind::kNone};
constexpr AdlTask kSpindleAdl[] = {AdlTask::kJar, AdlTask::kLadle, AdlTask::kPitcher,
                                   AdlTask::kBook, AdlTask::kCup,   AdlTask::kScrewdriver};
}  // namespace

std::span<const ExerciseMode> prescribable_modes() noexcept { return kPrescribable; }

namespace {
// What one model runs.
struct ModelExercises {
  std::span<const TrajectoryKind> references;
  std::span<const TrajectoryKind> springs;
  std::span<const AdlTask> adl;
};
ModelExercises exercises_of(DeviceModel m) noexcept {
  switch (m) {
    case DeviceModel::kUlrr: return {kUlrrReferences, kUlrrSpring, {}};
    case DeviceModel::kSpindle: return {kSpindleReferences, kSpindleSpring, kSpindleAdl};
    case DeviceModel::kUnknown: break;
  }
  return {};
}
}  // namespace

std::span<const TrajectoryKind> reference_trajectories(DeviceModel m) noexcept { return exercises_of(m).references; }
std::span<const TrajectoryKind> spring_trajectories(DeviceModel m) noexcept { return exercises_of(m).springs; }
std::span<const AdlTask> adl_tasks(DeviceModel m) noexcept { return exercises_of(m).adl; }

}  // namespace rehab::contract
