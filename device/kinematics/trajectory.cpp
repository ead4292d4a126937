// Planar trajectories and their S-curve timing: see trajectory.hpp.
#include "device/kinematics/trajectory.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <string>

#include "idl/contract/catalogue.hpp"
#include "device/core/units.hpp"

namespace rehab::kin {

namespace {

using Vec2 = TrajVec2;

constexpr double kTwoPi = 2.0 * kPi;
constexpr double kJoinTolerance_m = 1e-6;   // segment chain continuity
constexpr double kMinLength_m = 1e-9;       // shorter segments are rejected
constexpr double kCollinear = 1e-12;        // |sin| between merged line directions
constexpr int kTableIntervals = 256;        // arc-length table per lap
constexpr int kCurvatureSamples = 4096;
constexpr int kMaxNewton = 8;
constexpr std::size_t kMaxSamples = 10'000'000;

// 8-point Gauss-Legendre on [-1, 1]: exact for degree 15, so each table
// interval (2 pi / 256 of a lap of a smooth integrand) is integrated to
// rounding.
constexpr std::array<double, 4> kGlNodes = {0.1834346424956498, 0.5255324099163290,
                                            0.7966664774136267, 0.9602898564975363};
constexpr std::array<double, 4> kGlWeights = {0.3626837833783620, 0.3137066458778873,
                                              0.2223810344533745, 0.1012285362903763};

double cross(const Vec2& a, const Vec2& b) { return a.x() * b.y() - a.y() * b.x(); }

std::string mm(const Vec2& p) {
  char buf[96];
  std::snprintf(buf, sizeof buf, "(%.3f, %.3f) mm", m_to_mm(p.x()), m_to_mm(p.y()));
  return buf;
}

// Point, unit tangent and curvature vector d2p/ds2 at arc length s.
struct Frame {
  Vec2 p = Vec2::Zero();
  Vec2 t = Vec2::Zero();
  Vec2 k = Vec2::Zero();
};

// ---- lemniscate of Bernoulli ---------------------------------------------------

struct LemniscateBasis {
  Vec2 c, e, n;
  double a;
};

LemniscateBasis basis(const PathLemniscate& g) {
  const Vec2 e = g.axis.normalized();
  return LemniscateBasis{g.centre_m, e, Vec2(e.y(), -e.x()), g.half_length_m};
}

// Position and the first two derivatives in t. Each coordinate is N(t) / D(t)
// with D = 1 + sin^2 t: f' = (N' - D' f) / D, f'' = (N'' - 2 D' f' - D'' f) / D.
struct LemniscatePoint {
  Vec2 p, d1, d2;
};

LemniscatePoint lemniscate_at(const LemniscateBasis& b, double t) {
  const double st = std::sin(t), ct = std::cos(t);
  const double s2 = 2.0 * st * ct, c2 = ct * ct - st * st;
  const double d = 1.0 + st * st, dd = s2, ddd = 2.0 * c2;
  // xi = a cos t / D (along -e), eta = a sin t cos t / D (along n).
  const double xi = b.a * ct / d;
  const double xi1 = (-b.a * st - dd * xi) / d;
  const double xi2 = (-b.a * ct - 2.0 * dd * xi1 - ddd * xi) / d;
  const double eta = 0.5 * b.a * s2 / d;
  const double eta1 = (b.a * c2 - dd * eta) / d;
  const double eta2 = (-2.0 * b.a * s2 - 2.0 * dd * eta1 - ddd * eta) / d;
  return LemniscatePoint{b.c - xi * b.e + eta * b.n, -xi1 * b.e + eta1 * b.n, -xi2 * b.e + eta2 * b.n};
}

// |p'(t)| = a / sqrt(1 + sin^2 t) (never zero: the curve is regular).
double lemniscate_speed(const LemniscateBasis& b, double t) {
  const double st = std::sin(t);
  return b.a / std::sqrt(1.0 + st * st);
}

// Integral of |p'| over [t0, t1] (any order), one Gauss-Legendre rule.
double lemniscate_arc(const LemniscateBasis& b, double t0, double t1) {
  const double half = 0.5 * (t1 - t0);
  const double mid = 0.5 * (t1 + t0);
  double sum = 0.0;
  for (std::size_t i = 0; i < kGlNodes.size(); ++i) {
    sum += kGlWeights[i] * (lemniscate_speed(b, mid - half * kGlNodes[i]) +
                            lemniscate_speed(b, mid + half * kGlNodes[i]));
  }
  return half * sum;
}

Trajectory::ArcLengthTable lemniscate_table(const LemniscateBasis& b) {
  Trajectory::ArcLengthTable t;
  const double h = kTwoPi / kTableIntervals;
  t.cumulative_m.resize(kTableIntervals + 1);
  t.cumulative_m[0] = 0.0;
  for (int i = 0; i < kTableIntervals; ++i) {
    t.cumulative_m[static_cast<std::size_t>(i) + 1] =
        t.cumulative_m[static_cast<std::size_t>(i)] + lemniscate_arc(b, i * h, (i + 1) * h);
  }
  t.lap_length_m = t.cumulative_m.back();
  return t;
}

double lemniscate_length(const PathLemniscate& g, const Trajectory::ArcLengthTable& t) {
  const double whole = std::floor(g.turns);
  const double frac_t = (g.turns - whole) * kTwoPi;
  double s = whole * t.lap_length_m;
  if (frac_t > 0.0) {
    const double h = kTwoPi / kTableIntervals;
    const auto i = static_cast<std::size_t>(std::min(kTableIntervals - 1, static_cast<int>(frac_t / h)));
    s += t.cumulative_m[i] + lemniscate_arc(basis(g), static_cast<double>(i) * h, frac_t);
  }
  return s;
}

double lemniscate_max_curvature(const PathLemniscate& g) {
  const LemniscateBasis b = basis(g);
  double kmax = 0.0;
  for (int i = 0; i < kCurvatureSamples; ++i) {
    const LemniscatePoint q = lemniscate_at(b, kTwoPi * i / kCurvatureSamples);
    const double sp = q.d1.norm();
    kmax = std::max(kmax, std::abs(cross(q.d1, q.d2)) / (sp * sp * sp));
  }
  return kmax * (1.0 + 1e-6);  // sampling can only under-estimate the maximum
}

Frame lemniscate_frame(const PathLemniscate& g, const Trajectory::ArcLengthTable& t, double s) {
  const LemniscateBasis b = basis(g);
  const double h = kTwoPi / kTableIntervals;
  const double lap = std::floor(s / t.lap_length_m);
  const double rest = std::clamp(s - lap * t.lap_length_m, 0.0, t.lap_length_m);
  // Interval of the table holding rest, then Newton on s(t) = rest with
  // ds/dt = |p'(t)| > 0.
  const auto it = std::upper_bound(t.cumulative_m.begin(), t.cumulative_m.end(), rest);
  const auto i = static_cast<std::size_t>(
      std::clamp<std::ptrdiff_t>(it - t.cumulative_m.begin() - 1, 0, kTableIntervals - 1));
  const double t0 = static_cast<double>(i) * h;
  const double span = t.cumulative_m[i + 1] - t.cumulative_m[i];
  double u = t0 + h * (rest - t.cumulative_m[i]) / span;
  for (int k = 0; k < kMaxNewton; ++k) {
    const double f = t.cumulative_m[i] + lemniscate_arc(b, t0, u) - rest;
    const double step = f / lemniscate_speed(b, u);
    u -= step;
    // Quadratic convergence with |s'' / 2 s'| < 0.2: after a step below
    // 1e-8 rad the remaining error is below 1e-17 rad; stop without the
    // confirming evaluation (usually 2 steps from the table's guess).
    if (std::abs(step) < 1e-8) break;
  }
  const LemniscatePoint q = lemniscate_at(b, u);
  Frame fr;
  fr.p = q.p;
  const double sp2 = q.d1.squaredNorm();
  fr.t = q.d1 / std::sqrt(sp2);
  fr.k = (q.d2 - q.d2.dot(fr.t) * fr.t) / sp2;
  return fr;
}

// ---- generic segment evaluation ------------------------------------------

Vec2 start_of(const PathSegment& seg) {
  if (const auto* l = std::get_if<PathLine>(&seg)) return l->from_m;
  if (const auto* a = std::get_if<PathArc>(&seg)) {
    return a->centre_m + a->radius_m * Vec2(std::cos(a->start_rad), std::sin(a->start_rad));
  }
  const auto& g = std::get<PathLemniscate>(seg);
  return lemniscate_at(basis(g), 0.0).p;
}

Vec2 end_of(const PathSegment& seg) {
  if (const auto* l = std::get_if<PathLine>(&seg)) return l->to_m;
  if (const auto* a = std::get_if<PathArc>(&seg)) {
    const double phi = a->start_rad + a->sweep_rad;
    return a->centre_m + a->radius_m * Vec2(std::cos(phi), std::sin(phi));
  }
  const auto& g = std::get<PathLemniscate>(seg);
  return lemniscate_at(basis(g), kTwoPi * g.turns).p;
}

Frame frame_at(const TrajectorySegment& seg, const Trajectory::ArcLengthTable& table, double s) {
  Frame f;
  if (const auto* l = std::get_if<PathLine>(&seg.path)) {
    const Vec2 d = l->to_m - l->from_m;
    f.p = s >= seg.length_m ? l->to_m : Vec2(l->from_m + (s / seg.length_m) * d);  // corners exact
    f.t = d / seg.length_m;
    return f;
  }
  if (const auto* a = std::get_if<PathArc>(&seg.path)) {
    const double dir = a->sweep_rad > 0.0 ? 1.0 : -1.0;
    const double phi = s >= seg.length_m ? a->start_rad + a->sweep_rad
                                         : a->start_rad + dir * s / a->radius_m;
    const Vec2 radial(std::cos(phi), std::sin(phi));
    f.p = a->centre_m + a->radius_m * radial;
    f.t = dir * Vec2(-radial.y(), radial.x());
    f.k = -radial / a->radius_m;
    return f;
  }
  return lemniscate_frame(std::get<PathLemniscate>(seg.path), table, s);
}

Status validate_segment(const PathSegment& seg, std::size_t index) {
  const std::string where = "trajectory segment " + std::to_string(index) + ": ";
  if (const auto* l = std::get_if<PathLine>(&seg)) {
    if (!l->from_m.allFinite() || !l->to_m.allFinite()) return error(where + "line end points not finite");
    if ((l->to_m - l->from_m).norm() < kMinLength_m) return error(where + "line of zero length at " + mm(l->from_m));
    return {};
  }
  if (const auto* a = std::get_if<PathArc>(&seg)) {
    if (!a->centre_m.allFinite() || !std::isfinite(a->radius_m) || !std::isfinite(a->start_rad) ||
        !std::isfinite(a->sweep_rad)) {
      return error(where + "arc parameters not finite");
    }
    if (a->radius_m <= 0.0) return error(where + "arc radius must be positive");
    if (a->radius_m * std::abs(a->sweep_rad) < kMinLength_m) return error(where + "arc of zero length");
    return {};
  }
  const auto& g = std::get<PathLemniscate>(seg);
  if (!g.centre_m.allFinite() || !g.axis.allFinite() || !std::isfinite(g.half_length_m) ||
      !std::isfinite(g.turns)) {
    return error(where + "lemniscate parameters not finite");
  }
  if (g.half_length_m <= 0.0) return error(where + "lemniscate half length must be positive");
  if (g.axis.norm() < 1e-12) return error(where + "lemniscate axis must be a non-zero vector");
  if (!(g.turns > 0.0) || g.turns > 1000.0) return error(where + "lemniscate turns must lie in (0, 1000]");
  return {};
}

}  // namespace

// ---- S-curve ----------------------------------------------------------------

SCurveProfile SCurveProfile::make(double length_m, double v, double a, double j) {
  SCurveProfile p;
  p.length_m = length_m;
  p.jerk_m_s3 = j;
  // Acceleration phase from rest to speed w: trapezoidal acceleration when
  // w j >= a^2 (a is reached), triangular otherwise (peak sqrt(w j)).
  const auto set_accel_phase = [&](double w) {
    p.peak_speed_m_s = w;
    if (w * j >= a * a) {
      p.peak_accel_m_s2 = a;
      p.t_jerk_s = a / j;
      p.t_const_s = std::max(0.0, w / a - a / j);
    } else {
      p.peak_accel_m_s2 = std::sqrt(w * j);
      p.t_jerk_s = p.peak_accel_m_s2 / j;
      p.t_const_s = 0.0;
    }
    p.t_accel_s = 2.0 * p.t_jerk_s + p.t_const_s;
    // The phase is point-symmetric about its middle: mean speed w / 2.
    p.d_accel_m = 0.5 * w * p.t_accel_s;
  };
  set_accel_phase(v);
  if (2.0 * p.d_accel_m > length_m) {
    // Too short to reach v: the peak w solves 2 d_accel(w) = length.
    double w = 0.5 * a * (-a / j + std::sqrt(a * a / (j * j) + 4.0 * length_m / a));
    if (w * j < a * a) w = std::cbrt(0.25 * length_m * length_m * j);  // (L sqrt(j) / 2)^(2/3)
    set_accel_phase(std::min(w, v));
    p.t_cruise_s = std::max(0.0, (length_m - 2.0 * p.d_accel_m) / p.peak_speed_m_s);
  } else {
    p.t_cruise_s = (length_m - 2.0 * p.d_accel_m) / v;
  }
  p.duration_s = 2.0 * p.t_accel_s + p.t_cruise_s;
  return p;
}

SCurveProfile::State SCurveProfile::at(double t_s) const {
  const double j = jerk_m_s3;
  const double ap = peak_accel_m_s2;
  const double vp = peak_speed_m_s;
  // Acceleration phase at tau in [0, t_accel].
  const auto accel = [&](double tau) {
    if (tau <= t_jerk_s) return State{j * tau * tau * tau / 6.0, 0.5 * j * tau * tau, j * tau};
    if (tau <= t_jerk_s + t_const_s) {
      const double u = tau - t_jerk_s;
      const double v1 = 0.5 * j * t_jerk_s * t_jerk_s;
      const double s1 = j * t_jerk_s * t_jerk_s * t_jerk_s / 6.0;
      return State{s1 + v1 * u + 0.5 * ap * u * u, v1 + ap * u, ap};
    }
    const double w = std::max(0.0, t_accel_s - tau);  // mirror of the first jerk phase
    return State{d_accel_m - vp * w + j * w * w * w / 6.0, vp - 0.5 * j * w * w, j * w};
  };
  if (!(t_s > 0.0)) return State{0.0, 0.0, 0.0};
  if (t_s >= duration_s) return State{length_m, 0.0, 0.0};
  if (t_s < t_accel_s) return accel(t_s);
  if (t_s < t_accel_s + t_cruise_s) return State{d_accel_m + vp * (t_s - t_accel_s), vp, 0.0};
  const State m = accel(duration_s - t_s);  // deceleration mirrors acceleration
  return State{length_m - m.s_m, m.v_m_s, -m.a_m_s2};
}

// ---- options ---------------------------------------------------------------

Status TrajectoryOptions::validate() const {
  char buf[160];
  if (!std::isfinite(speed_m_s) || speed_m_s <= 0.0 || speed_m_s > 1.0) {
    std::snprintf(buf, sizeof buf, "trajectory speed %g mm/s must lie in (0, 1000] mm/s", m_to_mm(speed_m_s));
    return error(buf);
  }
  if (!std::isfinite(accel_max_m_s2) || accel_max_m_s2 <= 0.0 || accel_max_m_s2 > 20.0) {
    std::snprintf(buf, sizeof buf, "trajectory acceleration limit %g mm/s^2 must lie in (0, 20000] mm/s^2",
                  m_to_mm(accel_max_m_s2));
    return error(buf);
  }
  if (!std::isfinite(jerk_max_m_s3) || jerk_max_m_s3 <= 0.0 || jerk_max_m_s3 > 1000.0) {
    std::snprintf(buf, sizeof buf, "trajectory jerk limit %g mm/s^3 must lie in (0, 1e6] mm/s^3",
                  m_to_mm(jerk_max_m_s3));
    return error(buf);
  }
  if (laps < 1 || laps > 1000) return error("trajectory laps " + std::to_string(laps) + " must lie in 1..1000");
  return {};
}

// ---- Trajectory --------------------------------------------------------------

Result<Trajectory> Trajectory::from_path(const std::vector<PathSegment>& path, const TrajectoryOptions& opt) {
  if (auto s = opt.validate(); !s) return tl::unexpected(s.error());
  if (path.empty()) return error("trajectory: empty path");
  std::vector<PathSegment> merged;
  merged.reserve(path.size());
  for (std::size_t i = 0; i < path.size(); ++i) {
    if (auto s = validate_segment(path[i], i); !s) return tl::unexpected(s.error());
    if (i > 0) {
      const Vec2 gap = start_of(path[i]) - end_of(path[i - 1]);
      if (gap.norm() > kJoinTolerance_m) {
        return error("trajectory segment " + std::to_string(i) + " starts at " + mm(start_of(path[i])) +
                     ", not where segment " + std::to_string(i - 1) + " ends " + mm(end_of(path[i - 1])));
      }
    }
    // Consecutive collinear lines in the same sense are one straight run.
    const auto* cur = std::get_if<PathLine>(&path[i]);
    auto* prev = merged.empty() ? nullptr : std::get_if<PathLine>(&merged.back());
    if (cur && prev) {
      const Vec2 d0 = (prev->to_m - prev->from_m).normalized();
      const Vec2 d1 = (cur->to_m - cur->from_m).normalized();
      if (std::abs(cross(d0, d1)) < kCollinear && d0.dot(d1) > 0.0) {
        prev->to_m = cur->to_m;
        continue;
      }
    }
    merged.push_back(path[i]);
  }

  Trajectory traj;
  traj.opt_ = opt;
  traj.segments_.reserve(merged.size());
  traj.tables_.reserve(merged.size());
  double t = 0.0;
  double s = 0.0;
  for (const PathSegment& seg : merged) {
    TrajectorySegment ts;
    ts.path = seg;
    ts.start_m = start_of(seg);
    ts.end_m = end_of(seg);
    ArcLengthTable table;
    if (const auto* l = std::get_if<PathLine>(&seg)) {
      ts.length_m = (l->to_m - l->from_m).norm();
      ts.max_curvature_1_m = 0.0;
    } else if (const auto* a = std::get_if<PathArc>(&seg)) {
      ts.length_m = a->radius_m * std::abs(a->sweep_rad);
      ts.max_curvature_1_m = 1.0 / a->radius_m;
    } else {
      const auto& g = std::get<PathLemniscate>(seg);
      table = lemniscate_table(basis(g));
      ts.length_m = lemniscate_length(g, table);
      ts.max_curvature_1_m = lemniscate_max_curvature(g);
    }
    // Cruise speed and tangential limit keep |a| = |a_t T + v^2 k| <= a_max.
    double v = opt.speed_m_s;
    double a_t = opt.accel_max_m_s2;
    if (ts.max_curvature_1_m > 0.0) {
      v = std::min(v, std::sqrt(opt.accel_max_m_s2 / (std::sqrt(2.0) * ts.max_curvature_1_m)));
      const double a_n = v * v * ts.max_curvature_1_m;
      a_t = std::sqrt(std::max(0.0, opt.accel_max_m_s2 * opt.accel_max_m_s2 - a_n * a_n));
    }
    ts.cruise_speed_m_s = v;
    ts.tangential_accel_m_s2 = a_t;
    ts.profile = SCurveProfile::make(ts.length_m, v, a_t, opt.jerk_max_m_s3);
    ts.peak_speed_m_s = ts.profile.peak_speed_m_s;
    ts.duration_s = ts.profile.duration_s;
    ts.t_start_s = t;
    ts.s_start_m = s;
    t += ts.duration_s;
    s += ts.length_m;
    traj.segments_.push_back(std::move(ts));
    traj.tables_.push_back(std::move(table));
  }
  traj.duration_ = t;
  traj.length_ = s;
  return traj;
}

TrajVec2 Trajectory::start_m() const { return segments_.front().start_m; }
TrajVec2 Trajectory::end_m() const { return segments_.back().end_m; }

TrajectorySample Trajectory::sample(double t_s) const {
  const double t = std::isnan(t_s) ? 0.0 : std::clamp(t_s, 0.0, duration_);
  const auto it = std::upper_bound(segments_.begin(), segments_.end(), t,
                                   [](double v, const TrajectorySegment& s) { return v < s.t_start_s; });
  const auto idx = static_cast<std::size_t>(
      std::clamp<std::ptrdiff_t>(it - segments_.begin() - 1, 0, static_cast<std::ptrdiff_t>(segments_.size()) - 1));
  const TrajectorySegment& seg = segments_[idx];
  // At the end, exactly at rest (t - t_start may round below the duration).
  const double local = t >= duration_ ? seg.duration_s : t - seg.t_start_s;
  const SCurveProfile::State st = seg.profile.at(local);
  const Frame f = frame_at(seg, tables_[idx], st.s_m);
  TrajectorySample out;
  out.t_s = t;
  out.p_m = f.p;
  out.v_m_s = st.v_m_s * f.t;
  out.a_m_s2 = st.a_m_s2 * f.t + st.v_m_s * st.v_m_s * f.k;
  out.s_m = seg.s_start_m + st.s_m;
  out.segment = static_cast<int>(idx);
  return out;
}

Result<std::vector<TrajectorySample>> Trajectory::sample_at_rate(double rate_hz) const {
  if (!std::isfinite(rate_hz) || rate_hz <= 0.0 || rate_hz > 100000.0) {
    char buf[96];
    std::snprintf(buf, sizeof buf, "sample rate %g Hz must lie in (0, 100000] Hz", rate_hz);
    return error(buf);
  }
  // Tolerate rounding of duration * rate just above an integer.
  const double steps = std::ceil(duration_ * rate_hz - 1e-9);
  if (steps + 1.0 > static_cast<double>(kMaxSamples)) {
    return error("trajectory at " + std::to_string(rate_hz) + " Hz would exceed " +
                 std::to_string(kMaxSamples) + " samples");
  }
  const auto n = static_cast<std::size_t>(steps) + 1;
  std::vector<TrajectorySample> out;
  out.reserve(n);
  for (std::size_t k = 0; k < n; ++k) {
    const double t = static_cast<double>(k) / rate_hz;
    TrajectorySample s = sample(t);
    s.t_s = t;  // the grid time (held at the end point past the duration)
    out.push_back(s);
  }
  return out;
}

// ---- ULRR exercises ------------------------------------------------------------

std::string_view to_string(UlrrExercise e) {
  switch (e) {
    case UlrrExercise::kSquare: return "square";
    case UlrrExercise::kCircle: return "circle";
    case UlrrExercise::kArc: return "arc";
    case UlrrExercise::kEight: return "eight";
    case UlrrExercise::kCooperativeCircle: return "coop-circle";
  }
  return "unknown";
}

std::optional<UlrrExercise> parse_ulrr_exercise(std::string_view name) {
  for (UlrrExercise e : {UlrrExercise::kSquare, UlrrExercise::kCircle, UlrrExercise::kArc,
                         UlrrExercise::kEight, UlrrExercise::kCooperativeCircle}) {
    if (name == to_string(e)) return e;
  }
  return std::nullopt;
}

TrajVec2 ulrr_exercise_start_m() { return TrajVec2(contract::kUlrrExerciseStart.x_m, contract::kUlrrExerciseStart.y_m); }

std::vector<PathSegment> ulrr_exercise_path(UlrrExercise e, int laps) {
  laps = std::max(1, laps);
  const Vec2 s = ulrr_exercise_start_m();
  std::vector<PathSegment> path;
  const auto line = [&](const Vec2& a, const Vec2& b) { path.push_back(PathLine{a, b}); };
  switch (e) {
    case UlrrExercise::kSquare: {
      const auto& far = contract::kUlrrSquareFarCorner;
      const Vec2 c1(far.x_m, s.y()), c2(far.x_m, far.y_m), c3(-far.x_m, far.y_m), c4(-far.x_m, s.y());
      for (int k = 0; k < laps; ++k) {
        line(s, c1);
        line(c1, c2);
        line(c2, c3);
        line(c3, c4);
        line(c4, s);
      }
      break;
    }
    case UlrrExercise::kCircle:
    case UlrrExercise::kCooperativeCircle: {
      // Passive: x^2 + (y - 280)^2 = 100^2 from (0, 380); cooperative:
      // x^2 + (y - 220)^2 = 100^2 from (0, 320); both entered from S.
      const auto& pc = contract::kUlrrPassiveCircleCentre;
      const Vec2 centre = e == UlrrExercise::kCircle ? Vec2(pc.x_m, pc.y_m) : s;
      const double r = contract::kUlrrCircleRadius_m;
      const Vec2 top(0.0, centre.y() + r);
      line(s, top);
      path.push_back(PathArc{centre, r, 0.5 * kPi, kTwoPi * laps});
      line(top, s);
      break;
    }
    case UlrrExercise::kArc: {
      // Equation (14) about S: from 45 to 135 deg, radius 100 mm.
      const double r = contract::kUlrrArcRadius_m;
      const double h = 0.5 * r * std::sqrt(2.0);  // 50 sqrt2 mm
      const Vec2 right(s.x() + h, s.y() + h), left(s.x() - h, s.y() + h);
      for (int k = 0; k < laps; ++k) {
        line(s, right);
        path.push_back(PathArc{s, r, contract::kUlrrArcStart_rad, contract::kUlrrArcSweep_rad});
        line(left, s);
      }
      break;
    }
    case UlrrExercise::kEight:
      path.push_back(PathLemniscate{Vec2(contract::kUlrrEightCentre.x_m, contract::kUlrrEightCentre.y_m),
                                    contract::kUlrrEightHalfLength_m, Vec2(0.0, 1.0), static_cast<double>(laps)});
      break;
  }
  return path;
}

Result<Trajectory> make_ulrr_trajectory(UlrrExercise e, const TrajectoryOptions& opt) {
  if (auto s = opt.validate(); !s) return tl::unexpected(s.error());
  return Trajectory::from_path(ulrr_exercise_path(e, opt.laps), opt);
}

}  // namespace rehab::kin
