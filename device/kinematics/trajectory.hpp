#pragma once
// Planar handle trajectories: the ULRR exercises of section 4.1 of
// ../shared/seeds/001_860867c23127c2df.txt, as fixed by
// ../shared/docs/kinematics-conventions.md, and a general path timer.
//
// Frame and units: the ULRR base frame (ulrr.hpp), X-Y horizontal, metres,
// seconds. The exercise geometry below is in millimetres as in the paper; its
// numbers are the exercise catalogue's (idl/contract/catalogue.hpp), which the
// clinic validates prescriptions against.
// Every exercise starts at S = (0, 220) mm and runs counter-clockwise:
//  - kSquare: S -> (100, 220) -> (100, 420) -> (-100, 420) -> (-100, 220) -> S
//    (side 200 mm, corners exact);
//  - kCircle (passive): line S -> (0, 380), then the circle
//    x^2 + (y - 280)^2 = 100^2 counter-clockwise from (0, 380), then a line
//    back to S;
//  - kArc: line S -> (50 sqrt2, 220 + 50 sqrt2), the arc of radius 100 about
//    (0, 220) counter-clockwise from 45 to 135 deg (equation 14 read as
//    centred on S), line back to S;
//  - kCooperativeCircle: line S -> (0, 320), then x^2 + (y - 220)^2 = 100^2
//    counter-clockwise from (0, 320), then a line back to S;
//  - kEight, the curve eight, which the paper does not give numerically: a
//    lemniscate of BERNOULLI, (x^2 + y^2)^2 = a^2 (x^2 - y^2) in its own
//    frame, with a = 100 mm and its long axis along Y: 200 mm from S (its
//    lower tip, tangent along +X) to (0, 420), the span of the square and of
//    the circle, crossing at (0, 320), 70.7 mm wide. No entry line is needed;
//    the lower lobe runs counter-clockwise, so the upper lobe necessarily runs
//    clockwise. Bernoulli rather than Gerono because, at the same length, its
//    curvature grows steadily from zero at the crossing to 3 / a at the tips
//    (radius 33 mm), whereas Gerono's peaks at 4.8 / a on the shoulders of
//    the lobes (radius 21 mm): at the paper's 100 mm/s the centripetal
//    acceleration stays at 0.3 m/s^2, so the eight runs at 100 mm/s like
//    the other exercises within the default 0.5 m/s^2 bound (Gerono would
//    have to slow to 86 mm/s), and its arc length element has the closed
//    form ds = a dt / sqrt(1 + sin^2 t).
// `laps` repeats the loop ("circularly" in the paper); the circles repeat
// the turn and keep one entry and one exit line; the path returns to S.
//
// Timing. The geometry is never altered to smooth the motion (no corner
// blending): the handle stops at every junction of segments (consecutive
// collinear lines merge into one, so it runs through their junction) and
// each stop-to-stop piece gets a jerk-limited (S-curve) speed profile s(t):
// |d3s/dt3| <= jerk_max, |d2s/dt2| <= a_t, ds/dt <= v. Velocity and
// acceleration are therefore continuous everywhere (both zero at a stop) and
// |acceleration| <= accel_max everywhere: on a curved piece the cruise speed
// is v = min(speed, sqrt(accel_max / (sqrt2 kappa_max))) and the tangential
// limit a_t = sqrt(accel_max^2 - (v^2 kappa_max)^2), so the centripetal and
// tangential parts together stay within accel_max. On straight lines the
// handle cruises at exactly `speed` (the paper's 100 mm/s by default) once
// the ramp is over; a piece too short to reach it peaks below.
//
// Thread and real-time safety: a Trajectory is immutable after construction
// (which allocates); sample() is const, thread-safe, allocation-free and
// bounded in time (lemniscate pieces: at most 8 Newton steps of an
// arc-length inversion). sample_at_rate() allocates its result.
#include <optional>
#include <string_view>
#include <variant>
#include <vector>

#include <Eigen/Core>

#include "device/core/result.hpp"

namespace rehab::kin {

using TrajVec2 = Eigen::Vector2d;

struct PathLine {
  TrajVec2 from_m = TrajVec2::Zero();
  TrajVec2 to_m = TrajVec2::Zero();
};

// Circular arc about centre; angles from +X; sweep > 0 counter-clockwise,
// |sweep| may exceed 2 pi (several turns).
struct PathArc {
  TrajVec2 centre_m = TrajVec2::Zero();
  double radius_m = 0.0;
  double start_rad = 0.0;
  double sweep_rad = 0.0;
};

// Lemniscate of Bernoulli, p(t) = c - xi(t) e + eta(t) n with
// xi = a cos t / (1 + sin^2 t), eta = a sin t cos t / (1 + sin^2 t), e the
// unit axis, n = e turned clockwise by 90 deg, t from 0 to 2 pi turns: from
// the tip c - a e through the centre (the crossing) to the tip c + a e and
// back; the first lobe runs counter-clockwise.
struct PathLemniscate {
  TrajVec2 centre_m = TrajVec2::Zero();
  double half_length_m = 0.0;             // a: centre to tip
  TrajVec2 axis = TrajVec2(0.0, 1.0);     // e (normalised when timed)
  double turns = 1.0;                     // (0, 1000]
};

using PathSegment = std::variant<PathLine, PathArc, PathLemniscate>;

struct TrajectoryOptions {
  double speed_m_s = 0.1;       // path speed; the paper's 100 mm/s on straight lines
  double accel_max_m_s2 = 0.5;  // bound on |acceleration| (tangential + centripetal)
  double jerk_max_m_s3 = 5.0;   // bound on the tangential jerk
  int laps = 1;                 // repetitions of the exercise loop, 1..1000

  // Speed in (0, 1] m/s, acceleration in (0, 20] m/s^2, jerk in (0, 1000] m/s^3.
  Status validate() const;
};

// Rest-to-rest jerk-limited speed profile along a path of given length:
// jerk +j, (constant acceleration), jerk -j, cruise, then the mirror image.
// When the length is too short for the cruise speed (or the acceleration
// for the speed) the peak is lowered: the profile never exceeds its limits.
struct SCurveProfile {
  double length_m = 0.0;
  double peak_speed_m_s = 0.0;
  double peak_accel_m_s2 = 0.0;
  double jerk_m_s3 = 0.0;
  double t_jerk_s = 0.0;    // each jerk phase
  double t_const_s = 0.0;   // constant-acceleration phase
  double t_accel_s = 0.0;   // whole acceleration phase = 2 t_jerk + t_const
  double t_cruise_s = 0.0;
  double duration_s = 0.0;  // 2 t_accel + t_cruise
  double d_accel_m = 0.0;   // distance of the acceleration phase

  // length > 0, v, a, j > 0 (checked by the callers).
  static SCurveProfile make(double length_m, double v_m_s, double a_m_s2, double j_m_s3);
  struct State {
    double s_m = 0.0;     // distance along the path
    double v_m_s = 0.0;   // ds/dt
    double a_m_s2 = 0.0;  // d2s/dt2
  };
  // Clamped to [0, duration]: s(0) = 0 and s(duration) = length exactly.
  State at(double t_s) const;
};

// One stop-to-stop piece of a timed trajectory.
struct TrajectorySegment {
  PathSegment path;
  TrajVec2 start_m = TrajVec2::Zero();
  TrajVec2 end_m = TrajVec2::Zero();
  double length_m = 0.0;
  double s_start_m = 0.0;  // arc length before this piece
  double t_start_s = 0.0;
  double duration_s = 0.0;
  double cruise_speed_m_s = 0.0;  // speed limit of this piece
  double peak_speed_m_s = 0.0;    // reached speed (below cruise on a short piece)
  double tangential_accel_m_s2 = 0.0;
  double max_curvature_1_m = 0.0;
  SCurveProfile profile;
};

struct TrajectorySample {
  double t_s = 0.0;
  TrajVec2 p_m = TrajVec2::Zero();
  TrajVec2 v_m_s = TrajVec2::Zero();
  TrajVec2 a_m_s2 = TrajVec2::Zero();
  double s_m = 0.0;  // arc length travelled since the start
  int segment = 0;   // index into segments()
};

class Trajectory {
 public:
  // Times a continuous chain of segments (each starts where the previous one
  // ends, within 1 um). Errors name the offending segment.
  static Result<Trajectory> from_path(const std::vector<PathSegment>& path,
                                      const TrajectoryOptions& opt = {});

  double duration_s() const { return duration_; }
  double length_m() const { return length_; }
  TrajVec2 start_m() const;
  TrajVec2 end_m() const;
  const std::vector<TrajectorySegment>& segments() const { return segments_; }
  const TrajectoryOptions& options() const { return opt_; }

  // State at time t [s]; t is clamped to [0, duration] (at rest outside;
  // NaN reads as 0).
  TrajectorySample sample(double t_s) const;
  // Samples at t_k = k / rate for k = 0 .. ceil(duration * rate): a uniform
  // time grid whose last sample holds the end point at rest. Rate in
  // (0, 100000] Hz, at most 10^7 samples.
  Result<std::vector<TrajectorySample>> sample_at_rate(double rate_hz) const;

  // Arc-length table of one lap of a lemniscate piece (for its inversion).
  struct ArcLengthTable {
    double lap_length_m = 0.0;
    std::vector<double> cumulative_m;  // s at t = k h, k = 0..N
  };

 private:
  Trajectory() = default;
  TrajectoryOptions opt_;
  std::vector<TrajectorySegment> segments_;
  std::vector<ArcLengthTable> tables_;  // one per segment (empty unless a lemniscate)
  double duration_ = 0.0;
  double length_ = 0.0;
};

enum class UlrrExercise { kSquare, kCircle, kArc, kEight, kCooperativeCircle };

// "square", "circle", "arc", "eight", "coop-circle".
std::string_view to_string(UlrrExercise e);
std::optional<UlrrExercise> parse_ulrr_exercise(std::string_view name);

// The start point S = (0, 0.22) m shared by every exercise.
TrajVec2 ulrr_exercise_start_m();
// The path of an exercise (metres), laps >= 1.
std::vector<PathSegment> ulrr_exercise_path(UlrrExercise e, int laps = 1);
// The timed exercise.
Result<Trajectory> make_ulrr_trajectory(UlrrExercise e, const TrajectoryOptions& opt = {});

}  // namespace rehab::kin
