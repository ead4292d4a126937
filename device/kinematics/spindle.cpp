// SPINDLE kinematics: geometry checks, pose <-> rotation, inverse
// kinematics, forward kinematics (all branches, cold and warm starts), the
// Jacobian and the singularity margin. The per-cycle tracker is in
// spindle_tracker.cpp.
#include "device/kinematics/spindle.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <stdexcept>

#include "device/kinematics/spindle_internal.hpp"

namespace rehab::kin {

void spindle_detail::orthonormalize(Mat3& R) {
  Vec3 c0 = R.col(0).normalized();
  Vec3 c1 = (R.col(1) - c0.dot(R.col(1)) * c0).normalized();
  R.col(0) = c0;
  R.col(1) = c1;
  R.col(2) = c0.cross(c1);
}

using namespace spindle_detail;

namespace {

// Wrap to (-pi, pi].
double wrap_pi(double a) {
  a = std::remainder(a, kTwoPi);
  return a <= -kPi ? a + kTwoPi : a;
}

bool finite3(const Vec3& v) { return std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]); }

// exp([d]x) R for a rotation vector d, exact (Rodrigues). Small angles use
// the Taylor series of sin(t)/t and (1 - cos t)/t^2, which are exact to
// rounding below 1e-2 rad and avoid trigonometry in the warm-start loop.
void rotate_by(const Vec3& d, Mat3& R) {
  const double t2 = d.squaredNorm();
  double s;
  double c;
  if (t2 < 1e-4) {
    s = 1.0 - t2 / 6.0 + t2 * t2 / 120.0;
    c = 0.5 - t2 / 24.0 + t2 * t2 / 720.0;
  } else {
    const double t = std::sqrt(t2);
    s = std::sin(t) / t;
    c = (1.0 - std::cos(t)) / t2;
  }
  Mat3 X;
  X << 0.0, -d[2], d[1], d[2], 0.0, -d[0], -d[1], d[0], 0.0;
  const Mat3 E = Mat3::Identity() + s * X + c * (X * X);
  R = E * R;
}

// delta = M^-1 f for M with rows r0, r1, r2 (Cramer via cross products).
// Returns false when M is singular relative to its row lengths.
bool solve_rows(const Vec3& r0, const Vec3& r1, const Vec3& r2, const Vec3& f, Vec3& delta) {
  const Vec3 c12 = r1.cross(r2);
  const double det = r0.dot(c12);
  // |det| > 1e-12 |r0| |r1| |r2|, compared squared (no square roots on the hot path).
  const double scale2 = r0.squaredNorm() * r1.squaredNorm() * r2.squaredNorm();
  if (!(det * det > 1e-24 * scale2)) return false;
  delta = (c12 * f[0] + r2.cross(r0) * f[1] + r0.cross(r1) * f[2]) / det;
  return true;
}

// Newton on the three leg constraints f_i(R) = w_i . (R v0_i) - cos(alpha2),
// rotating R by J_k^-1 f per step. Converged at max_i |f_i| <= tol; else it
// stops after max_it steps (kNotConverged), on a singular J_k (kSingular) or
// a non-finite residual (kNotFinite). damp caps a step at 0.5 rad (a cold
// polish far from a solution); R is re-orthonormalised every ortho_every
// steps. The real-time tracker (SpindleFkTracker) keeps its own unrolled
// copy: it is the hot path, with a closed-form last-step residual.
struct LegNewton {
  bool converged = false;
  FkFailure failure = FkFailure::kNotConverged;
  double residual = 0.0;
  int iterations = 0;
};
LegNewton leg_newton(const std::array<Vec3, 3>& wv, const std::array<Vec3, 3>& v0, double ca2, Mat3& R, double tol,
                     int max_it, bool damp, int ortho_every) {
  LegNewton o;
  for (int it = 0;; ++it) {
    std::array<Vec3, 3> vv;
    Vec3 f;
    for (std::size_t i = 0; i < 3; ++i) {
      vv[i] = R * v0[i];
      f[static_cast<Eigen::Index>(i)] = wv[i].dot(vv[i]) - ca2;
    }
    o.residual = f.cwiseAbs().maxCoeff();
    o.iterations = it;
    if (!std::isfinite(o.residual)) {
      o.failure = FkFailure::kNotFinite;
      return o;
    }
    if (o.residual <= tol) {
      o.converged = true;
      return o;
    }
    if (it >= max_it) return o;
    Vec3 delta;
    if (!solve_rows(wv[0].cross(vv[0]), wv[1].cross(vv[1]), wv[2].cross(vv[2]), f, delta)) {
      o.failure = FkFailure::kSingular;
      return o;
    }
    if (damp) {
      const double n = delta.norm();
      if (n > 0.5) delta *= 0.5 / n;
    }
    rotate_by(delta, R);
    if ((it + 1) % ortho_every == 0) orthonormalize(R);
  }
}

double rotation_angle_between(const Mat3& A, const Mat3& B) {
  const double c = std::clamp(((A.transpose() * B).trace() - 1.0) / 2.0, -1.0, 1.0);
  return std::acos(c);
}

}  // namespace

// --------------------------------------------------------------------------
// Descriptions

std::string describe(const IkError& e) {
  switch (e.reason) {
    case IkFailure::kNotFinite:
      return "pose is not finite";
    case IkFailure::kOutsideHemisphere:
      return "pose outside the hemisphere: x^2 + y^2 > 1";
    case IkFailure::kLegUnreachable:
      return "leg " + std::to_string(e.leg + 1) +
             " cannot reach the pose (constraint exceeds its range by " +
             std::to_string(e.excess * 100.0) + " %)";
    case IkFailure::kInvalidMode:
      return "working mode must be 0..7";
  }
  return "unknown inverse-kinematics error";
}

std::string describe(const FkError& e) {
  const std::string tail = " (residual " + std::to_string(e.residual) + " after " +
                           std::to_string(e.iterations) + " iterations)";
  switch (e.reason) {
    case FkFailure::kNotFinite:
      return "motor angles are not finite";
    case FkFailure::kNotConverged:
      return "forward kinematics did not converge" + tail;
    case FkFailure::kSingular:
      return "forward kinematics hit a parallel singularity" + tail;
    case FkFailure::kNoSolution:
      return "no assembly mode exists for these motor angles";
    case FkFailure::kHandleDown:
      return "every assembly mode points the handle below the base plane";
  }
  return "unknown forward-kinematics error";
}

std::string describe(JacobianFailure f) {
  return f == JacobianFailure::kSerialSingular
             ? "serial singularity: a leg is stretched or folded (K_i = 0)"
             : "parallel singularity: J_k is not invertible";
}

Status SpindleGeometry::validate() const {
  const auto in_open = [](double a) { return std::isfinite(a) && a > 0.0 && a < kPi; };
  if (!in_open(alpha1_rad)) return error("alpha1 must lie in (0, 180) deg");
  if (!in_open(alpha2_rad)) return error("alpha2 must lie in (0, 180) deg");
  // sin(beta) = (2 / sqrt 3) sin(gamma / 2) <= 1  <=>  gamma <= 120 deg.
  const double limit = 2.0 * kPi / 3.0;
  if (!(std::isfinite(gamma1_rad) && gamma1_rad > 0.0 && gamma1_rad <= limit))
    return error("gamma1 must lie in (0, 120] deg (the three base axes on a cone)");
  if (!(std::isfinite(gamma2_rad) && gamma2_rad > 0.0 && gamma2_rad <= limit))
    return error("gamma2 must lie in (0, 120] deg (the three platform axes on a cone)");
  return {};
}

// --------------------------------------------------------------------------
// Pose <-> rotation

// Q1 turns Z onto Z' about n = Z x Z'; its first two columns are, with
// z = sqrt(1 - x^2 - y^2) and no singularity for z > -1,
//   a = Q1 e_x = [1 - x^2 / (1 + z), -x y / (1 + z), -x],
//   b = Q1 e_y = [-x y / (1 + z), 1 - y^2 / (1 + z), -y].
// Q2 turns about Z' by phi, so R = Q2 Q1 = [c a + s b, -s a + c b, Z'].
Mat3 rotation_from_pose(const SpindlePose& p) {
  const double z = std::sqrt(std::max(0.0, 1.0 - p.x * p.x - p.y * p.y));
  const double k = 1.0 / (1.0 + z);
  const Vec3 a(1.0 - p.x * p.x * k, -p.x * p.y * k, -p.x);
  const Vec3 b(-p.x * p.y * k, 1.0 - p.y * p.y * k, -p.y);
  const double c = std::cos(p.phi_rad);
  const double s = std::sin(p.phi_rad);
  Mat3 R;
  R.col(0) = c * a + s * b;
  R.col(1) = -s * a + c * b;
  R.col(2) = Vec3(p.x, p.y, z);
  return R;
}

SpindlePose pose_from_rotation(const Mat3& R) {
  const double x = R(0, 2);
  const double y = R(1, 2);
  const double z = std::max(0.0, R(2, 2));
  const double k = 1.0 / (1.0 + z);
  const Vec3 a(1.0 - x * x * k, -x * y * k, -x);
  const Vec3 b(-x * y * k, 1.0 - y * y * k, -y);
  const Vec3 ex = R.col(0);
  return SpindlePose{x, y, std::atan2(b.dot(ex), a.dot(ex))};
}

Vec3 handle_axis(const SpindlePose& p) {
  return Vec3(p.x, p.y, std::sqrt(std::max(0.0, 1.0 - p.x * p.x - p.y * p.y)));
}

// --------------------------------------------------------------------------
// SpindleKinematics

SpindleKinematics::SpindleKinematics(const SpindleGeometry& g) : g_(g) {
  if (auto ok = g.validate(); !ok) throw std::invalid_argument(ok.error().message);
  beta1_ = std::asin(std::min(1.0, 2.0 / std::sqrt(3.0) * std::sin(g.gamma1_rad / 2.0)));
  beta2_ = std::asin(std::min(1.0, 2.0 / std::sqrt(3.0) * std::sin(g.gamma2_rad / 2.0)));
  ca1_ = std::cos(g.alpha1_rad);
  sa1_ = std::sin(g.alpha1_rad);
  ca2_ = std::cos(g.alpha2_rad);
  cg2_ = std::cos(g.gamma2_rad);
  const double sb1 = std::sin(beta1_), cb1 = std::cos(beta1_);
  const double sb2 = std::sin(beta2_), cb2 = std::cos(beta2_);
  for (std::size_t i = 0; i < 3; ++i) {
    const double eta = 2.0 * static_cast<double>(i) * kPi / 3.0;
    const double ce = std::cos(eta), se = std::sin(eta);
    u_[i] = Vec3(ce * sb1, se * sb1, -cb1);
    // Equation 4 reads w = cos(a1) u + sin(a1) (cos(theta) e1 + sin(theta) e2)
    // with e1 = [-sin eta, cos eta, 0] and e2 = u x e1.
    e1_[i] = Vec3(-se, ce, 0.0);
    e2_[i] = u_[i].cross(e1_[i]);
    v0_[i] = Vec3(ce * sb2, se * sb2, cb2);
  }
  Mat3 F0;
  const Vec3 n0 = (v0_[1] - v0_[1].dot(v0_[0]) * v0_[0]).normalized();
  F0.col(0) = v0_[0];
  F0.col(1) = n0;
  F0.col(2) = v0_[0].cross(n0);
  frame0_inv_ = F0.transpose();
}

Vec3 SpindleKinematics::w(int leg, double theta_rad) const {
  const auto i = static_cast<std::size_t>(leg);
  return ca1_ * u_[i] + sa1_ * (std::cos(theta_rad) * e1_[i] + std::sin(theta_rad) * e2_[i]);
}

Vec3 SpindleKinematics::residuals(const JointAngles& theta, const Mat3& R) const {
  Vec3 f;
  for (int i = 0; i < 3; ++i) f[i] = w(i, theta[i]).dot(v(i, R)) - ca2_;
  return f;
}

Expected<JointAngles, IkError> SpindleKinematics::inverse(const SpindlePose& pose,
                                                          const JointAngles& seed) const {
  if (!std::isfinite(pose.x) || !std::isfinite(pose.y) || !std::isfinite(pose.phi_rad))
    return fail(IkError{IkFailure::kNotFinite, -1, 0.0});
  if (pose.x * pose.x + pose.y * pose.y > 1.0 + 1e-15)
    return fail(IkError{IkFailure::kOutsideHemisphere, -1, 0.0});
  return inverse(rotation_from_pose(pose), seed);
}

namespace {
// Leg constraint A sin(theta) + B cos(theta) = D; roots phi0 +- acos(D / rho).
struct LegRoots {
  double phi0;
  double half;  // acos(D / rho)
  double excess;
  bool ok;
};
}  // namespace

static LegRoots leg_roots(double A, double B, double D) {
  const double rho = std::hypot(A, B);
  if (!(rho > 1e-14)) return {0.0, 0.0, std::numeric_limits<double>::infinity(), false};
  double r = D / rho;
  if (std::abs(r) > 1.0) {
    if (std::abs(r) > 1.0 + 1e-12) return {0.0, 0.0, std::abs(r) - 1.0, false};
    r = std::copysign(1.0, r);
  }
  return {std::atan2(A, B), std::acos(r), 0.0, true};
}

Expected<JointAngles, IkError> SpindleKinematics::inverse(const Mat3& R,
                                                          const JointAngles& seed) const {
  if (!R.allFinite() || !finite3(seed)) return fail(IkError{IkFailure::kNotFinite, -1, 0.0});
  JointAngles theta;
  for (std::size_t i = 0; i < 3; ++i) {
    const Vec3 vi = R * v0_[i];
    const LegRoots lr = leg_roots(sa1_ * e2_[i].dot(vi), sa1_ * e1_[i].dot(vi),
                                  ca2_ - ca1_ * u_[i].dot(vi));
    if (!lr.ok) return fail(IkError{IkFailure::kLegUnreachable, static_cast<int>(i), lr.excess});
    const double s = seed[static_cast<Eigen::Index>(i)];
    // Each root expressed nearest the seed, so trajectories stay continuous.
    const double a = s + wrap_pi(lr.phi0 + lr.half - s);
    const double b = s + wrap_pi(lr.phi0 - lr.half - s);
    theta[static_cast<Eigen::Index>(i)] = std::abs(a - s) <= std::abs(b - s) ? a : b;
  }
  return theta;
}

Expected<JointAngles, IkError> SpindleKinematics::inverse_mode(const Mat3& R, unsigned mode) const {
  if (mode > 7u) return fail(IkError{IkFailure::kInvalidMode, -1, 0.0});
  if (!R.allFinite()) return fail(IkError{IkFailure::kNotFinite, -1, 0.0});
  JointAngles theta;
  for (std::size_t i = 0; i < 3; ++i) {
    const Vec3 vi = R * v0_[i];
    const LegRoots lr = leg_roots(sa1_ * e2_[i].dot(vi), sa1_ * e1_[i].dot(vi),
                                  ca2_ - ca1_ * u_[i].dot(vi));
    if (!lr.ok) return fail(IkError{IkFailure::kLegUnreachable, static_cast<int>(i), lr.excess});
    const bool minus = (mode >> i) & 1u;
    theta[static_cast<Eigen::Index>(i)] = wrap_pi(minus ? lr.phi0 - lr.half : lr.phi0 + lr.half);
  }
  return theta;
}

unsigned SpindleKinematics::working_mode(const Mat3& R, const JointAngles& theta) const {
  unsigned mode = 0;
  for (std::size_t i = 0; i < 3; ++i) {
    const Vec3 vi = R * v0_[i];
    const double phi0 = std::atan2(sa1_ * e2_[i].dot(vi), sa1_ * e1_[i].dot(vi));
    if (wrap_pi(theta[static_cast<Eigen::Index>(i)] - phi0) < 0.0) mode |= 1u << i;
  }
  return mode;
}

Expected<FkSolution, FkError> SpindleKinematics::forward(const JointAngles& theta,
                                                         const Mat3& R_seed,
                                                         const FkOptions& opt) const {
  if (!finite3(theta) || !R_seed.allFinite()) return fail(FkError{FkFailure::kNotFinite, 0.0, 0});
  std::array<Vec3, 3> wv;
  for (int i = 0; i < 3; ++i) wv[static_cast<std::size_t>(i)] = w(i, theta[i]);
  Mat3 R = R_seed;
  // Damped steps (a seed may be far from the solution), re-orthonormalised every 8.
  const LegNewton o = leg_newton(wv, v0_, ca2_, R, opt.tolerance, opt.max_iterations, true, 8);
  if (!o.converged) return fail(FkError{o.failure, o.residual, o.iterations});
  if (R(2, 2) < -kHandleDownTolerance) return fail(FkError{FkFailure::kHandleDown, o.residual, o.iterations});
  return FkSolution{pose_from_rotation(R), R, o.residual, o.iterations};
}

std::vector<FkSolution> SpindleKinematics::forward_all(const JointAngles& theta,
                                                       const FkOptions& opt) const {
  std::vector<FkSolution> out;
  if (!finite3(theta)) return out;
  const Vec3 w1 = w(0, theta[0]);
  const Vec3 w2 = w(1, theta[1]);
  const Vec3 w3 = w(2, theta[2]);
  // v1 on its cone: v1(psi) = cos(a2) w1 + sin(a2) (cos(psi) p + sin(psi) q).
  Vec3 p = w1.unitOrthogonal();
  Vec3 q = w1.cross(p);
  const double sa2 = std::sin(g_.alpha2_rad);

  // For v1 given, v2 solves w2 . v2 = cos(a2), v1 . v2 = cos(g2), |v2| = 1:
  // v2 = a w2 + b v1 + c (w2 x v1), two signs of c. Then R from (v1, v2) and
  // g = w3 . R v30 - cos(a2). Returns false where that branch does not exist.
  const auto branch = [&](double psi, int sign, double& g, Mat3& R) {
    const Vec3 v1 = ca2_ * w1 + sa2 * (std::cos(psi) * p + std::sin(psi) * q);
    const double m = w2.dot(v1);
    const double den = 1.0 - m * m;
    if (den < 1e-14) return false;
    const double a = (ca2_ - m * cg2_) / den;
    const double b = (cg2_ - m * ca2_) / den;
    const double c2 = (1.0 - a * a - b * b - 2.0 * a * b * m) / den;
    if (c2 < -1e-12) return false;  // rounding at the junction of the branches is tolerated
    const Vec3 v2 = a * w2 + b * v1 + static_cast<double>(sign) * std::sqrt(std::max(0.0, c2)) * w2.cross(v1);
    const Vec3 n = (v2 - v2.dot(v1) * v1).normalized();
    Mat3 F;
    F.col(0) = v1;
    F.col(1) = n;
    F.col(2) = v1.cross(n);
    R = F * frame0_inv_;
    g = w3.dot(R * v0_[2]) - ca2_;
    return true;
  };

  // c^2 of the v2 solution does not depend on the sign: where it is >= 0
  // both branches exist, and at its zeros they meet. Each interval of
  // existence is walked as one closed path (+ branch out, - branch back) so
  // that roots near the junctions are not lost; where it exists all round,
  // each branch is a closed loop of its own.
  const auto c2_at = [&](double psi) {
    const Vec3 v1 = ca2_ * w1 + sa2 * (std::cos(psi) * p + std::sin(psi) * q);
    const double m = w2.dot(v1);
    const double den = 1.0 - m * m;
    if (den < 1e-14) return -1.0;
    const double a = (ca2_ - m * cg2_) / den;
    const double b = (cg2_ - m * ca2_) / den;
    return (1.0 - a * a - b * b - 2.0 * a * b * m) / den;
  };
  constexpr int kSamples = 720;
  const double step = kTwoPi / kSamples;
  struct Path {
    double a, b;   // psi interval
    bool closed;   // true: both branches exist all round
    int sign;      // for closed loops
  };
  std::vector<Path> paths;
  {
    std::array<double, kSamples> c2{};
    int valid = 0;
    for (int k = 0; k < kSamples; ++k) {
      c2[static_cast<std::size_t>(k)] = c2_at(step * k);
      valid += c2[static_cast<std::size_t>(k)] >= 0.0;
    }
    if (valid == kSamples) {
      paths.push_back({0.0, kTwoPi, true, +1});
      paths.push_back({0.0, kTwoPi, true, -1});
    } else if (valid > 0) {
      // Start scanning just after an invalid sample so intervals do not wrap.
      int k0 = 0;
      while (c2[static_cast<std::size_t>(k0)] >= 0.0) ++k0;
      const auto boundary = [&](double lo, double hi) {  // c2(lo) < 0 <= c2(hi) or reverse
        const bool lo_valid = c2_at(lo) >= 0.0;
        for (int it = 0; it < 60; ++it) {
          const double mid = 0.5 * (lo + hi);
          if ((c2_at(mid) >= 0.0) == lo_valid) lo = mid; else hi = mid;
        }
        return lo_valid ? lo : hi;  // the valid side
      };
      for (int j = 1; j <= kSamples; ++j) {
        const int k = (k0 + j) % kSamples;
        const int kp = (k0 + j - 1) % kSamples;
        const bool now = c2[static_cast<std::size_t>(k)] >= 0.0;
        const bool before = c2[static_cast<std::size_t>(kp)] >= 0.0;
        const double psi = step * (k0 + j);
        if (now && !before) paths.push_back({boundary(psi - step, psi), 0.0, false, 0});
        if (!now && before) paths.back().b = boundary(psi - step, psi);
      }
    }
  }

  // g along a path parameter s in [0, 1) (closed loop) or [0, 2] (out and back).
  const auto eval_path = [&](const Path& P, double s, double& g, Mat3& R) {
    if (P.closed) return branch(P.a + s * (P.b - P.a), P.sign, g, R);
    if (s <= 1.0) return branch(P.a + s * (P.b - P.a), +1, g, R);
    return branch(P.b - (s - 1.0) * (P.b - P.a), -1, g, R);
  };

  FkOptions polish = opt;
  polish.max_iterations = std::max(opt.max_iterations, 30);
  const std::array<Vec3, 3> wv = {w1, w2, w3};
  for (const Path& P : paths) {
    const double span = P.closed ? 1.0 : 2.0;
    const int n = std::max(16, static_cast<int>(span * (P.b - P.a) / step * 2.0));
    double s_prev = 0.0, g_prev = 0.0;
    bool have_prev = false;
    for (int k = 0; k <= n; ++k) {
      const double sk = span * k / n;
      double g;
      Mat3 R;
      if (!eval_path(P, sk, g, R)) continue;  // keep the last valid sample as the bracket end
      if (have_prev && ((g_prev <= 0.0) != (g <= 0.0))) {
        double lo = s_prev, hi = sk, glo = g_prev, gm = 0.0;
        Mat3 Rm = R;
        bool ok = true;
        for (int b = 0; b < 60; ++b) {
          const double mid = 0.5 * (lo + hi);
          if (!(ok = eval_path(P, mid, gm, Rm))) break;
          if ((glo <= 0.0) == (gm <= 0.0)) {
            lo = mid;
            glo = gm;
          } else {
            hi = mid;
          }
        }
        if (ok) {
          // Newton polish on all three legs (full steps from the bracketed
          // root, re-orthonormalised each step); z < 0 accepted: every mode is reported.
          Mat3 Rs = Rm;
          const LegNewton o = leg_newton(wv, v0_, ca2_, Rs, opt.tolerance, polish.max_iterations, false, 1);
          if (o.converged) {
            const bool dup = std::any_of(out.begin(), out.end(), [&](const FkSolution& s) {
              return (s.rotation - Rs).norm() < 1e-7;
            });
            if (!dup) out.push_back(FkSolution{pose_from_rotation(Rs), Rs, o.residual, o.iterations});
          }
        }
      }
      s_prev = sk;
      g_prev = g;
      have_prev = true;
    }
  }
  return out;
}

Expected<FkSolution, FkError> SpindleKinematics::forward_cold(const JointAngles& theta,
                                                              const SpindlePose& seed,
                                                              const FkOptions& opt) const {
  if (!finite3(theta) || !std::isfinite(seed.x) || !std::isfinite(seed.y) ||
      !std::isfinite(seed.phi_rad))
    return fail(FkError{FkFailure::kNotFinite, 0.0, 0});
  const std::vector<FkSolution> all = forward_all(theta, opt);
  if (all.empty()) return fail(FkError{FkFailure::kNoSolution, 0.0, 0});
  const Mat3 Rs = rotation_from_pose(seed);
  const FkSolution* best = nullptr;
  double best_angle = std::numeric_limits<double>::infinity();
  for (const FkSolution& s : all) {
    if (s.rotation(2, 2) < -kHandleDownTolerance) continue;
    const double a = rotation_angle_between(Rs, s.rotation);
    if (a < best_angle) {
      best_angle = a;
      best = &s;
    }
  }
  if (best == nullptr) return fail(FkError{FkFailure::kHandleDown, 0.0, 0});
  return *best;
}

Expected<SpindleJacobian, JacobianFailure> SpindleKinematics::jacobian(const JointAngles& theta,
                                                                      const Mat3& R) const {
  SpindleJacobian J;
  for (int i = 0; i < 3; ++i) {
    const Vec3 wi = w(i, theta[i]);
    const Vec3 vi = v(i, R);
    J.Jk.row(i) = wi.cross(vi).transpose();
    J.K[i] = wi.cross(u_[static_cast<std::size_t>(i)]).dot(vi);
  }
  const double det = J.Jk.determinant();
  const double scale = J.Jk.row(0).norm() * J.Jk.row(1).norm() * J.Jk.row(2).norm();
  if (!(std::abs(det) > 1e-12 * std::max(scale, 1e-300)))
    return fail(JacobianFailure::kParallelSingular);
  if (!(J.K.cwiseAbs().minCoeff() > 1e-12)) return fail(JacobianFailure::kSerialSingular);
  J.J = -J.Jk.inverse() * J.K.asDiagonal();
  // J^-1 = -K^-1 J_k.
  const Mat3 Jinv = -(J.K.cwiseInverse().asDiagonal() * J.Jk);
  J.norm = std::sqrt((J.J.transpose() * J.J).trace() / 3.0);
  J.inverse_norm = std::sqrt((Jinv.transpose() * Jinv).trace() / 3.0);
  J.kappa = J.norm * J.inverse_norm;
  return J;
}

double SpindleKinematics::singularity_margin(const JointAngles& theta, const Mat3& R) const {
  const auto J = jacobian(theta, R);
  return J ? 1.0 / J->kappa : 0.0;
}

}  // namespace rehab::kin
