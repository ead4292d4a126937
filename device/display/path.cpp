#include "device/display/path.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <variant>

#include "device/kinematics/trajectory.hpp"

namespace rehab::display {

namespace {

constexpr double kArcStep_rad = std::numbers::pi / 90.0;  // 2 deg: chord error < 0.02 mm at r = 0.1 m
constexpr int kLemniscateStepsPerTurn = 720;

std::optional<kin::UlrrExercise> exercise_of(msg::TrajectoryKind k) {
  switch (k) {
    case msg::TRAJECTORY_SQUARE: return kin::UlrrExercise::kSquare;
    case msg::TRAJECTORY_CIRCLE: return kin::UlrrExercise::kCircle;
    case msg::TRAJECTORY_ARC: return kin::UlrrExercise::kArc;
    case msg::TRAJECTORY_EIGHT: return kin::UlrrExercise::kEight;
    case msg::TRAJECTORY_COOPERATIVE_CIRCLE: return kin::UlrrExercise::kCooperativeCircle;
    default: return std::nullopt;
  }
}

void push(std::vector<Point2>& out, double x, double y) {
  // Skip repeats where one segment ends and the next starts.
  if (!out.empty() && std::abs(out.back()[0] - x) < 1e-9 && std::abs(out.back()[1] - y) < 1e-9) return;
  out.push_back({x, y});
}

}  // namespace

std::optional<msg::TrajectoryKind> drawn_trajectory(const msg::ExerciseBlock& block) {
  if (exercise_of(block.trajectory())) return block.trajectory();
  if (block.mode() == msg::EXERCISE_MODE_COOPERATIVE_SPRING) return msg::TRAJECTORY_COOPERATIVE_CIRCLE;
  return std::nullopt;
}

std::vector<Point2> target_path(const msg::ExerciseBlock& block) {
  std::vector<Point2> out;
  const auto kind = drawn_trajectory(block);
  if (!kind) return out;
  for (const auto& seg : kin::ulrr_exercise_path(*exercise_of(*kind), 1)) {
    if (const auto* line = std::get_if<kin::PathLine>(&seg)) {
      push(out, line->from_m.x(), line->from_m.y());
      push(out, line->to_m.x(), line->to_m.y());
    } else if (const auto* arc = std::get_if<kin::PathArc>(&seg)) {
      const int n = std::max(2, static_cast<int>(std::ceil(std::abs(arc->sweep_rad) / kArcStep_rad)));
      for (int i = 0; i <= n; ++i) {
        const double a = arc->start_rad + arc->sweep_rad * i / n;
        push(out, arc->centre_m.x() + arc->radius_m * std::cos(a), arc->centre_m.y() + arc->radius_m * std::sin(a));
      }
    } else if (const auto* lem = std::get_if<kin::PathLemniscate>(&seg)) {
      const kin::TrajVec2 e = lem->axis.normalized();
      const kin::TrajVec2 nrm(e.y(), -e.x());  // e turned clockwise by 90 deg
      const double a = lem->half_length_m;
      const int n = std::max(8, static_cast<int>(std::ceil(kLemniscateStepsPerTurn * lem->turns)));
      for (int i = 0; i <= n; ++i) {
        const double t = 2.0 * std::numbers::pi * lem->turns * i / n;
        const double d = 1.0 + std::sin(t) * std::sin(t);
        const double xi = a * std::cos(t) / d;
        const double eta = a * std::sin(t) * std::cos(t) / d;
        const kin::TrajVec2 p = lem->centre_m - xi * e + eta * nrm;
        push(out, p.x(), p.y());
      }
    }
  }
  if (block.path_size_m() > 0.0) {
    const kin::TrajVec2 s = kin::ulrr_exercise_start_m();
    const double k = block.path_size_m() / kPaperPathSize_m;
    for (auto& p : out) {
      p[0] = s.x() + k * (p[0] - s.x());
      p[1] = s.y() + k * (p[1] - s.y());
    }
  }
  return out;
}

double distance_to_polyline(const std::vector<Point2>& path, const Point2& p) {
  if (path.empty()) return std::numeric_limits<double>::infinity();
  if (path.size() == 1) return std::hypot(p[0] - path[0][0], p[1] - path[0][1]);
  double best2 = std::numeric_limits<double>::infinity();
  for (std::size_t i = 1; i < path.size(); ++i) {
    const double ax = path[i - 1][0], ay = path[i - 1][1];
    const double dx = path[i][0] - ax, dy = path[i][1] - ay;
    const double len2 = dx * dx + dy * dy;
    double t = len2 > 0.0 ? ((p[0] - ax) * dx + (p[1] - ay) * dy) / len2 : 0.0;
    t = std::clamp(t, 0.0, 1.0);
    const double ex = ax + t * dx - p[0], ey = ay + t * dy - p[1];
    best2 = std::min(best2, ex * ex + ey * ey);
  }
  return std::sqrt(best2);
}

}  // namespace rehab::display
