// SPINDLE kinematics against the conventions of
// ../shared/docs/kinematics-conventions.md.
#include "device/kinematics/spindle.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include <Eigen/Geometry>

#include "device/core/units.hpp"

namespace rehab::kin {
namespace {

constexpr double kDeg = 3.14159265358979323846 / 180.0;

SpindlePose grid_pose(double tilt_deg, double azimuth_deg, double phi_deg) {
  const double s = std::sin(tilt_deg * kDeg);
  return {s * std::cos(azimuth_deg * kDeg), s * std::sin(azimuth_deg * kDeg), phi_deg * kDeg};
}

// Rotation angle between two rotations, accurate for small angles
// (acos of the trace loses half the digits near identity).
double rotation_distance(const Mat3& A, const Mat3& B) {
  return 2.0 * std::asin(std::min(1.0, (A - B).norm() / (2.0 * std::sqrt(2.0))));
}

double pose_error(const SpindlePose& a, const SpindlePose& b) {
  return std::max({std::abs(a.x - b.x), std::abs(a.y - b.y),
                   std::abs(std::remainder(a.phi_rad - b.phi_rad, 2 * kPi))});
}

TEST(SpindleGeometry, BetaFromGammaMatchesConventions) {
  const SpindleKinematics k;
  EXPECT_NEAR(k.beta1_rad() / kDeg, 54.7356, 1e-4);
  EXPECT_NEAR(k.beta2_rad() / kDeg, 42.7434, 1e-4);
}

TEST(SpindleGeometry, RejectsImpossibleGeometry) {
  SpindleGeometry g;
  g.gamma2_rad = 130 * kDeg;
  EXPECT_FALSE(g.validate());
  EXPECT_THROW(SpindleKinematics{g}, std::invalid_argument);
  g = {};
  g.alpha1_rad = 0.0;
  EXPECT_FALSE(g.validate());
}

TEST(SpindleGeometry, AxesAtHome) {
  const SpindleKinematics k;
  for (int i = 0; i < 3; ++i) {
    const double eta = 2.0 * i * kPi / 3.0;
    // Equation 5 corrected: the y component carries sin(eta).
    EXPECT_NEAR(k.u(i).y(), std::sin(eta) * std::sin(k.beta1_rad()), 1e-15);
    const Vec3 w0 = k.w(i, 0.0);
    EXPECT_NEAR(w0.z(), 0.0, 1e-15) << "w_i lies in the X-Y plane at home";
    EXPECT_NEAR(w0.dot(k.u(i)), std::cos(k.geometry().alpha1_rad), 1e-15);
    EXPECT_NEAR(w0.dot(k.v0(i)), std::cos(k.geometry().alpha2_rad), 1e-15);
    // Positive theta turns w right-handedly about u: dw/dtheta = u x w.
    const double h = 1e-6;
    const Vec3 dw = (k.w(i, 0.3 + h) - k.w(i, 0.3 - h)) / (2 * h);
    EXPECT_LT((dw - k.u(i).cross(k.w(i, 0.3))).norm(), 1e-9);
  }
}

TEST(SpindlePose, HomeIsIdentityAndRoundTrips) {
  EXPECT_TRUE(rotation_from_pose({}).isApprox(Mat3::Identity(), 1e-15));
  for (double tilt : {0.0, 10.0, 45.0, 89.0}) {
    for (double az : {0.0, 100.0, 250.0}) {
      for (double phi : {-90.0, 0.0, 37.0}) {
        const SpindlePose p = grid_pose(tilt, az, phi);
        const Mat3 R = rotation_from_pose(p);
        EXPECT_LT((R.transpose() * R - Mat3::Identity()).norm(), 1e-14);
        EXPECT_NEAR(R.determinant(), 1.0, 1e-14);
        EXPECT_LT((R.col(2) - handle_axis(p)).norm(), 1e-15);
        EXPECT_LT(pose_error(pose_from_rotation(R), p), 1e-13);
      }
    }
  }
}

TEST(SpindlePose, RotationIsQ2TimesQ1) {
  const SpindlePose p = grid_pose(30.0, 60.0, 25.0);
  const Vec3 zp = handle_axis(p);
  const Vec3 n = Vec3::UnitZ().cross(zp).normalized();
  const Mat3 Q1 = Eigen::AngleAxisd(std::acos(zp.z()), n).toRotationMatrix();
  const Mat3 Q2 = Eigen::AngleAxisd(p.phi_rad, zp).toRotationMatrix();
  EXPECT_LT((rotation_from_pose(p) - Q2 * Q1).norm(), 1e-14);
}

TEST(SpindleIk, SanityValueFromConventions) {
  const SpindleKinematics k;
  const auto t = k.inverse(SpindlePose{0, 0, 30 * kDeg});
  ASSERT_TRUE(t) << describe(t.error());
  for (int i = 0; i < 3; ++i) EXPECT_NEAR((*t)[i] / kDeg, -19.8702, 1e-4);
}

TEST(SpindleIk, HomeIsZero) {
  const SpindleKinematics k;
  const auto t = k.inverse(SpindlePose{});
  ASSERT_TRUE(t);
  EXPECT_LT(t->norm(), 1e-14);
}

TEST(SpindleIk, EightWorkingModesSatisfyConstraints) {
  const SpindleKinematics k;
  const Mat3 R = rotation_from_pose(grid_pose(20.0, 40.0, 15.0));
  for (unsigned m = 0; m < 8; ++m) {
    const auto t = k.inverse_mode(R, m);
    ASSERT_TRUE(t);
    EXPECT_LT(k.residuals(*t, R).cwiseAbs().maxCoeff(), 1e-14);
    EXPECT_EQ(k.working_mode(R, *t), m);
  }
  EXPECT_EQ(k.inverse_mode(R, 8).error().reason, IkFailure::kInvalidMode);
}

TEST(SpindleIk, ErrorsAreTyped) {
  const SpindleKinematics k;
  EXPECT_EQ(k.inverse(SpindlePose{0.9, 0.9, 0.0}).error().reason, IkFailure::kOutsideHemisphere);
  EXPECT_EQ(k.inverse(SpindlePose{NAN, 0.0, 0.0}).error().reason, IkFailure::kNotFinite);
  // A geometry whose legs cannot reach a strongly tilted pose.
  SpindleGeometry g;
  g.alpha1_rad = 40 * kDeg;
  g.alpha2_rad = 40 * kDeg;
  const SpindleKinematics small(g);
  const auto r = small.inverse(grid_pose(80.0, 0.0, 0.0));
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().reason, IkFailure::kLegUnreachable);
  EXPECT_GE(r.error().leg, 0);
  EXPECT_NE(describe(r.error()).find("leg"), std::string::npos);
}

TEST(SpindleIk, BranchContinuityAlongTrajectory) {
  const SpindleKinematics k;
  JointAngles seed = JointAngles::Zero();
  for (int s = 0; s <= 2000; ++s) {
    const double t = s / 2000.0;
    const SpindlePose p = grid_pose(50.0 * std::sin(kPi * t), 360.0 * t, 80.0 * std::sin(2 * kPi * t));
    const auto th = k.inverse(p, seed);
    ASSERT_TRUE(th);
    if (s > 0) {
      EXPECT_LT((*th - seed).cwiseAbs().maxCoeff(), 2.0 * kDeg) << "jump at step " << s;
    }
    seed = *th;
  }
  EXPECT_LT(seed.cwiseAbs().maxCoeff(), 1e-9) << "back home on the same branch";
}

TEST(SpindleFk, WarmStartConvergesAndReportsIterations) {
  const SpindleKinematics k;
  const SpindlePose p = grid_pose(35.0, 120.0, -40.0);
  const auto th = k.inverse(p);
  ASSERT_TRUE(th);
  const auto fk = k.forward(*th, rotation_from_pose(grid_pose(30.0, 115.0, -35.0)));
  ASSERT_TRUE(fk) << describe(fk.error());
  EXPECT_LE(fk->residual, 1e-12);
  EXPECT_GT(fk->iterations, 0);
  EXPECT_LT(pose_error(fk->pose, p), 1e-10);
}

TEST(SpindleFk, NeverReturnsUnconvergedPose) {
  const SpindleKinematics k;
  const auto th = k.inverse(grid_pose(35.0, 120.0, -40.0));
  ASSERT_TRUE(th);
  FkOptions opt;
  opt.max_iterations = 1;
  const auto fk = k.forward(*th, rotation_from_pose(grid_pose(5.0, 300.0, 60.0)), opt);
  ASSERT_FALSE(fk);
  EXPECT_EQ(fk.error().reason, FkFailure::kNotConverged);
  EXPECT_GT(fk.error().residual, 1e-12);
  EXPECT_EQ(k.forward(Vec3(NAN, 0, 0), Mat3::Identity()).error().reason, FkFailure::kNotFinite);
}

TEST(SpindleFk, ColdStartFindsEveryAssemblyModeAndPicksNearestSeed) {
  const SpindleKinematics k;
  const SpindlePose p = grid_pose(25.0, 200.0, 30.0);
  const auto th = k.inverse(p);
  ASSERT_TRUE(th);
  const auto all = k.forward_all(*th);
  ASSERT_GE(all.size(), 2u);
  EXPECT_LE(all.size(), 8u);
  bool found = false;
  for (const auto& s : all) {
    EXPECT_LE(k.residuals(*th, s.rotation).cwiseAbs().maxCoeff(), 1e-12);
    found = found || pose_error(s.pose, p) < 1e-10;
  }
  EXPECT_TRUE(found);
  const auto cold = k.forward_cold(*th, SpindlePose{});
  ASSERT_TRUE(cold) << describe(cold.error());
  EXPECT_LT(pose_error(cold->pose, p), 1e-10);
}

TEST(SpindleFk, RoundTripOverDefaultGrid) {
  // IK then FK below 1e-10 rad over the 6840-point grid; points within the
  // singularity margin are excluded and counted.
  const SpindleKinematics k;
  int checked = 0, excluded = 0;
  for (int tilt = 0; tilt <= 90; tilt += 10) {
    for (int az = 0; az < 360; az += 10) {
      for (int phi = -90; phi <= 90; phi += 10) {
        const SpindlePose p = grid_pose(tilt, az, phi);
        const Mat3 R = rotation_from_pose(p);
        const auto th = k.inverse(R);
        if (!th || k.singularity_margin(*th, R) < kDefaultSingularityMargin) {
          ++excluded;
          continue;
        }
        // Warm start from a seed half a degree away, as in the control loop.
        const auto fk = k.forward(*th, rotation_from_pose(grid_pose(tilt + 0.5, az + 0.5, phi - 0.5)));
        ASSERT_TRUE(fk) << describe(fk.error()) << " at " << tilt << "," << az << "," << phi;
        EXPECT_LT(rotation_distance(fk->rotation, R), 1e-10) << tilt << "," << az << "," << phi;
        // Cold start (every assembly mode, nearest the seed) on a subset.
        if ((checked % 7) == 0) {
          const auto cold = k.forward_cold(*th, p);
          ASSERT_TRUE(cold) << describe(cold.error());
          EXPECT_LT(rotation_distance(cold->rotation, R), 1e-10) << "cold " << tilt << "," << az << "," << phi;
        }
        ++checked;
      }
    }
  }
  EXPECT_EQ(checked + excluded, 6840);
  EXPECT_GT(checked, 6000);
  RecordProperty("excluded_near_singular", excluded);
  std::printf("round trip: %d poses checked, %d excluded (unreachable or 1/kappa below the default singularity margin)\n", checked, excluded);
}

TEST(SpindleFk, TrackerFollowsTrajectory) {
  const SpindleKinematics k;
  SpindleFkTracker tr(k);
  tr.reset(Mat3::Identity());
  JointAngles seed = JointAngles::Zero();
  int max_it = 0;
  for (int s = 0; s <= 10000; ++s) {
    const double t = s / 10000.0;
    const SpindlePose p = grid_pose(40.0 * std::sin(kPi * t), 720.0 * t, 60.0 * std::sin(4 * kPi * t));
    const auto th = k.inverse(p, seed);
    ASSERT_TRUE(th);
    seed = *th;
    const auto fk = tr.update(*th);
    ASSERT_TRUE(fk) << describe(fk.error()) << " at step " << s;
    EXPECT_LE(fk->residual, 1e-12);
    EXPECT_LT(pose_error(fk->pose, p), 1e-10);
    max_it = std::max(max_it, fk->iterations);
  }
  EXPECT_LE(max_it, 3);
}

// The benchmark's path (10 s at 1 kHz, tilt to 40 deg, the axis circling
// twice, phi +-60 deg) and its motor angles.
struct Path {
  std::vector<SpindlePose> pose;
  std::vector<JointAngles> theta;
};
Path adl_path(const SpindleKinematics& k, int n) {
  Path p;
  JointAngles seed = JointAngles::Zero();
  for (int i = 0; i < n; ++i) {
    const double t = i / static_cast<double>(n);
    const SpindlePose q = grid_pose(40.0 * std::sin(kPi * t), 720.0 * t, 60.0 * std::sin(6.0 * kPi * t));
    const auto th = k.inverse(q, seed);
    if (!th) break;
    seed = *th;
    p.pose.push_back(q);
    p.theta.push_back(*th);
  }
  return p;
}

double orthonormality_error(const Mat3& R) { return (R.transpose() * R - Mat3::Identity()).cwiseAbs().maxCoeff(); }

// What the fast path returns is what an independent solve returns: the pose
// the motor angles came from, a rotation on SO(3), a residual that a fresh
// evaluation (libm trigonometry, Eigen products) confirms, and every 50th
// step the cold start (all assembly modes) agrees.
TEST(SpindleFk, TrackerAgreesWithIndependentSolvesAlongPath) {
  const SpindleKinematics k;
  const Path path = adl_path(k, 10000);
  ASSERT_EQ(path.theta.size(), 10000u);
  SpindleFkTracker tr(k);
  tr.reset(rotation_from_pose(path.pose[0]));
  int steps = 0;
  for (std::size_t i = 0; i < path.theta.size(); ++i) {
    const auto fk = tr.update(path.theta[i]);
    ASSERT_TRUE(fk) << describe(fk.error()) << " at step " << i;
    ASSERT_LE(fk->residual, 1e-12) << i;
    const double recomputed = k.residuals(path.theta[i], fk->rotation).cwiseAbs().maxCoeff();
    ASSERT_LE(recomputed, 1e-12) << i;
    ASSERT_NEAR(fk->residual, recomputed, 1e-14) << i;
    ASSERT_LT(pose_error(fk->pose, path.pose[i]), 1e-10) << i;
    ASSERT_LT(orthonormality_error(fk->rotation), 1e-14) << i;
    // The pose is the rotation's (x, y from Z', phi by the conventions).
    ASSERT_LT(pose_error(fk->pose, pose_from_rotation(fk->rotation)), 1e-13) << i;
    ASSERT_TRUE(fk->rotation.isApprox(tr.rotation(), 0.0)) << i;
    steps += fk->iterations;
    if (i % 50 == 0) {
      const auto cold = k.forward_cold(path.theta[i], path.pose[i]);
      ASSERT_TRUE(cold) << i;
      EXPECT_LT(rotation_distance(cold->rotation, fk->rotation), 1e-10) << i;
    }
  }
  // One Newton step per cycle (a few more at the start, where the predictor has no history).
  EXPECT_LE(steps, 10050);
}

// A jump in the motor angles (a dropped sample, a resumed stream): the
// predictor is wrong, so the solve takes more steps or falls back to damped
// Newton; what it returns is the pose of the new angles or an error, never
// a wrong pose, and smooth tracking resumes after it.
TEST(SpindleFk, TrackerJumpIsSolvedOrRefused) {
  const SpindleKinematics k;
  const Path path = adl_path(k, 2000);
  ASSERT_EQ(path.theta.size(), 2000u);
  for (const std::size_t jump : {std::size_t{20}, std::size_t{100}, std::size_t{400}, std::size_t{900}}) {
    SpindleFkTracker tr(k);
    tr.reset(rotation_from_pose(path.pose[0]));
    for (std::size_t i = 0; i < 500; ++i) ASSERT_TRUE(tr.update(path.theta[i]));
    // Skip `jump` samples at once.
    const std::size_t j = 500 + jump;
    const auto fk = tr.update(path.theta[j]);
    if (fk) {
      EXPECT_LE(fk->residual, 1e-12);
      EXPECT_LE(k.residuals(path.theta[j], fk->rotation).cwiseAbs().maxCoeff(), 1e-12);
      EXPECT_LT(pose_error(fk->pose, path.pose[j]), 1e-9) << "jump of " << jump << " samples";
      EXPECT_GT(fk->iterations, 1) << "a jump cannot be solved by the predictor's single step";
    } else {
      // Refused: not converged (residual above tolerance) or only a mode
      // with the handle down found. The caller re-initialises, as the
      // control loop and rehab-kin do.
      const FkError& e = fk.error();
      EXPECT_TRUE(e.reason == FkFailure::kHandleDown || e.reason == FkFailure::kNotConverged ||
                  e.reason == FkFailure::kSingular) << describe(e);
      if (e.reason == FkFailure::kNotConverged) {
        EXPECT_GT(e.residual, 1e-12);
      }
      // Seeded near the true pose: after a jump several modes have Z' up,
      // and which one the device is in is for the caller to know.
      const auto cold = k.forward_cold(path.theta[j], path.pose[j]);
      ASSERT_TRUE(cold);
      EXPECT_LT(pose_error(cold->pose, path.pose[j]), 1e-9);
      tr.reset(cold->rotation);
    }
    for (std::size_t i = j + 1; i < j + 50; ++i) {
      const auto next = tr.update(path.theta[i]);
      ASSERT_TRUE(next) << describe(next.error());
      EXPECT_LT(pose_error(next->pose, path.pose[i]), 1e-10);
    }
  }
}

// The fast path's steps exhausted: the damped fallback is taken, and when
// it runs out of iterations too, the result is an error with the residual and
// the steps taken, not a pose; the tracker keeps its last good rotation.
TEST(SpindleFk, TrackerReportsUnconvergedAsError) {
  const SpindleKinematics k;
  const Path path = adl_path(k, 2000);
  FkOptions three;
  three.max_iterations = 3;  // enough for tracking (the first cycles, without history, take up to 3)
  SpindleFkTracker tr(k, three);
  tr.reset(rotation_from_pose(path.pose[0]));
  for (std::size_t i = 0; i < 300; ++i) ASSERT_TRUE(tr.update(path.theta[i])) << i;
  const Mat3 before = tr.rotation();
  const auto fk = tr.update(path.theta[500]);  // 200 samples ahead: needs ~6 damped steps
  ASSERT_FALSE(fk);
  EXPECT_EQ(fk.error().reason, FkFailure::kNotConverged);
  EXPECT_GT(fk.error().residual, 1e-12);
  EXPECT_EQ(fk.error().iterations, 6);  // the fast steps and the fallback's
  EXPECT_TRUE(tr.rotation().isApprox(before, 0.0));
  // Non-finite input: refused, state kept.
  JointAngles bad = path.theta[300];
  bad[1] = std::numeric_limits<double>::quiet_NaN();
  const auto nan = tr.update(bad);
  ASSERT_FALSE(nan);
  EXPECT_EQ(nan.error().reason, FkFailure::kNotFinite);
  EXPECT_TRUE(tr.rotation().isApprox(before, 0.0));
}

// Motion too fast for the incremental trigonometry (> 1e-2 rad per cycle)
// and a long run (re-synchronisations, re-orthonormalisations): still exact.
TEST(SpindleFk, TrackerFastMotionAndLongRun) {
  const SpindleKinematics k;
  const Path coarse = adl_path(k, 400);  // 25x the benchmark's speed: ~0.06 rad per cycle
  SpindleFkTracker tr(k);
  tr.reset(rotation_from_pose(coarse.pose[0]));
  for (int lap = 0; lap < 10; ++lap) {
    for (std::size_t i = 0; i < coarse.theta.size(); ++i) {
      const auto fk = tr.update(coarse.theta[i]);
      ASSERT_TRUE(fk) << describe(fk.error()) << " at " << i;
      ASSERT_LE(k.residuals(coarse.theta[i], fk->rotation).cwiseAbs().maxCoeff(), 1e-12);
      ASSERT_LT(pose_error(fk->pose, coarse.pose[i]), 1e-10) << i;
      ASSERT_LT(orthonormality_error(fk->rotation), 1e-14);
    }
  }
}

TEST(SpindleJacobian, MatchesFiniteDifferences) {
  const SpindleKinematics k;
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> tilt(0.0, 60.0), az(0.0, 360.0), phi(-60.0, 60.0);
  for (int n = 0; n < 50; ++n) {
    const SpindlePose p = grid_pose(tilt(rng), az(rng), phi(rng));
    const Mat3 R = rotation_from_pose(p);
    const auto th = k.inverse(R);
    ASSERT_TRUE(th);
    const auto J = k.jacobian(*th, R);
    ASSERT_TRUE(J);
    // omega = J theta_dot: move each motor a little, measure the platform rotation.
    for (int j = 0; j < 3; ++j) {
      const double h = 1e-6;
      JointAngles tp = *th, tm = *th;
      tp[j] += h;
      tm[j] -= h;
      const auto Rp = k.forward(tp, R);
      const auto Rm = k.forward(tm, R);
      ASSERT_TRUE(Rp && Rm);
      const Eigen::AngleAxisd d(Rp->rotation * Rm->rotation.transpose());
      const Vec3 omega = d.axis() * d.angle() / (2 * h);
      EXPECT_LT((omega - J->J.col(j)).norm(), 1e-6) << "column " << j;
    }
    EXPECT_GE(J->kappa, 1.0 - 1e-12);
    EXPECT_NEAR(k.singularity_margin(*th, R), 1.0 / J->kappa, 1e-15);
  }
}

}  // namespace
}  // namespace rehab::kin
