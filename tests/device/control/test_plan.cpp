// The device's ULRR references (ulrr_block_path) are the exercise catalogue's
// (idl/contract/catalogue.hpp), the same geometry the clinic validates a
// prescription against: a block's path_size_m scales the exercise's paper
// size (square side, circle diameter, eight length, arc radius) about S, and
// the drawn path fills the box the clinic checks against the reach and the
// patient's range of motion.
#include <gtest/gtest.h>

#include <algorithm>
#include <limits>

#include "idl/contract/catalogue.hpp"
#include "device/control/plan.hpp"

using namespace rehab;
using contract::TrajectoryKind;

namespace {

struct Box {
  double x_min = std::numeric_limits<double>::infinity(), x_max = -x_min;
  double y_min = x_min, y_max = -x_min;
};

Box drawn(TrajectoryKind t, double size_m) {
  control::BlockSpec b;
  b.mode = control::Mode::kPassiveTrajectory;
  b.trajectory = t;
  b.path_size_m = size_m;
  auto path = control::ulrr_block_path(b);
  EXPECT_TRUE(path) << (path ? "" : path.error().message);
  Box box;
  if (!path) return box;
  auto samples = path->sample_at_rate(1000.0);
  EXPECT_TRUE(samples);
  for (const auto& s : *samples) {
    box.x_min = std::min(box.x_min, s.p_m.x());
    box.x_max = std::max(box.x_max, s.p_m.x());
    box.y_min = std::min(box.y_min, s.p_m.y());
    box.y_max = std::max(box.y_max, s.p_m.y());
  }
  return box;
}

}  // namespace

TEST(UlrrBlockPath, FillsTheCataloguesBoxAtEverySize) {
  for (TrajectoryKind t : {TrajectoryKind::kSquare, TrajectoryKind::kCircle, TrajectoryKind::kArc,
                           TrajectoryKind::kCooperativeCircle}) {
    for (double size : {contract::ulrr_paper_size_m(t), 0.06, 0.15}) {
      SCOPED_TRACE(std::to_string(static_cast<int>(t)) + " at " + std::to_string(size) + " m");
      const auto want = contract::ulrr_path_box(t, size);
      ASSERT_TRUE(want);
      const Box got = drawn(t, size);
      // 1 kHz samples at 0.1 m/s: within 0.1 mm of every extreme.
      EXPECT_NEAR(got.x_min, want->x_min, 1e-4);
      EXPECT_NEAR(got.x_max, want->x_max, 1e-4);
      EXPECT_NEAR(got.y_min, want->y_min, 1e-4);
      EXPECT_NEAR(got.y_max, want->y_max, 1e-4);
    }
  }
}

TEST(UlrrBlockPath, ArcSizeIsItsRadius) {
  // The prescription's size of an arc is its radius (deploy/clinic/README.md):
  // 100 mm draws the paper's arc, 100 mm from S at its top.
  const Box got = drawn(TrajectoryKind::kArc, 0.1);
  EXPECT_NEAR(got.y_max - contract::kUlrrExerciseStart.y_m, 0.1, 1e-4);
}

TEST(UlrrBlockPath, TheEightStaysInsideItsBox) {
  for (double size : {0.2, 0.1}) {
    const auto want = contract::ulrr_path_box(TrajectoryKind::kEight, size);
    ASSERT_TRUE(want);
    const Box got = drawn(TrajectoryKind::kEight, size);
    EXPECT_GE(got.x_min, want->x_min - 1e-9);
    EXPECT_LE(got.x_max, want->x_max + 1e-9);
    EXPECT_NEAR(got.y_min, want->y_min, 1e-4);  // S, its lower tip
    EXPECT_NEAR(got.y_max, want->y_max, 1e-4);  // its upper tip: the eight's length above S
  }
}

TEST(UlrrBlockPath, OnlyTheUlrrExercisesHaveAPath) {
  for (std::size_t i = 0; i < contract::kTrajectoryKindCount; ++i) {
    const auto t = static_cast<TrajectoryKind>(i);
    control::BlockSpec b;
    b.trajectory = t;
    EXPECT_EQ(static_cast<bool>(control::ulrr_block_path(b)), contract::is_ulrr_exercise(t)) << i;
    EXPECT_EQ(contract::ulrr_path_box(t, 0.1).has_value(), contract::is_ulrr_exercise(t)) << i;
  }
}
