#pragma once
// SPINDLE: kinematics of the 3-RRR spherical parallel manipulator.
//
// Conventions (../shared/docs/kinematics-conventions.md, followed exactly):
//  - base frame XYZ at the sphere centre O, X-Y parallel to the bottom base,
//    X in the plane of u_1; leg i = 1..3 has eta_i = 2 (i - 1) pi / 3;
//  - u_i = [cos(eta_i) sin(beta1), sin(eta_i) sin(beta1), -cos(beta1)]
//    (equation 5 corrected), sin(beta) = (2 / sqrt 3) sin(gamma / 2);
//  - w_i(theta_i) as equation 4; dw_i/dtheta_i = u_i x w_i;
//  - v_i0 = [cos(eta_i) sin(beta2), sin(eta_i) sin(beta2), cos(beta2)], v_i = R v_i0;
//  - pose (x, y, phi): (x, y) the first two components of the unit handle
//    axis Z' (z >= 0), phi the rotation about Z'; R = Q2 Q1 (equations 1-3);
//  - J = -J_k^-1 K with rows of J_k = (w_i x v_i)^T, K = diag((w_i x u_i) . v_i),
//    omega = J theta_dot, omega in the base frame;
//  - ||J|| = sqrt(tr(J^T J) / 3), kappa = ||J|| ||J^-1||.
// Angles are radians; leg indices in code are 0..2.
//
// Thread and real-time safety: a SpindleKinematics object is immutable after
// construction; every const member function is thread-safe, allocation-free
// and bounded in time, except forward_all() and forward_cold(), which
// allocate and are for set-up and tools, not the control loop.
// SpindleFkTracker holds per-loop state: one per control loop, no
// allocation, no locks.
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "device/core/result.hpp"

namespace rehab::kin {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;

struct SpindleGeometry {
  double alpha1_rad = 1.5707963267948966;   // 90 deg: proximal link arc
  double alpha2_rad = 1.5707963267948966;   // 90 deg: distal link arc
  double gamma1_rad = 1.5707963267948966;   // 90 deg: angle between base axes u_i
  double gamma2_rad = 1.2566370614359172;   // 72 deg: angle between platform axes v_i (GMEL optimum)

  // The built device (the defaults above).
  static SpindleGeometry built() { return {}; }
  // Rejects angles outside (0, pi) and gamma beyond the cone limit (beta real).
  Status validate() const;
};

// Handle pose: (x, y) = first two components of the unit handle axis Z',
// z = sqrt(1 - x^2 - y^2) >= 0; phi_rad = rotation about Z'.
struct SpindlePose {
  double x = 0.0;
  double y = 0.0;
  double phi_rad = 0.0;
};

using JointAngles = Vec3;  // motor angles theta_1..3 [rad]

// Default singularity margin on 1 / kappa (kappa = 50): the supervisor stops
// motion below it, and kinematic checks exclude (and count) poses below it.
inline constexpr double kDefaultSingularityMargin = 0.02;

enum class IkFailure : std::uint8_t {
  kNotFinite,          // NaN or infinite input
  kOutsideHemisphere,  // x^2 + y^2 > 1: no unit axis with z >= 0
  kLegUnreachable,     // |D| > sqrt(A^2 + B^2) for one leg: w_i cannot meet v_i at alpha2
  kInvalidMode,        // working mode outside 0..7
};

struct IkError {
  IkFailure reason = IkFailure::kNotFinite;
  int leg = -1;         // 0..2 for kLegUnreachable
  double excess = 0.0;  // |D| / sqrt(A^2 + B^2) - 1 for kLegUnreachable
};
std::string describe(const IkError& e);

enum class FkFailure : std::uint8_t {
  kNotFinite,       // NaN or infinite input
  kNotConverged,    // residual above tolerance after max iterations
  kSingular,        // J_k (nearly) singular on the way: Newton step undefined
  kNoSolution,      // cold start: no real assembly mode for these motor angles
  kHandleDown,      // converged, but Z' points below the X-Y plane (z < 0): not a pose
};

struct FkError {
  FkFailure reason = FkFailure::kNotFinite;
  double residual = 0.0;  // max_i |w_i . v_i - cos(alpha2)| when the solve stopped
  int iterations = 0;
};
std::string describe(const FkError& e);

struct FkOptions {
  double tolerance = 1e-12;  // on max_i |w_i . v_i - cos(alpha2)|
  int max_iterations = 20;
};

struct FkSolution {
  SpindlePose pose;
  Mat3 rotation = Mat3::Identity();  // R = Q2 Q1, platform to base
  double residual = 0.0;             // max_i |w_i . v_i - cos(alpha2)|
  int iterations = 0;                // Newton steps taken
};

struct SpindleJacobian {
  Mat3 J = Mat3::Zero();    // omega = J theta_dot
  Mat3 Jk = Mat3::Zero();   // rows (w_i x v_i)^T
  Vec3 K = Vec3::Zero();    // diagonal of K: (w_i x u_i) . v_i
  double norm = 0.0;        // ||J|| = sqrt(tr(J^T J) / 3)
  double inverse_norm = 0.0;  // ||J^-1||
  double kappa = 0.0;       // ||J|| ||J^-1||, >= 1; infinity at a singularity
};

enum class JacobianFailure : std::uint8_t { kSerialSingular, kParallelSingular };
std::string describe(JacobianFailure f);

// Pose <-> rotation (pure functions of the conventions).
Mat3 rotation_from_pose(const SpindlePose& p);
SpindlePose pose_from_rotation(const Mat3& R);
// Handle axis Z' and tilt Psi = acos(z) of a pose.
Vec3 handle_axis(const SpindlePose& p);

class SpindleKinematics {
 public:
  // Throws std::invalid_argument on an invalid geometry (set-up only).
  explicit SpindleKinematics(const SpindleGeometry& g = SpindleGeometry::built());

  const SpindleGeometry& geometry() const { return g_; }
  double beta1_rad() const { return beta1_; }
  double beta2_rad() const { return beta2_; }
  const Vec3& u(int leg) const { return u_[static_cast<std::size_t>(leg)]; }
  const Vec3& v0(int leg) const { return v0_[static_cast<std::size_t>(leg)]; }
  // Intermediate joint axis of leg (0..2) at motor angle theta [rad] (equation 4).
  Vec3 w(int leg, double theta_rad) const;
  // Platform joint axis v_i = R v_i0.
  Vec3 v(int leg, const Mat3& R) const { return R * v0_[static_cast<std::size_t>(leg)]; }

  // Inverse kinematics, closed form. Per leg the root nearest the seed
  // (angular distance, wrapped) is chosen; the default seed is home.
  Expected<JointAngles, IkError> inverse(const SpindlePose& pose,
                                         const JointAngles& seed = JointAngles::Zero()) const;
  Expected<JointAngles, IkError> inverse(const Mat3& R,
                                         const JointAngles& seed = JointAngles::Zero()) const;
  // One of the 8 working modes: bit i of mode selects root '+' (0) or '-' (1)
  // of leg i, theta = atan2(A, B) +- acos(D / sqrt(A^2 + B^2)), wrapped to (-pi, pi].
  Expected<JointAngles, IkError> inverse_mode(const Mat3& R, unsigned mode) const;
  // Working mode (0..7) of a joint solution at a rotation: the root each leg is on.
  unsigned working_mode(const Mat3& R, const JointAngles& theta) const;

  // Constraint residuals f_i = w_i(theta_i) . R v_i0 - cos(alpha2).
  Vec3 residuals(const JointAngles& theta, const Mat3& R) const;

  // Forward kinematics, warm start: Newton on SO(3) with the analytic
  // Jacobian (df_i / d(delta) = -(w_i x v_i)^T), seeded by a rotation.
  Expected<FkSolution, FkError> forward(const JointAngles& theta, const Mat3& R_seed,
                                        const FkOptions& opt = {}) const;
  // Every real assembly mode (solutions with Z' below the X-Y plane included,
  // their pose is not meaningful): a scan of the one-parameter family of v_1
  // on its cone, each sign change refined, then polished by Newton.
  std::vector<FkSolution> forward_all(const JointAngles& theta, const FkOptions& opt = {}) const;
  // Cold start: the assembly mode with z >= 0 nearest the seed pose (angle of R_seed^T R).
  Expected<FkSolution, FkError> forward_cold(const JointAngles& theta,
                                             const SpindlePose& seed = {},
                                             const FkOptions& opt = {}) const;

  // Velocity Jacobian at (theta, R) for a consistent pair.
  Expected<SpindleJacobian, JacobianFailure> jacobian(const JointAngles& theta,
                                                      const Mat3& R) const;
  // 1 / kappa in [0, 1]: 0 at a singularity, 1 isotropic. For the supervisor.
  double singularity_margin(const JointAngles& theta, const Mat3& R) const;

 private:
  SpindleGeometry g_;
  double beta1_ = 0.0;
  double beta2_ = 0.0;
  double ca1_ = 0.0, sa1_ = 0.0, ca2_ = 0.0, cg2_ = 0.0;
  std::array<Vec3, 3> u_{};
  std::array<Vec3, 3> e1_{};  // w at theta = 0 without the cos(alpha1) u part
  std::array<Vec3, 3> e2_{};  // u x e1
  std::array<Vec3, 3> v0_{};
  Mat3 frame0_inv_ = Mat3::Identity();  // inverse of [v10, v20 - (..)v10, ..] for forward_all

  friend class SpindleFkTracker;
};

// Warm-started forward kinematics along a trajectory (the control loop's FK).
//
// Uses what the loop knows: the rotation increments of the last three
// cycles predict this cycle's rotation (constant angular jerk), and the
// first step from there reuses J_k^-1 of a Newton step at most kChordAge
// cycles old (a chord step: no Jacobian, no division); one such step
// usually meets the tolerance, else Newton steps follow. Every returned pose has
// its residual evaluated on the returned rotation itself, after the last
// change to it (no bound or extrapolation stands in for it). Rotations are
// updated by exact rotations (no drift off SO(3) beyond rounding, which a
// Gram-Schmidt pass every 64 cycles removes before the residual is taken).
// Trigonometry is avoided where the motion is small: sin/cos of the motor
// angles and the output angle phi are updated incrementally from the
// previous cycle (series exact to rounding below 1e-2 rad per cycle,
// re-synchronised exactly every 1024 cycles and after any larger step).
// When the fast path does not converge within kFastSteps Newton steps,
// meets a singular J_k, or lands on a mode with Z' below the base plane, it
// falls back to SpindleKinematics::forward (damped Newton) from the last
// accepted rotation; iterations count both. After a failure the caller
// re-initialises (forward_cold, then reset), as after a jump in the input. Never
// returns an unconverged pose as good: failures carry the residual and the
// iteration count. A failure leaves the last good rotation in place.
// Allocation-free, no locks, no exceptions; one tracker per control loop.
class SpindleFkTracker {
 public:
  static constexpr int kFastSteps = 4;  // Newton steps from the prediction before the fallback
  static constexpr int kChordAge = 8;   // cycles a J_k^-1 serves for the first step

  explicit SpindleFkTracker(const SpindleKinematics& kin, const FkOptions& opt = {});
  // Start from a known rotation (e.g. after a cold solve or at home).
  void reset(const Mat3& R);
  Expected<FkSolution, FkError> update(const JointAngles& theta) noexcept;
  const Mat3& rotation() const { return R_; }

 private:
  Expected<FkSolution, FkError> fallback(const JointAngles& theta, int fast_iterations) noexcept;

  const SpindleKinematics* kin_;
  FkOptions opt_;
  // Geometry in the layout the hot path reads, scaled once here: [component][leg],
  // the three legs side by side in lanes 0..2 (lane 3 zero) so that one
  // 4-wide operation serves all legs.
  double u_[3][4] = {};   // cos(alpha1) u_i
  double e1_[3][4] = {};  // sin(alpha1) e1_i
  double e2_[3][4] = {};  // sin(alpha1) e2_i
  double v0_[3][4] = {};  // v_i0
  double ca2_ = 0.0;
  // Per-loop state (same lane layout).
  Mat3 R_ = Mat3::Identity();
  double v_[3][4] = {};  // v_i = R_ v_i0, as measured with R_'s last residual
  bool v_valid_ = false;
  double d1_[3] = {};  // last increment of R (rotation R_k R_{k-1}^T, sine-scaled axis vector)
  double d0_[3] = {};  // the one before
  double dm_[3] = {};  // and the one before that
  int history_ = 0;    // how many of d1_, d0_, dm_ are known (0..3)
  double jinv_[3][4] = {};        // J_k^-1 of the last Newton step, row r in lanes
  int jinv_age_ = kChordAge;      // cycles since; kChordAge: none to use
  double theta_prev_[4] = {};
  double cos_theta_[4] = {1.0, 1.0, 1.0, 1.0};
  double sin_theta_[4] = {};
  double phi_ = 0.0, cos_phi_ = 1.0, sin_phi_ = 0.0;  // (cos_phi_, sin_phi_) up to a positive factor
  unsigned since_sync_ = 0;
  bool trig_valid_ = false;
};

}  // namespace rehab::kin
