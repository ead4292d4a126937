// The exercise catalogue (idl/contract/catalogue.hpp): what each model runs, the
// ULRR exercise boxes and the ADL presets, as the clinic and the device both
// read them.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>

#include "idl/contract/catalogue.hpp"
#include "idl/contract/ids.hpp"

using namespace rehab::contract;

TEST(Catalogue, EachModelRunsItsOwnReferences) {
  for (TrajectoryKind t : reference_trajectories(DeviceModel::kUlrr)) EXPECT_TRUE(is_ulrr_exercise(t));
  for (TrajectoryKind t : spring_trajectories(DeviceModel::kUlrr))
    EXPECT_TRUE(t == TrajectoryKind::kNone || is_ulrr_exercise(t));
  ASSERT_EQ(reference_trajectories(DeviceModel::kSpindle).size(), 1u);
  EXPECT_EQ(reference_trajectories(DeviceModel::kSpindle)[0], TrajectoryKind::kAdlProfile);
  EXPECT_EQ(adl_tasks(DeviceModel::kSpindle).size(), kAdlTaskCount - 1);  // every task but kNone
  EXPECT_TRUE(adl_tasks(DeviceModel::kUlrr).empty());
  EXPECT_TRUE(reference_trajectories(DeviceModel::kUnknown).empty());
  for (ExerciseMode m : prescribable_modes())
    EXPECT_TRUE(m != ExerciseMode::kIdle && m != ExerciseMode::kHold && m != ExerciseMode::kProtectiveStop);
  EXPECT_EQ(prescribable_modes().size(), 5u);
}

TEST(Catalogue, UlrrBoxesScaleAboutTheStart) {
  const PlanarPoint s = kUlrrExerciseStart;
  for (TrajectoryKind t : {TrajectoryKind::kSquare, TrajectoryKind::kCircle, TrajectoryKind::kArc,
                           TrajectoryKind::kEight, TrajectoryKind::kCooperativeCircle}) {
    const auto paper = ulrr_path_box(t, ulrr_paper_size_m(t));
    const auto half = ulrr_path_box(t, 0.5 * ulrr_paper_size_m(t));
    ASSERT_TRUE(paper && half) << static_cast<int>(t);
    EXPECT_NEAR(half->x_max - s.x_m, 0.5 * (paper->x_max - s.x_m), 1e-12);
    EXPECT_NEAR(half->y_min - s.y_m, 0.5 * (paper->y_min - s.y_m), 1e-12);
    EXPECT_NEAR(half->y_max - s.y_m, 0.5 * (paper->y_max - s.y_m), 1e-12);
    const auto none = ulrr_path_box(t, 0.0);  // size 0: the start point alone
    EXPECT_NEAR(none->x_min, s.x_m, 1e-12);
    EXPECT_NEAR(none->y_max, s.y_m, 1e-12);
  }
  // The paper's sizes: 200 mm, but the arc's is its radius.
  EXPECT_DOUBLE_EQ(ulrr_paper_size_m(TrajectoryKind::kSquare), 0.2);
  EXPECT_DOUBLE_EQ(ulrr_paper_size_m(TrajectoryKind::kArc), 0.1);
  EXPECT_EQ(ulrr_paper_size_m(TrajectoryKind::kAdlProfile), 0.0);
  EXPECT_FALSE(ulrr_path_box(TrajectoryKind::kAdlProfile, 0.1));
}

TEST(Catalogue, EveryAdlTaskMovesAndHasAnObject) {
  for (std::size_t i = 1; i < kAdlTaskCount; ++i) {
    const auto t = static_cast<AdlTask>(i);
    const AdlMotion m = adl_motion(t);
    SCOPED_TRACE(i);
    EXPECT_GT(main_amplitude_rad(m), 0.0);
    EXPECT_GT(peak_speed_rad_s(m), 0.0);
    const auto axes = moved_axes(m);
    EXPECT_TRUE(axes[0] || axes[1] || axes[2]);
    const AdlObject o = adl_object(t);
    for (std::size_t a = 0; a < 3; ++a) {
      if (axes[a] && m.shape != AdlShape::kCircular) {
        EXPECT_TRUE(o.object_axis[a]) << "axis " << a;
      }
    }
  }
  EXPECT_EQ(main_amplitude_rad(adl_motion(AdlTask::kNone)), 0.0);
  // Out and back: peak speed A pi / T (the pitcher: 35 deg over 6 s).
  const AdlMotion pitcher = adl_motion(AdlTask::kPitcher);
  EXPECT_NEAR(peak_speed_rad_s(pitcher), 35.0 * std::numbers::pi / 180.0 * std::numbers::pi / 6.0, 1e-12);
}

TEST(SessionIdentity, OrdersByDeviceThenSession) {
  const SessionIdentity a{"d1", "s2"}, b{"d2", "s1"}, c{"d1", "s2"};
  EXPECT_LT(a, b);
  EXPECT_EQ(a, c);
  EXPECT_NE(a, (SessionIdentity{"d1", "s3"}));
}
