#pragma once
// Pieces several exercise modes share: the inverse kinematics of a task
// reference into the setpoint, the joint-rate limit of a reference step, the
// block's reference (SPINDLE ADL profile / ULRR path), the guide of the
// cooperative modes, the approach-then-reference follower of passive and
// assist, and the repetition counters of the free modes.
//
// Real-time safety: everything here is allocation-free, bounded and noexcept.
#include <cstdint>

#include "device/control/adl_profiles.hpp"
#include "device/control/modes/exercise_mode.hpp"

namespace rehab::control::modes {

// IK of the task reference (q, qd) seeded by the last joint reference; on
// success the setpoint tracks it (joint and task reference). False, with
// ev.unreachable set, when q is not reachable.
bool track_task_reference(const ModeContext& ctx, const TaskPose& q, const TaskVelocity& qd, Setpoint& sp,
                          ModeEvents& ev) noexcept;

// Scales the step from sp.q_ref to q so that no joint needs more than half
// its velocity limit (near the ULRR's inner workspace a small handle speed
// is a large joint speed).
void limit_joint_rate(const ModeContext& ctx, const Setpoint& sp, TaskPose& q, TaskVelocity& qd) noexcept;

// The block's reference: SPINDLE's ADL profile (about home) at t_run_s, or
// the ULRR path at t_path_s (x and y only; z is left as given). False when
// the block has neither.
bool sample_block_reference(const ModeContext& ctx, const PreparedBlock& b, double t_run_s, double t_path_s,
                            TaskPose& q, TaskVelocity& qd) noexcept;

// The cooperative modes' guide: the block's reference, blended in from the
// pose at the mode's start over 2 s (a guide that jumps makes a cooperating
// patient jerk).
class Guide {
 public:
  void enter(const TaskPose& start) noexcept {
    start_ = start;
    t_run_ = 0.0;
  }
  void update(const ModeContext& ctx, const PreparedBlock* b, Setpoint& sp) noexcept;

 private:
  TaskPose start_;
  double t_run_ = 0.0;
};

// Passive and assist: a quintic approach to the reference's start, then the
// block's reference, one repetition per reference period.
class ReferenceFollower {
 public:
  struct Params {
    double approach_speed_si = 0.3;
    double approach_accel_si = 1.0;
  };
  explicit ReferenceFollower(const Params& p) noexcept : p_(p) {}
  void enter(const ModeContext& ctx, const PreparedBlock* b) noexcept;
  // servo_reference: the reference goes to the joint servo (passive);
  // otherwise it is only the task reference (assist, transparent).
  ModeEvents update(const ModeContext& ctx, Setpoint& sp, bool servo_reference) noexcept;
  bool running() const noexcept { return phase_ == Phase::kRun; }

 private:
  enum class Phase : std::uint8_t { kApproach, kRun };
  Params p_;
  const PreparedBlock* block_ = nullptr;
  Phase phase_ = Phase::kApproach;
  QuinticMove move_{};  // task space
  TaskPose anchor_;
  double t_ = 0.0, t_rep_ = 0.0, t_run_ = 0.0;
};

// Free modes: one repetition per excursion beyond 50 % of the block's
// expected amplitude from the anchor and back within 20 %.
class ExcursionCounter {
 public:
  void reset() noexcept { high_ = false; }
  std::uint32_t update(const ModeContext& ctx, const PreparedBlock* b, const TaskPose& anchor) noexcept;

 private:
  bool high_ = false;
};

// Spring with the cooperative circle: one repetition per lap around the
// anchor (the circle's centre).
class LapCounter {
 public:
  void reset() noexcept {
    init_ = false;
    angle_ = 0.0;
  }
  std::uint32_t update(const ModeContext& ctx, const PreparedBlock* b, const TaskPose& anchor) noexcept;

 private:
  bool init_ = false;
  double angle_ = 0.0, prev_ = 0.0;
};

}  // namespace rehab::control::modes
