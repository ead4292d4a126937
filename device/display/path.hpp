#pragma once
// Target paths of ULRR blocks for the top view, and the distance of the
// handle to them (the score's "on the path" test).
//
// Frame and units: the ULRR base frame, X-Y horizontal, metres
// (device/kinematics/trajectory.hpp). The geometry is that of
// rehab::kin::ulrr_exercise_path (section 4.1 of the ULRR paper), sampled
// finely enough for a screen (chord error below 0.1 mm). A block's
// path_size_m > 0 scales the paper's exercise about the start point S so
// that its characteristic size (square side, circle diameter, twice the arc
// radius, the eight's length; all 0.2 m in the paper) becomes path_size_m.
//
// Pure functions; thread-safe; allocate (not for a control loop).
#include <array>
#include <optional>
#include <vector>

#include "exercise.h"

namespace rehab::display {

using Point2 = std::array<double, 2>;  // x_m, y_m

// The characteristic size of every exercise of the paper.
inline constexpr double kPaperPathSize_m = 0.2;

// The exercise a block draws, if any: its trajectory kind, or the
// cooperative circle for a cooperative-spring block that names none.
std::optional<msg::TrajectoryKind> drawn_trajectory(const msg::ExerciseBlock& block);

// Polyline of the block's target path; empty when the block has none
// (SPINDLE ADL blocks, hold, idle, ROM assessment).
std::vector<Point2> target_path(const msg::ExerciseBlock& block);

// Shortest distance from p to the polyline (to its single point if it has
// one); +infinity for an empty polyline.
double distance_to_polyline(const std::vector<Point2>& path, const Point2& p);

}  // namespace rehab::display
