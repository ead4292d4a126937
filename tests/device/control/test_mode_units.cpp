// Each exercise mode in isolation, through its ExerciseMode interface (no
// controller, no plant: tests/device/control/mode_bench.hpp), and the
// registry that builds them.
#include <gtest/gtest.h>

#include <cmath>
#include <string_view>

#include "device/core/units.hpp"
#include "tests/device/control/mode_bench.hpp"

using namespace rehab;
using namespace rehab::control;
using hardware::DeviceModel;
using rehab::testing::ModeBench;

TEST(ModeRegistry, EveryModeIsRegisteredOnceWithItsTraits) {
  struct Expect {
    Mode id;
    std::string_view name;
    bool exercise, needs_reference, selectable;
  };
  const Expect expected[] = {
      {Mode::kIdle, "idle", false, false, true},          {Mode::kHold, "hold", false, false, true},
      {Mode::kPassiveTrajectory, "passive", true, true, true},      {Mode::kCooperativeSpring, "spring", true, false, true},
      {Mode::kAdmittance, "admittance", true, false, true}, {Mode::kAssistAsNeeded, "assist", true, true, true},
      {Mode::kRomAssessment, "rom", true, false, true},             {Mode::kProtectiveStop, "protective_stop", false, false, false},
  };
  EXPECT_EQ(registered_modes().size(), std::size(expected));
  const auto cfg = rehab::testing::device_config(DeviceModel::kSpindle);
  const ModeTable table(ModeSetup{cfg});
  for (const auto& e : expected) {
    const ModeTraits* t = find_mode(e.id);
    ASSERT_NE(t, nullptr) << e.name;
    EXPECT_EQ(t->name, e.name);
    EXPECT_EQ(to_string(e.id), e.name);
    EXPECT_EQ(t->exercise, e.exercise) << e.name;
    EXPECT_EQ(is_exercise(e.id), e.exercise) << e.name;
    EXPECT_EQ(t->needs_reference, e.needs_reference) << e.name;
    auto m = make_mode(e.id, ModeSetup{cfg});
    EXPECT_EQ(m != nullptr, e.selectable) << e.name;
    if (m) {
      EXPECT_EQ(m->id(), e.id);
    }
    ASSERT_EQ(table.get(e.id) != nullptr, e.selectable) << e.name;
    if (e.selectable) {
      EXPECT_EQ(table.get(e.id)->id(), e.id);
    }
  }
  EXPECT_EQ(find_mode(static_cast<Mode>(ModeTable::kCapacity - 1)), nullptr);
  EXPECT_EQ(table.get(static_cast<Mode>(200)), nullptr);
}

TEST(ModeValues, UnitsPerAxisFollowTheDevice) {
  EXPECT_EQ(unit_of<JointPositions>(DeviceModel::kSpindle, 2), "rad");
  EXPECT_EQ(unit_of<JointPositions>(DeviceModel::kUlrr, 0), "rad");
  EXPECT_EQ(unit_of<JointPositions>(DeviceModel::kUlrr, 2), "m");  // the lift
  EXPECT_EQ(unit_of<JointEfforts>(DeviceModel::kUlrr, 2), "N");
  EXPECT_EQ(unit_of<JointEfforts>(DeviceModel::kUlrr, 1), "Nm");
  EXPECT_EQ(unit_of<TaskPose>(DeviceModel::kUlrr, 0), "m");
  EXPECT_EQ(unit_of<TaskVelocity>(DeviceModel::kSpindle, 1), "rad/s");
  EXPECT_EQ(unit_of<TaskForce>(DeviceModel::kSpindle, 0), "Nm");
  EXPECT_EQ(unit_of<TaskForce>(DeviceModel::kUlrr, 2), "N");
  const JointPositions a(1.0, 2.0, 3.0), b(0.5, 0.5, 0.5);
  EXPECT_EQ(a - b, JointPositions(0.5, 1.5, 2.5));
  EXPECT_EQ((2.0 * b).axes(), (hardware::Axes{1.0, 1.0, 1.0}));
}

TEST(IdleMode, HoldsOnlyTheBrakedAxisTorqueFree) {
  ModeBench b(DeviceModel::kUlrr, Mode::kIdle);
  b.at_joints(b.sensed.theta, JointVelocities(0.1, -0.1, 0.01));
  b.enter();
  EXPECT_TRUE(b.sp.servo);
  EXPECT_EQ(b.sp.servo_axis, (AxisMask{false, false, true}));  // the lift, as by its brake
  EXPECT_FALSE(b.sp.free_axes_powered);
  EXPECT_FALSE(b.sp.has_task_ref);
  const JointPositions held = b.sp.theta_ref;
  EXPECT_EQ(held, b.sensed.theta);
  for (int k = 0; k < 10; ++k) (void)b.step();
  EXPECT_TRUE(b.sp.theta_dot_ref.is_zero());
  EXPECT_EQ(b.sp.theta_ref, held);
}

TEST(HoldMode, DeceleratesSmoothlyToTheReachedPoseAndFollowsNewOffsets) {
  ModeBench b(DeviceModel::kSpindle, Mode::kHold);
  const JointPositions th0 = b.sensed.theta;
  b.at_joints(th0, JointVelocities(0.5, 0.0, -0.25));
  b.enter();
  // T = 2 v_max / hold_decel = 0.2 s; target theta + v T / 2.
  const double T = 2.0 * 0.5 / b.cfg.hold_decel_si;
  double prev = 1e9;
  for (int k = 0; k < 300; ++k) {
    (void)b.step();
    EXPECT_LE(b.sp.theta_dot_ref[0], prev + 1e-12) << k;
    prev = b.sp.theta_dot_ref[0];
  }
  EXPECT_NEAR(b.sp.theta_dot_ref[0], 0.0, 1e-12);
  EXPECT_NEAR(b.sp.theta_ref[0], th0[0] + 0.5 * 0.5 * T, 1e-12);
  EXPECT_NEAR(b.sp.theta_ref[2], th0[2] - 0.5 * 0.25 * T, 1e-12);
  // New encoder offsets: the held pose moves with them.
  const JointPositions d(0.01, -0.02, 0.03);
  b.mode->shift_joints(d);
  (void)b.step();
  EXPECT_NEAR(b.sp.theta_ref[0], th0[0] + 0.5 * 0.5 * T + 0.01, 1e-12);
  EXPECT_NEAR(b.sp.theta_ref[1], th0[1] - 0.02, 1e-12);
}

TEST(SpringMode, ReferenceSettlesAtAnchorPlusForceOverStiffnessWithoutAJump) {
  for (double block_k : {0.0, 40.0}) {
    ModeBench b(DeviceModel::kUlrr, Mode::kCooperativeSpring);
    const TaskPose q0 = b.sensed.q;
    BlockSpec s;
    s.mode = Mode::kCooperativeSpring;
    s.spring_stiffness_N_m = block_k;
    b.enter(block_k > 0.0 ? b.block(s) : nullptr);
    b.sensed.force_filtered = TaskForce(2.0, -1.0, 0.0);  // N
    const double K = block_k > 0.0 ? block_k : 20.0;     // default 0.02 N/mm
    double vmax = 0.0;
    for (int k = 0; k < 3000; ++k) {
      const auto ev = b.step_following();
      EXPECT_FALSE(ev.unreachable);
      if (k == 0) {
        for (std::size_t i = 0; i < 3; ++i) EXPECT_NEAR(b.sp.q_ref[i], q0[i], 1e-5) << "a jump at the start";
      }
      vmax = std::max(vmax, std::hypot(b.sp.qd_ref[0], b.sp.qd_ref[1]));
    }
    EXPECT_NEAR(b.sp.q_ref[0] - q0[0], 2.0 / K, 1e-6) << K;
    EXPECT_NEAR(b.sp.q_ref[1] - q0[1], -1.0 / K, 1e-6) << K;
    EXPECT_NEAR(b.sp.q_ref[2] - q0[2], 0.0, 1e-9);
    EXPECT_LE(vmax, std::sqrt(2.0) * b.cfg.spring_max_speed_si + 1e-9);
    EXPECT_TRUE(b.sp.servo && b.sp.has_task_ref && b.sp.track_metrics);
  }
}

TEST(AdmittanceMode, ZeroOrderHoldIsTheExactSecondOrderStepResponse) {
  // I = 0.01 kg m^2, B = 0.1 Nm s/rad, K = 1 Nm/rad about Z': wn = 10 rad/s, zeta = 0.5.
  const double I = 0.01, B = 0.1, K = 1.0, F = 0.2;
  ModeBench b(DeviceModel::kSpindle, Mode::kAdmittance);
  BlockSpec s;
  s.mode = Mode::kAdmittance;
  s.admittance_inertia_kgm2 = I;
  s.admittance_damping_Nms_rad = B;
  s.admittance_stiffness_Nm_rad = K;
  const double q0 = b.sensed.q[2];
  b.enter(b.block(s));
  b.sensed.force_filtered = TaskForce(0.0, 0.0, F);
  const double wn = std::sqrt(K / I), z = B / (2.0 * std::sqrt(K * I)), wd = wn * std::sqrt(1.0 - z * z);
  double worst = 0.0;
  for (int k = 1; k <= 2000; ++k) {
    const auto ev = b.step();
    ASSERT_FALSE(ev.unreachable);
    const double t = static_cast<double>(k) * 1e-3;
    const double x = F / K * (1.0 - std::exp(-z * wn * t) * (std::cos(wd * t) + z / std::sqrt(1.0 - z * z) * std::sin(wd * t)));
    worst = std::max(worst, std::abs(b.sp.q_ref[2] - q0 - x));
  }
  EXPECT_LT(worst, 1e-9 * F / K);
  EXPECT_NEAR(b.sp.q_ref[0], 0.0, 1e-12);  // no force on the other axes: at rest
}

TEST(AdmittanceMode, RangeOfMotionIsAVirtualWall) {
  ModeBench b(DeviceModel::kSpindle, Mode::kAdmittance);
  SafetyLimits lim;
  lim.rom[2] = AxisRange{deg_to_rad(-10.0), deg_to_rad(10.0)};
  b.sup.set_patient_limits(lim);
  b.enter();
  b.sensed.force_filtered = TaskForce(0.0, 0.0, 0.5);  // pushes far beyond 10 deg
  for (int k = 0; k < 3000; ++k) (void)b.step();
  EXPECT_NEAR(b.sp.q_ref[2], deg_to_rad(10.0) - b.cfg.rom_margin_si, 1e-9);
  EXPECT_LE(b.sp.qd_ref[2], 0.0);
}

TEST(PassiveMode, ApproachesThenTracksThePathOneRepetitionPerPeriod) {
  ModeBench b(DeviceModel::kUlrr, Mode::kPassiveTrajectory);
  BlockSpec s;
  s.mode = Mode::kPassiveTrajectory;
  s.trajectory = TrajectoryKind::kCircle;
  s.repetitions = 2;
  const PreparedBlock* blk = b.block(s);
  ASSERT_NE(blk->path, nullptr);
  b.enter(blk);
  int run_started = 0, k_run = -1;
  for (int k = 0; k < 20000 && k_run < 0; ++k) {
    const auto ev = b.step_following();
    ASSERT_FALSE(ev.unreachable) << k;
    EXPECT_FALSE(b.sp.track_metrics);  // metrics start with the reference
    if (ev.run_started) {
      ++run_started;
      k_run = k;
    }
  }
  ASSERT_GE(k_run, 0);
  std::uint32_t reps = 0;
  double worst = 0.0;
  const int n = static_cast<int>(blk->repetition_s * 1000.0 * 2.5);
  for (int k = 1; k <= n; ++k) {
    const auto ev = b.step_following();
    ASSERT_FALSE(ev.unreachable) << k;
    run_started += ev.run_started;
    EXPECT_TRUE(b.sp.track_metrics);
    const double t = static_cast<double>(k) * 1e-3;
    const auto p = blk->path->sample(std::fmod(t, blk->repetition_s));
    worst = std::max(worst, std::hypot(b.sp.q_ref[0] - p.p_m[0], b.sp.q_ref[1] - p.p_m[1]));
    if (ev.repetitions) {
      reps += ev.repetitions;
      EXPECT_NEAR(t, reps * blk->repetition_s, 1.5e-3) << reps;
    }
  }
  EXPECT_EQ(run_started, 1);
  EXPECT_EQ(reps, 2u);
  EXPECT_LT(worst, 2e-4);  // the reference is the path (the rounding of the repetition's end aside)
  EXPECT_TRUE(b.sp.servo);
}

namespace {
// The ULRR assist on the circle, run into its reference phase.
struct AssistRun {
  explicit AssistRun(double gain) : b(DeviceModel::kUlrr, Mode::kAssistAsNeeded) {
    BlockSpec s;
    s.mode = Mode::kAssistAsNeeded;
    s.trajectory = TrajectoryKind::kCircle;
    s.repetitions = 1;
    s.assist_gain = gain;
    s.assist_deadband_si = 0.01;
    b.enter(b.block(s));
    for (int k = 0; k < 20000; ++k) {
      const auto ev = b.step_following();
      if (ev.run_started) {
        blended = ev.blend;
        break;
      }
    }
    for (int k = 0; k < 500; ++k) (void)b.step();  // on the circle, under way
  }
  // The assistance with the patient at the reference + offset, moving with it.
  TaskForce force_at(double along, double across) {
    const TaskVelocity v = b.sp.qd_ref;
    const double n = std::hypot(v[0], v[1]);
    const TaskPose q(b.sp.q_ref[0] + (along * v[0] - across * v[1]) / n,
                     b.sp.q_ref[1] + (along * v[1] + across * v[0]) / n, b.sp.q_ref[2]);
    b.at_pose(q);
    b.sensed.qd = b.sp.qd_ref;
    (void)b.step();
    return b.sp.force;
  }
  ModeBench b;
  bool blended = false;
};
double norm(const TaskForce& f) { return std::sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]); }
}  // namespace

TEST(AssistMode, ForceOnlyBeyondTheDeadbandScaledByTheGainNeverPullingBack) {
  AssistRun half(0.5);
  EXPECT_TRUE(half.blended);
  EXPECT_FALSE(half.b.sp.servo);  // transparent in the reference phase
  EXPECT_TRUE(half.b.sp.has_task_ref);
  EXPECT_EQ(norm(half.force_at(0.0, 0.005)), 0.0);   // inside the deadband
  EXPECT_EQ(norm(half.force_at(0.03, 0.0)), 0.0);    // ahead along the path: no pull back
  const double kp = half.b.cfg.assist_kp[0];
  const double f_half = norm(half.force_at(0.0, 0.03));
  EXPECT_NEAR(f_half, 0.5 * kp * (0.03 - 0.01), 0.02 * f_half);
  AssistRun full(1.0);
  EXPECT_NEAR(norm(full.force_at(0.0, 0.03)), 2.0 * f_half, 0.02 * f_half);
  AssistRun none(0.0);
  EXPECT_EQ(norm(none.force_at(0.0, 0.05)), 0.0);
}

TEST(RomMode, TransparentAndCountsAnExcursionOutAndBack) {
  ModeBench b(DeviceModel::kSpindle, Mode::kRomAssessment);
  BlockSpec s;
  s.mode = Mode::kRomAssessment;
  s.duration_s = 10.0;
  const PreparedBlock* blk = b.block(s);
  const double E = blk->expected_excursion_si;
  ASSERT_GT(E, 0.0);
  const TaskPose home = b.sensed.q;
  b.enter(blk);
  EXPECT_FALSE(b.sp.servo);
  EXPECT_EQ(b.sp.servo_axis, (AxisMask{false, false, false}));  // SPINDLE has no brake
  b.at_pose(TaskPose(home[0] + 0.4 * E, home[1], home[2]));
  EXPECT_EQ(b.step().repetitions, 0u);
  b.at_pose(TaskPose(home[0] + 0.6 * E, home[1], home[2]));
  EXPECT_EQ(b.step().repetitions, 0u);
  b.at_pose(TaskPose(home[0] + 0.3 * E, home[1], home[2]));
  EXPECT_EQ(b.step().repetitions, 0u);
  b.at_pose(TaskPose(home[0] + 0.1 * E, home[1], home[2]));
  EXPECT_EQ(b.step().repetitions, 1u);
  EXPECT_EQ(b.step().repetitions, 0u);
  // Without a block there is nothing to count.
  b.enter();
  b.at_pose(TaskPose(home[0] + 0.6 * E, home[1], home[2]));
  (void)b.step();
  b.at_pose(home);
  EXPECT_EQ(b.step().repetitions, 0u);
}
