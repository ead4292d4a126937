// SpindleFkTracker: the warm-started forward kinematics that runs every
// control cycle (the hot path: no allocation, an unrolled Newton on local
// arrays, periodic exact re-synchronisation). The rest of the SPINDLE
// kinematics is in spindle.cpp.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#include "device/kinematics/spindle.hpp"
#include "device/kinematics/spindle_internal.hpp"

namespace rehab::kin {

using namespace spindle_detail;

namespace {
constexpr double kSmallStep = 1e-2;      // rad per cycle below which series are exact to rounding
constexpr unsigned kResyncEvery = 1024;  // cycles between exact trigonometric re-synchronisations
constexpr unsigned kOrthoEvery = 64;     // cycles between Gram-Schmidt passes (rounding drift only)

// atan of a small value (|t| < 1e-2: error < 1e-19).
inline double small_atan(double t) {
  const double t2 = t * t;
  return t * (1.0 - t2 * (1.0 / 3.0 - t2 * (1.0 / 5.0 - t2 / 7.0)));
}

// The hot path works on local arrays, in plain scalars for the 3x3 products
// and in lanes (below) for what the three legs do alike: on 3-vectors
// Eigen's SSE2 kernels spend more instructions shuffling than computing,
// and locals cannot alias the tracker's state (no reloads after stores).
inline void cross3(const double* a, const double* b, double* out) {
  out[0] = a[1] * b[2] - a[2] * b[1];
  out[1] = a[2] * b[0] - a[0] * b[2];
  out[2] = a[0] * b[1] - a[1] * b[0];
}
inline double dot3(const double* a, const double* b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
// v = R x for R stored column-major (Eigen's layout).
inline void matvec(const double* R, const double* x, double* v) {
  v[0] = R[0] * x[0] + R[3] * x[1] + R[6] * x[2];
  v[1] = R[1] * x[0] + R[4] * x[1] + R[7] * x[2];
  v[2] = R[2] * x[0] + R[5] * x[1] + R[8] * x[2];
}

// The rotation M = I + D + b D^2, D = [d]x, b = (1 - sqrt(1 - |d|^2)) / |d|^2,
// column-major: the exact rotation about d by asin(|d|)
// (M^T M = I + (2b - 1 - b^2 |d|^2) D^2 = I). To first order M = I + D, so
// Newton's step d is used as is; and unlike the truncated exponential
// I + D + D^2 / 2 (off SO(3) by |d|^4 / 4, up to 1e-11 per cycle for the
// predictor at this loop's speeds) it keeps R a rotation. b by its series
// below |d|^2 = 1e-4 (next term 7/256 |d|^8 < 3e-18), by its closed form
// above. Steps are capped at |d| = 0.5 (a damped step far from a solution);
// d is updated to the step applied.
inline void rotation_step(double* d, double* m) {
  double t2 = dot3(d, d);
  double b;
  if (t2 < 1e-4) {
    b = 0.5 + t2 * (0.125 + t2 * (0.0625 + t2 * (5.0 / 128.0)));
  } else {
    if (t2 > 0.25) {
      const double k = 0.5 / std::sqrt(t2);
      for (int j = 0; j < 3; ++j) d[j] *= k;
      t2 = 0.25;
    }
    b = 1.0 / (1.0 + std::sqrt(1.0 - t2));
  }
  // M = (1 - b |d|^2) I + D + b d d^T.
  const double dg = 1.0 - b * t2;
  const double bx = b * d[0], by = b * d[1], bz = b * d[2];
  m[0] = dg + bx * d[0], m[3] = -d[2] + bx * d[1], m[6] = d[1] + bx * d[2];
  m[1] = d[2] + by * d[0], m[4] = dg + by * d[1], m[7] = -d[0] + by * d[2];
  m[2] = -d[1] + bz * d[0], m[5] = d[0] + bz * d[1], m[8] = dg + bz * d[2];
}
// Newton's correction is tiny once the predictor has done its work
// (|d| ~ 1e-8 here): with b = 1/2, M = I + D + D^2 / 2 is off SO(3) by
// |d|^4 / 4 < 1.5e-17 for |d_j| < 5e-5, below rounding, and its diagonal
// 1 - (|d|^2 - d_j^2) / 2 needs no |d|^2 first (a shorter dependency chain
// on the loop's critical path).
inline void rotation_step_small(const double* d, double* m) {
  const double hx = 0.5 * d[0], hy = 0.5 * d[1], hz = 0.5 * d[2];
  m[0] = 1.0 - (hy * d[1] + hz * d[2]), m[3] = -d[2] + hx * d[1], m[6] = d[1] + hx * d[2];
  m[1] = d[2] + hy * d[0], m[4] = 1.0 - (hx * d[0] + hz * d[2]), m[7] = -d[0] + hy * d[2];
  m[2] = -d[1] + hz * d[0], m[5] = d[0] + hz * d[1], m[8] = 1.0 - (hx * d[0] + hy * d[1]);
}
// out = M A for column-major 3x3 M and A (out may not alias A).
inline void matmul3(const double* M, const double* A, double* out) {
  for (int j = 0; j < 3; ++j) matvec(M, A + 3 * j, out + 3 * j);
}

// phi of a rotation from the previous phi by a small rotation about Z' where
// possible. (C, S) = (1 + z) (a . ex, b . ex), a and b the first columns of
// Q1 (see pose_from_rotation): the factor 1 + z > 0 changes neither
// atan2(S, C) nor tan(dphi) = ds / dc, so it is never divided out, and
// rounding in the lengths of the pairs cannot accumulate into phi.
inline double advance_phi(const double* R, bool exact, double& phi, double& cphi, double& sphi) {
  const double x = R[6], y = R[7], zp = 1.0 + std::max(0.0, R[8]);
  const double ex0 = R[0], ex1 = R[1], ex2 = R[2];
  const double xy = x * y;
  const double C = (zp - x * x) * ex0 - xy * ex1 - zp * x * ex2;
  const double S = -xy * ex0 + (zp - y * y) * ex1 - zp * y * ex2;
  const double ds = S * cphi - C * sphi;
  const double dc = C * cphi + S * sphi;
  if (!exact && dc > 0.0 && std::abs(ds) < kSmallStep * dc) {
    phi += small_atan(ds / dc);
    if (phi > kPi) phi -= kTwoPi;
    if (phi <= -kPi) phi += kTwoPi;
  } else {
    phi = std::atan2(S, C);
  }
  cphi = C;
  sphi = S;
  return phi;
}
}  // namespace

SpindleFkTracker::SpindleFkTracker(const SpindleKinematics& kin, const FkOptions& opt)
    : kin_(&kin), opt_(opt), ca2_(kin.ca2_) {
  for (std::size_t i = 0; i < 3; ++i) {
    for (std::size_t r = 0; r < 3; ++r) {
      const auto rr = static_cast<Eigen::Index>(r);
      u_[r][i] = kin.ca1_ * kin.u_[i][rr];
      e1_[r][i] = kin.sa1_ * kin.e1_[i][rr];
      e2_[r][i] = kin.sa1_ * kin.e2_[i][rr];
      v0_[r][i] = kin.v0_[i][rr];
    }
  }
}

void SpindleFkTracker::reset(const Mat3& R) {
  R_ = R;
  v_valid_ = false;
  history_ = 0;
  jinv_age_ = kChordAge;
  trig_valid_ = false;
  const SpindlePose p = pose_from_rotation(R);
  phi_ = p.phi_rad;
  cos_phi_ = std::cos(phi_);
  sin_phi_ = std::sin(phi_);
}

// The fast path's prediction did not lead to a converged pose: damped Newton
// from the last accepted rotation (forward(): allocation-free, bounded). The
// motion history is broken, so the predictor restarts from rest.
Expected<FkSolution, FkError> SpindleFkTracker::fallback(const JointAngles& theta,
                                                         int fast_iterations) noexcept {
  auto sol = kin_->forward(theta, R_, opt_);
  if (!sol) {
    FkError e = sol.error();
    e.iterations += fast_iterations;
    return fail(e);
  }
  R_ = sol->rotation;
  v_valid_ = false;
  history_ = 0;
  jinv_age_ = kChordAge;
  sol->pose.phi_rad = advance_phi(R_.data(), true, phi_, cos_phi_, sin_phi_);
  sol->iterations += fast_iterations;
  return sol;
}

// The Lanes helpers below have internal linkage and are inlined into
// update(): their by-value vector arguments never cross an ABI boundary, so
// GCC's note that the default clone would pass them differently is moot.
// Off to the end of this file (the tracker is its last part): GCC issues
// the note when it emits code, after the last line, so a pop would undo it.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wpsabi"
#endif
namespace {
// Four doubles, the three legs in lanes 0..2 (GCC/Clang vector extension:
// AVX2 registers in the x86-64-v3 clone, SSE2 pairs otherwise). Loads and
// stores go through memcpy, so the tracker's arrays need no alignment.
using Lanes = double __attribute__((vector_size(32)));
inline Lanes load(const double* p) {
  Lanes v;
  std::memcpy(&v, p, sizeof v);
  return v;
}
inline void store(double* p, Lanes v) { std::memcpy(p, &v, sizeof v); }
inline Lanes next1(Lanes a) { return Lanes{a[1], a[2], a[0], a[3]}; }  // lane i <- leg i + 1
inline Lanes next2(Lanes a) { return Lanes{a[2], a[0], a[1], a[3]}; }  // lane i <- leg i + 2
// Nine doubles (a 3x3 matrix) in three fixed-size moves: std::copy of 72
// bytes became a call to memmove.
inline void copy9(const double* from, double* to) {
  std::memcpy(to, from, 32);
  std::memcpy(to + 4, from + 4, 32);
  to[8] = from[8];
}
inline double max3_abs(Lanes a) { return std::max({std::abs(a[0]), std::abs(a[1]), std::abs(a[2])}); }
// v_i = M x_i for all legs at once: x and v as [component][leg], M column-major.
inline void turn(const double* M, const Lanes* x, Lanes* v) {
  for (int r = 0; r < 3; ++r) v[r] = M[r] * x[0] + M[r + 3] * x[1] + M[r + 6] * x[2];
}
}  // namespace

// Cloned for x86-64-v3 (AVX2 + FMA) with a baseline fallback chosen at load
// time: the loop's FK then uses fused multiply-adds and 4-wide registers
// where the CPU has them.
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__) && !defined(__SANITIZE_ADDRESS__)
__attribute__((target_clones("arch=x86-64-v3", "default")))
#endif
Expected<FkSolution, FkError> SpindleFkTracker::update(const JointAngles& theta) noexcept {
  const Lanes t = {theta[0], theta[1], theta[2], 0.0};
  if (!(std::isfinite(t[0]) && std::isfinite(t[1]) && std::isfinite(t[2])))
    return fail(FkError{FkFailure::kNotFinite, 0.0, 0});

  // Motor-angle trigonometry, incrementally where the step is small.
  const Lanes dt = t - load(theta_prev_);
  Lanes c, s;
  const bool resync = !trig_valid_ || ++since_sync_ >= kResyncEvery || !(max3_abs(dt) < kSmallStep);
  if (resync) {
    c = Lanes{std::cos(t[0]), std::cos(t[1]), std::cos(t[2]), 1.0};
    s = Lanes{std::sin(t[0]), std::sin(t[1]), std::sin(t[2]), 0.0};
    since_sync_ = 0;
    trig_valid_ = true;
  } else {
    // cos and sin of the step by their Taylor series (|d| < 1e-2: error < 1e-19).
    const Lanes d2 = dt * dt;
    const Lanes cd = 1.0 - d2 * (0.5 - d2 * (1.0 / 24.0 - d2 * (1.0 / 720.0)));
    const Lanes sd = dt * (1.0 - d2 * (1.0 / 6.0 - d2 * (1.0 / 120.0 - d2 * (1.0 / 5040.0))));
    const Lanes c0 = load(cos_theta_), s0 = load(sin_theta_);
    c = c0 * cd - s0 * sd;
    s = s0 * cd + c0 * sd;
  }
  store(theta_prev_, t);
  store(cos_theta_, c);
  store(sin_theta_, s);
  Lanes w[3];
  for (int r = 0; r < 3; ++r) w[r] = load(u_[r]) + c * load(e1_[r]) + s * load(e2_[r]);
  const Lanes v0[3] = {load(v0_[0]), load(v0_[1]), load(v0_[2])};

  // Start: the last pose (re-orthonormalised now and then, before any
  // residual is taken), turned by the increment extrapolated from the last
  // three, d = 3 d1 - 3 d0 + dm (constant angular jerk: on the benchmark's
  // path the residual there is ~1e-11, against ~5e-9 at constant
  // acceleration), from fewer after a reset. The prediction turns
  // v_i = R v_i0 of the last pose directly, so the first residual does not
  // wait for R.
  // The pose state (R, v_i, increments, J_k^-1, phi) changes only when a
  // pose is accepted: a failure leaves the last good rotation exactly as it
  // was. (The motor trigonometry above follows the input regardless.)
  double Rk[9];
  Lanes vk[3];
  if (since_sync_ % kOrthoEvery == 0 || !v_valid_) {
    Mat3 Ro = R_;
    orthonormalize(Ro);
    copy9(Ro.data(), Rk);
    turn(Rk, v0, vk);
  } else {
    copy9(R_.data(), Rk);
    for (int r = 0; r < 3; ++r) vk[r] = load(v_[r]);
  }
  double d_total[3];
  for (int j = 0; j < 3; ++j)
    d_total[j] = history_ >= 3 ? 3.0 * (d1_[j] - d0_[j]) + dm_[j]
                 : history_ == 2 ? 2.0 * d1_[j] - d0_[j]
                 : history_ == 1 ? d1_[j] : 0.0;
  double R[9];
  Lanes v[3];
  {
    double m[9];
    rotation_step(d_total, m);
    matmul3(m, Rk, R);
    turn(m, vk, v);
  }

  const double tol = opt_.tolerance;
  const int max_fast = std::min(kFastSteps, opt_.max_iterations);
  Lanes jinv[3] = {};  // J_k^-1 of this cycle's Newton step, kept when the pose is accepted
  bool fresh_inverse = false;
  for (int it = 0;; ++it) {
    Lanes f = w[0] * v[0] + w[1] * v[1] + w[2] * v[2] - ca2_;
    double res = max3_abs(f);
    if (res <= tol && it == 0) {
      // Converged on the prediction itself: v was turned, not taken from R;
      // measure the residual on R, as on every returned pose.
      turn(R, v0, v);
      f = w[0] * v[0] + w[1] * v[1] + w[2] * v[2] - ca2_;
      res = max3_abs(f);
    }
    if (res <= tol) {
      // Z' below the base plane: another assembly mode, reachable only by a
      // jump in the input; the damped solve from the last pose decides.
      if (R[8] < -kHandleDownTolerance) return fallback(theta, it);
      Expected<FkSolution, FkError> out{tl::in_place};
      copy9(R, R_.data());
      for (int r = 0; r < 3; ++r) store(v_[r], v[r]);
      v_valid_ = true;
      for (int j = 0; j < 3; ++j) {
        dm_[j] = d0_[j];
        d0_[j] = d1_[j];
        d1_[j] = d_total[j];
      }
      if (history_ < 3) ++history_;
      if (fresh_inverse) {
        for (int r = 0; r < 3; ++r) store(jinv_[r], jinv[r]);
        jinv_age_ = 0;
      } else if (jinv_age_ < kChordAge) {
        ++jinv_age_;
      }
      out->pose.x = R[6];
      out->pose.y = R[7];
      out->pose.phi_rad = advance_phi(R, resync, phi_, cos_phi_, sin_phi_);
      out->rotation = R_;
      out->residual = res;
      out->iterations = it;
      return out;
    }
    if (!std::isfinite(res) || it >= max_fast) return fallback(theta, it);
    double delta[3];
    if (it == 0 && jinv_age_ < kChordAge && res < 1e-6) {
      // Chord step: J_k^-1 of a Newton step at most kChordAge cycles ago.
      // J_k moves by ~|d| (2e-3 here) per cycle, so the step leaves about
      // age * 2e-3 of a residual already near 1e-11: below the tolerance,
      // which is measured, not assumed; if not, a Newton step follows.
      // Only close to the solution (residual < 1e-6): after a jump in the
      // input an old J_k^-1 could send the iterate towards another mode.
      const Lanes px = load(jinv_[0]) * f, py = load(jinv_[1]) * f, pz = load(jinv_[2]) * f;
      delta[0] = px[0] + px[1] + px[2];
      delta[1] = py[0] + py[1] + py[2];
      delta[2] = pz[0] + pz[1] + pz[2];
    } else {
      // Newton step: J_k delta = f with rows r_i = w_i x v_i, by Cramer's rule:
      // the columns of J_k^-1 are r1 x r2, r2 x r0, r0 x r1 over det, i.e. in
      // lane i the cross product of the rows of legs i + 1 and i + 2.
      const Lanes rx = w[1] * v[2] - w[2] * v[1];
      const Lanes ry = w[2] * v[0] - w[0] * v[2];
      const Lanes rz = w[0] * v[1] - w[1] * v[0];
      const Lanes ax = next1(rx), ay = next1(ry), az = next1(rz);
      const Lanes bx = next2(rx), by = next2(ry), bz = next2(rz);
      const Lanes cx = ay * bz - az * by;
      const Lanes cy = az * bx - ax * bz;
      const Lanes cz = ax * by - ay * bx;
      const double det = (rx * cx + ry * cy + rz * cz)[0];  // r_i . (r_i+1 x r_i+2), every lane
      const Lanes n2 = rx * rx + ry * ry + rz * rz;
      // |det| > 1e-12 |r0| |r1| |r2|, compared squared (no square roots on the hot path).
      if (!(det * det > 1e-24 * n2[0] * n2[1] * n2[2])) return fallback(theta, it);
      const double inv = 1.0 / det;
      jinv[0] = cx * inv;  // row r of J_k^-1 in lanes: component r of the columns
      jinv[1] = cy * inv;
      jinv[2] = cz * inv;
      fresh_inverse = true;
      const Lanes px = jinv[0] * f, py = jinv[1] * f, pz = jinv[2] * f;  // lane 3 is 0 in c
      delta[0] = px[0] + px[1] + px[2];
      delta[1] = py[0] + py[1] + py[2];
      delta[2] = pz[0] + pz[1] + pz[2];
    }
    double m[9];
    if (std::max({std::abs(delta[0]), std::abs(delta[1]), std::abs(delta[2])}) < 5e-5)
      rotation_step_small(delta, m);
    else
      rotation_step(delta, m);
    double Rn[9];
    matmul3(m, R, Rn);
    copy9(Rn, R);
    // The next residual is measured on R itself: v from R, not turned.
    turn(R, v0, v);
    for (int j = 0; j < 3; ++j) d_total[j] += delta[j];
  }
}

}  // namespace rehab::kin
