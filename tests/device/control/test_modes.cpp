// Exercise modes against the simulation.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "device/core/units.hpp"
#include "tests/device/control/cut_short_circle.hpp"
#include "tests/device/control/rig.hpp"

using namespace rehab;
using namespace rehab::control;
using rehab::testing::Rig;
using hardware::DeviceModel;

namespace {
sim::SimParams passive_patient(DeviceModel m) {
  auto p = sim::default_sim_params(m);
  p.patient.behaviour = sim::PatientBehaviour::kPassive;
  return p;
}
}  // namespace

TEST(Modes, StartsIdleAndHolds) {
  Rig r(DeviceModel::kSpindle, passive_patient(DeviceModel::kSpindle));
  ASSERT_TRUE(r.ok) << r.message;
  r.run(0.5);
  EXPECT_EQ(r.ctl->mode(), Mode::kIdle);
  EXPECT_TRUE(r.ctl->tared());
  EXPECT_GT(r.states, 0u);
  BlockSpec hold;
  hold.mode = Mode::kHold;
  r.set_mode(hold);
  r.run(0.5);
  EXPECT_EQ(r.ctl->mode(), Mode::kHold);
  EXPECT_LT(r.max_true_speed(), 0.05);
}

TEST(Modes, SpindlePassiveAdlTrackingWithinBounds) {
  Rig r(DeviceModel::kSpindle, passive_patient(DeviceModel::kSpindle));
  ASSERT_TRUE(r.ok) << r.message;
  r.run(0.3);
  for (AdlTask task : {AdlTask::kJar, AdlTask::kLadle, AdlTask::kPitcher}) {
    BlockSpec b;
    b.mode = Mode::kPassiveTrajectory;
    b.trajectory = TrajectoryKind::kAdlProfile;
    b.adl_task = task;
    b.repetitions = 1;
    const Plan* p = r.plan({b});
    ASSERT_NE(p, nullptr) << r.message;
    r.prescribe(p);
    r.command(CommandKind::kStartSession);
    r.run(1.0);
    EXPECT_EQ(r.ctl->mode(), Mode::kPassiveTrajectory);
    double worst = 0.0;
    for (int k = 0; k < 12000 && r.ctl->in_session(); ++k) {
      r.step();
      if (r.ctl->mode() == Mode::kPassiveTrajectory && r.ctl->has_task_reference())
        for (std::size_t i = 0; i < 3; ++i)
          worst = std::max(worst, std::abs(r.ctl->task_reference()[i] - r.ctl->task_state().q[i]));
    }
    EXPECT_FALSE(r.ctl->in_session()) << to_string(task);
    const Axes md = r.ctl->tracking_md(), rmsd = r.ctl->tracking_rmsd();
    for (std::size_t i = 0; i < 3; ++i) {
      EXPECT_LT(md[i], deg_to_rad(1.0)) << to_string(task) << " axis " << i;
      EXPECT_LT(rmsd[i], deg_to_rad(1.5)) << to_string(task) << " axis " << i;
    }
    EXPECT_LT(worst, deg_to_rad(4.0)) << to_string(task);
    EXPECT_GE(r.count_events(SessionEventKind::kRepetition), 1u);
    EXPECT_TRUE(r.faults.empty());
  }
}

TEST(Modes, UlrrPassiveCircleTrackingWithinBounds) {
  Rig r(DeviceModel::kUlrr, passive_patient(DeviceModel::kUlrr));
  ASSERT_TRUE(r.ok) << r.message;
  r.run(0.3);
  BlockSpec b;
  b.mode = Mode::kPassiveTrajectory;
  b.trajectory = TrajectoryKind::kCircle;
  b.repetitions = 1;
  const Plan* p = r.plan({b});
  ASSERT_NE(p, nullptr) << r.message;
  r.prescribe(p);
  r.command(CommandKind::kStartSession);
  r.step();
  while (r.ctl->in_session() && r.cycle < 40000) r.step();
  EXPECT_FALSE(r.ctl->in_session());
  const Axes md = r.ctl->tracking_md(), rmsd = r.ctl->tracking_rmsd();
  // The paper measured MD 0.87 mm, RMSD 1.26 mm in x on the real robot.
  EXPECT_LT(md[0], 1e-3);
  EXPECT_LT(rmsd[0], 1.5e-3);
  EXPECT_LT(md[1], 1e-3);
  EXPECT_TRUE(r.faults.empty()) << static_cast<int>(r.faults.empty() ? 0 : static_cast<int>(r.faults[0].code));
  EXPECT_EQ(r.count_events(SessionEventKind::kBlockEnd), 1u);
  EXPECT_EQ(r.count_events(SessionEventKind::kStop), 1u);
}

// The rest after a block that ends while the handle moves (a passive circle
// cut short by its duration while heading for its lowest point, the
// prescribed ROM's lower y edge 6 mm below that): the hold decelerates, but
// not out of the ROM. It coasted 0.5 T qd (T = 2 |theta_dot|max / hold_decel)
// in task space, tens of mm on the ULRR, as after the demo plan's
// cooperative circle (a limp patient here: the robot alone moves the arm).
TEST(Modes, UlrrRestAfterABlockEndingInMotionStaysInsideTheRom) {
  const auto s = rehab::testing::cut_short_circle(passive_patient(DeviceModel::kUlrr));
  ASSERT_TRUE(s.message.empty()) << s.message;
  ASSERT_GT(s.end_cycle, 0u);
  ASSERT_TRUE(s.ends_going_down);

  Rig r(DeviceModel::kUlrr, passive_patient(DeviceModel::kUlrr));
  ASSERT_TRUE(r.ok) << r.message;
  r.run(0.3);
  const double lo = s.rom_y_lo_m;
  const Plan* p = r.plan({s.block}, s.limits);
  ASSERT_NE(p, nullptr) << r.message;
  r.prescribe(p);
  r.command(CommandKind::kStartSession);
  r.step();
  double rest_y_min = 1e9, end_vy = 0.0;
  bool rested = false;
  while (r.ctl->in_session() && r.cycle < 40000) {
    r.step();
    if (!r.ctl->resting()) continue;
    if (!rested) end_vy = r.ctl->task_state().qd[1];
    rested = true;
    rest_y_min = std::min(rest_y_min, r.ctl->task_state().q[1]);
  }
  ASSERT_TRUE(rested);
  EXPECT_LT(end_vy, -0.02);  // the block ended heading for the edge
  EXPECT_GE(rest_y_min, lo) << "the rest left the ROM: y " << rest_y_min * 1e3 << " mm, ROM from " << lo * 1e3
                            << " mm";
  EXPECT_FALSE(r.has_fault(FaultCode::kRangeOfMotion));
  EXPECT_EQ(r.count_events(SessionEventKind::kRestEnd), 1u);
  EXPECT_EQ(r.count_events(SessionEventKind::kStop), 1u);
}

namespace {
// A patient who pushes with a constant task force from t = grip_s.
sim::SimParams pushing(DeviceModel m, Axes f, double grip_s) {
  auto p = sim::default_sim_params(m);
  p.patient.behaviour = sim::PatientBehaviour::kForce;
  p.patient.constant_force = f;
  p.patient.grip_delay_s = grip_s;
  return p;
}
}  // namespace

TEST(Modes, SpringDisplacementIsForceOverStiffness) {
  // ULRR paper eq. 13 with K = 0.02 N/mm = 20 N/m: 2 N moves the handle 0.1 m.
  {
    Rig r(DeviceModel::kUlrr, pushing(DeviceModel::kUlrr, {2.0, -1.0, 0.0}, 1.0));
    ASSERT_TRUE(r.ok) << r.message;
    r.run(0.5);
    BlockSpec b;
    b.mode = Mode::kCooperativeSpring;
    r.set_mode(b);
    r.run(0.3);
    const Axes q0 = r.ctl->task_state().q;
    r.run(6.0);
    const Axes q1 = r.ctl->task_state().q;
    EXPECT_NEAR(q1[0] - q0[0], 2.0 / 20.0, 0.004);
    EXPECT_NEAR(q1[1] - q0[1], -1.0 / 20.0, 0.004);
    EXPECT_NEAR(q1[2] - q0[2], 0.0, 0.002);
    EXPECT_TRUE(r.faults.empty());
  }
  {
    // SPINDLE analogue: 0.3 Nm about Z' with K = 1.5 Nm/rad turns the handle 0.2 rad.
    Rig r(DeviceModel::kSpindle, pushing(DeviceModel::kSpindle, {0.0, 0.0, 0.3}, 1.0));
    ASSERT_TRUE(r.ok) << r.message;
    r.run(0.5);
    BlockSpec b;
    b.mode = Mode::kCooperativeSpring;
    b.spring_stiffness_Nm_rad = 1.5;
    r.set_mode(b);
    r.run(0.3);
    const Axes q0 = r.ctl->task_state().q;
    r.run(4.0);
    const Axes q1 = r.ctl->task_state().q;
    EXPECT_NEAR(q1[2] - q0[2], 0.2, 0.01);
    EXPECT_NEAR(q1[0] - q0[0], 0.0, 0.01);
  }
}

TEST(Modes, AdmittanceStepResponseMatchesSecondOrder) {
  // I = 0.01 kg m^2, B = 0.1 Nm s/rad, K = 1 Nm/rad about Z': wn = 10 rad/s, zeta = 0.5.
  const double I = 0.01, B = 0.1, K = 1.0, F = 0.2;
  Rig r(DeviceModel::kSpindle, pushing(DeviceModel::kSpindle, {0.0, 0.0, F}, 1.0));
  ASSERT_TRUE(r.ok) << r.message;
  r.run(0.5);
  BlockSpec b;
  b.mode = Mode::kAdmittance;
  b.adl_task = AdlTask::kNone;
  b.admittance_inertia_kgm2 = I;
  b.admittance_damping_Nms_rad = B;
  b.admittance_stiffness_Nm_rad = K;
  r.set_mode(b);
  r.run(0.5);  // to t = 1.0 s, when the push starts
  const double q0 = r.ctl->task_state().q[2];
  const double wn = std::sqrt(K / I), z = B / (2.0 * std::sqrt(K * I)), wd = wn * std::sqrt(1.0 - z * z);
  double worst = 0.0, peak = 0.0;
  for (int k = 0; k < 2000; ++k) {
    r.step();
    const double t = static_cast<double>(k + 1) * 1e-3;
    const double x = F / K * (1.0 - std::exp(-z * wn * t) * (std::cos(wd * t) + z / std::sqrt(1.0 - z * z) * std::sin(wd * t)));
    const double q = r.ctl->task_state().q[2] - q0;
    worst = std::max(worst, std::abs(q - x));
    peak = std::max(peak, q);
  }
  // Within 6 % of the final value (force filter, servo lag, quantisation).
  EXPECT_LT(worst, 0.06 * F / K);
  // Overshoot of zeta = 0.5: exp(-pi zeta / sqrt(1 - zeta^2)) = 16.3 %.
  EXPECT_NEAR(peak / (F / K), 1.163, 0.04);
  EXPECT_NEAR(r.ctl->task_state().q[2] - q0, F / K, 0.01);
}

TEST(Modes, AdlObjectPresetsAreStableAndRender) {
  for (AdlTask t : {AdlTask::kJar, AdlTask::kLadle, AdlTask::kPitcher, AdlTask::kBook, AdlTask::kCup,
                    AdlTask::kScrewdriver}) {
    auto p = sim::default_sim_params(DeviceModel::kSpindle);
    p.patient.intent = sim::PatientIntent::kAdl;
    p.patient.adl_task = static_cast<std::uint8_t>(t);
    p.patient.grip_delay_s = 0.3;
    Rig r(DeviceModel::kSpindle, p);
    ASSERT_TRUE(r.ok);
    r.run(0.25);
    BlockSpec b;
    b.mode = Mode::kAdmittance;
    b.adl_task = t;
    b.duration_s = 6.0;
    r.set_mode(b);
    r.run(6.5);
    EXPECT_TRUE(r.faults.empty()) << to_string(t) << " " << (r.faults.empty() ? "" : hardware::to_string(r.faults[0].code));
    // The patient moved the virtual object along its own axis.
    const auto obj = adl_object_preset(t);
    double moved = 0.0;
    for (std::size_t i = 0; i < 3; ++i)
      if (obj.object_axis[i]) moved = std::max(moved, r.ctl->rom_max()[i] - r.ctl->rom_min()[i]);
    EXPECT_GT(moved, deg_to_rad(10.0)) << to_string(t);
  }
}

TEST(Modes, CooperativeAdlShowsAGuideThePatientImitates) {
  // Intent "display": the virtual patient knows nothing of the task and
  // imitates what the display shows, which the controller fills with the
  // ADL guide in the cooperative modes.
  auto p = sim::default_sim_params(DeviceModel::kSpindle);
  p.patient.intent = sim::PatientIntent::kDisplay;
  p.patient.grip_delay_s = 0.3;
  Rig r(DeviceModel::kSpindle, p);
  ASSERT_TRUE(r.ok);
  r.run(0.25);
  const Axes start = r.ctl->task_state().q;
  BlockSpec b;
  b.mode = Mode::kAdmittance;
  b.adl_task = AdlTask::kCup;  // a_y out and back to 40 deg, 4 s
  b.duration_s = 8.0;
  r.set_mode(b);
  Axes gmin{1e9, 1e9, 1e9}, gmax{-1e9, -1e9, -1e9};
  double first_jump = 0.0;
  for (int k = 0; k < 8000; ++k) {
    r.step();
    const Axes& g = r.ctl->displayed_target();
    if (k == 0)
      for (std::size_t i = 0; i < 3; ++i) first_jump = std::max(first_jump, std::abs(g[i] - start[i]));
    for (std::size_t i = 0; i < 3; ++i) {
      gmin[i] = std::min(gmin[i], g[i]);
      gmax[i] = std::max(gmax[i], g[i]);
    }
  }
  EXPECT_TRUE(r.faults.empty()) << (r.faults.empty() ? "" : hardware::to_string(r.faults[0].code));
  // The guide starts where the handle is (no jump) and spans the task.
  EXPECT_LT(first_jump, deg_to_rad(0.5));
  EXPECT_NEAR(gmax[1] - gmin[1], deg_to_rad(40.0), deg_to_rad(4.0));
  // The patient imitated it through the admittance: the handle moved about Y.
  EXPECT_GT(r.ctl->rom_max()[1] - r.ctl->rom_min()[1], deg_to_rad(5.0));
}

TEST(Modes, AssistOnlyWhenBehindBeyondDeadband) {
  auto run = [](double gain, sim::PatientBehaviour beh, double* rms_force, double* max_force_in_deadband) {
    auto p = sim::default_sim_params(DeviceModel::kSpindle);
    p.patient.behaviour = beh;
    p.patient.intent = sim::PatientIntent::kDisplay;
    p.patient.reaction_lag_s = 0.05;
    p.patient.strength = 0.6;
    Rig r(DeviceModel::kSpindle, p);
    r.feed_display = true;
    r.run(0.3);
    BlockSpec b;
    b.mode = Mode::kAssistAsNeeded;
    b.adl_task = AdlTask::kPitcher;
    b.assist_gain = gain;
    b.assist_deadband_si = deg_to_rad(3.0);
    b.repetitions = 1;
    const Plan* pl = r.plan({b});
    EXPECT_NE(pl, nullptr) << r.message;
    r.prescribe(pl);
    r.command(CommandKind::kStartSession);
    r.step();
    EXPECT_TRUE(r.ctl->in_session());
    double s2 = 0.0, inband = 0.0;
    std::uint64_t n = 0;
    while (r.ctl->in_session() && r.cycle < 20000) {
      r.step();
      if (r.ctl->mode() != Mode::kAssistAsNeeded || !r.ctl->has_task_reference()) continue;
      double e = 0.0;
      for (std::size_t i = 0; i < 3; ++i) e = std::max(e, std::abs(r.ctl->task_reference()[i] - r.ctl->task_state().q[i]));
      const Axes fa = r.ctl->task_force_command();
      const double f = std::sqrt(fa[0] * fa[0] + fa[1] * fa[1] + fa[2] * fa[2]);
      s2 += f * f;
      ++n;
      // Deep inside the deadband (no lag along the path) nothing beyond friction compensation.
      if (e < deg_to_rad(1.0)) inband = std::max(inband, f);
    }
    *rms_force = n ? std::sqrt(s2 / static_cast<double>(n)) : 0.0;
    *max_force_in_deadband = inband;
    return r.ctl->tracking_rmsd()[0];
  };
  double f_passive_full = 0.0, f_passive_half = 0.0, f_zero = 0.0, inband = 0.0, dummy = 0.0;
  const double e_full = run(1.0, sim::PatientBehaviour::kPassive, &f_passive_full, &dummy);
  const double e_zero = run(0.0, sim::PatientBehaviour::kPassive, &f_zero, &dummy);
  (void)run(0.5, sim::PatientBehaviour::kPassive, &f_passive_half, &dummy);
  const double e_follow = run(1.0, sim::PatientBehaviour::kFollow, &dummy, &inband);
  EXPECT_GT(f_passive_full, f_passive_half);          // scaled by the gain
  EXPECT_GT(f_passive_half, 0.1);
  EXPECT_EQ(f_zero, 0.0);                             // gain 0: no assistance
  EXPECT_LT(e_full, e_zero);                          // assistance reduces the lag of a passive arm
  EXPECT_LT(e_follow, e_full);                        // an active patient needs none of it
  EXPECT_EQ(inband, 0.0);                             // within the deadband: none
}

TEST(Modes, RomAssessmentRecordsExtremes) {
  auto p = sim::default_sim_params(DeviceModel::kSpindle);
  p.patient.intent = sim::PatientIntent::kAdl;
  p.patient.adl_task = static_cast<std::uint8_t>(AdlTask::kCup);  // tips about base Y to 40 deg
  p.patient.grip_delay_s = 0.3;
  Rig r(DeviceModel::kSpindle, p);
  r.run(0.25);
  BlockSpec b;
  b.mode = Mode::kRomAssessment;
  b.duration_s = 8.0;
  const Plan* pl = r.plan({b});
  r.prescribe(pl);
  r.command(CommandKind::kStartSession);
  r.run(8.5);
  ASSERT_EQ(r.count_events(SessionEventKind::kBlockEnd), 1u);
  const SessionEventRecord* end = nullptr;
  for (const auto& s : r.sessions)
    if (s.kind == SessionEventKind::kBlockEnd) end = &s;
  ASSERT_NE(end, nullptr);
  EXPECT_GT(end->range_max[1], deg_to_rad(30.0));
  EXPECT_LT(end->range_max[1], deg_to_rad(42.0));
  EXPECT_NEAR(end->range_min[1], 0.0, deg_to_rad(3.0));
  EXPECT_GE(r.count_events(SessionEventKind::kRepetition), 1u);  // cup repetitions detected as excursions
}

TEST(Modes, TransitionsHaveNoTorqueStep) {
  // A passive block with a resisting patient, then hold, then idle, then assist:
  // the largest cycle-to-cycle change of the effort stays small at each switch.
  auto p = sim::default_sim_params(DeviceModel::kSpindle);
  p.patient.behaviour = sim::PatientBehaviour::kResist;
  p.patient.max_effort = 0.8;
  Rig r(DeviceModel::kSpindle, p);
  r.run(0.6);
  BlockSpec b;
  b.mode = Mode::kPassiveTrajectory;
  b.adl_task = AdlTask::kCup;
  b.duration_s = 30.0;
  r.set_mode(b);
  r.run(2.5);  // mid-profile, the patient pulling against the device
  auto max_jump = [&](double seconds) {
    double worst = 0.0;
    Axes prev = r.ctl->effort_command();
    for (int k = 0; k < static_cast<int>(seconds * 1000); ++k) {
      r.step();
      const Axes t = r.ctl->effort_command();
      for (std::size_t i = 0; i < 3; ++i) worst = std::max(worst, std::abs(t[i] - prev[i]));
      prev = t;
    }
    return worst;
  };
  const double steady = max_jump(0.3);
  BlockSpec hold;
  hold.mode = Mode::kHold;
  r.set_mode(hold);
  const double to_hold = max_jump(0.5);
  BlockSpec idle;
  idle.mode = Mode::kIdle;
  r.set_mode(idle);
  const double to_idle = max_jump(0.5);
  EXPECT_LT(to_hold, std::max(0.05, 3.0 * steady));
  EXPECT_LT(to_idle, std::max(0.05, 3.0 * steady));
  EXPECT_TRUE(r.faults.empty());
}
