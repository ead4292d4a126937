#pragma once
// The session sequencer: owns the plans the controller holds (the accepted
// prescription, SET_MODE's one-block plan, the plan that runs) and the
// sequence of a session: start, blocks, repetitions, rests, pause / resume,
// end and abort, and the metrics of the running block (MD / RMSD against the
// reference or guide, extremes per task axis).
//
// The end of a session (a SESSION_EVENT STOP or ABORT, the session cleared,
// the running plan handed back) is written once, in end(); every path that
// ends a session goes through it: the last block or rest done, STOP_SESSION,
// SET_MODE over a session, the prescription revoked, an emergency stop, the
// shutdown. A plan is handed back (SessionHost::retire_plan) exactly once,
// when the sequencer holds it nowhere any more.
//
// The sequencer switches modes and publishes through its host (the
// controller), which stamps the events (time, mode, state sequence number)
// and ignores mode switches while a stop is latched (the stop generator owns
// the output then).
//
// Units: time in s; task values in the task chart (values.hpp).
// Threads and real-time safety: the control thread only; every member
// function is allocation-free, bounded and noexcept.
#include <algorithm>
#include <cmath>
#include <cstdint>

#include "device/control/sensing.hpp"
#include "device/control/setpoint.hpp"
#include "device/control/types.hpp"
#include "device/control/values.hpp"

namespace rehab::control {

class SessionHost {
 public:
  // Switch to mode m, blended (block: the running block, or null).
  virtual void enter_mode(Mode m, const PreparedBlock* block) noexcept = 0;
  // Publish an event; the host fills event_sequence, the stamps, the mode
  // and the state sequence number.
  virtual void emit_session_event(SessionEventRecord& r) noexcept = 0;
  // A plan no longer used, back to its owner (the non-RT side).
  virtual void retire_plan(const Plan* p) noexcept = 0;

 protected:
  ~SessionHost() = default;
};

// Metrics of one block.
class BlockMetrics {
 public:
  void reset() noexcept {
    reset_tracking();
    range_init_ = false;
  }
  // The reference phase began: MD / RMSD restart (the extremes do not).
  void reset_tracking() noexcept {
    md_sum_ = ms_sum_ = TaskPose{};
    n_ = 0;
  }
  void observe_pose(const TaskPose& q) noexcept {
    if (!range_init_) {
      min_ = max_ = q;
      range_init_ = true;
    }
    for (std::size_t i = 0; i < 3; ++i) {
      min_[i] = std::min(min_[i], q[i]);
      max_[i] = std::max(max_[i], q[i]);
    }
  }
  void observe_error(const TaskPose& target, const TaskPose& q) noexcept {
    for (std::size_t i = 0; i < 3; ++i) {
      const double e = target[i] - q[i];
      md_sum_[i] += std::abs(e);
      ms_sum_[i] += e * e;
    }
    ++n_;
  }
  // Mean and root-mean-square distance per task axis (0 before any sample).
  TaskPose md() const noexcept {
    TaskPose r{};
    if (n_ == 0) return r;
    for (std::size_t i = 0; i < 3; ++i) r[i] = md_sum_[i] / static_cast<double>(n_);
    return r;
  }
  TaskPose rmsd() const noexcept {
    TaskPose r{};
    if (n_ == 0) return r;
    for (std::size_t i = 0; i < 3; ++i) r[i] = std::sqrt(ms_sum_[i] / static_cast<double>(n_));
    return r;
  }
  const TaskPose& range_min() const noexcept { return min_; }
  const TaskPose& range_max() const noexcept { return max_; }

 private:
  TaskPose md_sum_, ms_sum_;
  std::uint64_t n_ = 0;
  TaskPose min_, max_;
  bool range_init_ = false;
};

class SessionSequencer {
 public:
  explicit SessionSequencer(SessionHost& host) noexcept : host_(host) {}

  // ---- plans
  // A newly accepted prescription (null: revoked). Revoking the plan a
  // session runs ends that session (STOP) and holds.
  void set_prescription(const Plan* p) noexcept;

  // ---- commands; CommandAck::Reason::kNone = accepted
  CommandAck::Reason start(std::uint64_t session_number) noexcept;  // START_SESSION
  CommandAck::Reason pause() noexcept;                              // PAUSE: hold
  CommandAck::Reason resume() noexcept;   // RESUME: the interrupted block again from the current pose
  CommandAck::Reason stop() noexcept;     // STOP_SESSION: ends a session or a single block, then hold
  // SET_MODE: one block (an exercise mode) or a state (idle, hold); ends a
  // running session first.
  CommandAck::Reason set_mode(const Plan* one_block) noexcept;

  // ---- the stop generator took over: an emergency stop aborts the
  // session, a protective stop pauses it.
  void on_stop(bool emergency, FaultCode cause) noexcept;
  // ---- shutdown: ends what runs without switching modes.
  void end_for_shutdown() noexcept;

  // ---- each cycle; update() not while a stop is latched.
  void update(double dt) noexcept;
  void count_repetitions(std::uint32_t n) noexcept;
  void restart_tracking() noexcept { metrics_.reset_tracking(); }
  void observe(const SensedState& s, const Setpoint& sp) noexcept {
    if (!block_active_) return;
    if (s.fk_ok) metrics_.observe_pose(s.q);
    // Against the guide where there is one: how closely the patient imitates the task.
    if (sp.track_metrics && sp.has_task_ref) metrics_.observe_error(sp.has_guide ? sp.guide : sp.q_ref, s.q);
  }

  // ---- state
  bool in_session() const noexcept { return session_ != 0; }
  std::uint64_t session_number() const noexcept { return session_; }
  bool block_active() const noexcept { return block_active_; }
  bool paused() const noexcept { return paused_; }
  bool resting() const noexcept { return resting_; }
  std::uint32_t block_index() const noexcept { return block_; }
  std::uint32_t repetition() const noexcept { return reps_; }
  const Plan* prescription() const noexcept { return prescription_; }
  const Plan* running_plan() const noexcept { return running_; }
  const BlockMetrics& metrics() const noexcept { return metrics_; }

 private:
  void start_block(std::uint32_t index) noexcept;
  void finish_block() noexcept;
  void next_block_or_end() noexcept;
  void end(SessionEventKind kind, FaultCode cause) noexcept;
  void event(SessionEventKind kind, FaultCode cause = FaultCode::kNone) noexcept;
  void retire(const Plan* p) noexcept;

  SessionHost& host_;
  const Plan* prescription_ = nullptr;  // the accepted prescription (owned by the service)
  const Plan* adhoc_ = nullptr;         // SET_MODE's one-block plan
  const Plan* running_ = nullptr;
  std::uint64_t session_ = 0;           // 0: no session
  std::uint32_t block_ = 0;
  std::uint32_t reps_ = 0;
  double t_block_ = 0.0;
  double t_rest_ = 0.0;
  bool block_active_ = false;
  bool resting_ = false;
  bool paused_ = false;
  BlockMetrics metrics_;
};

}  // namespace rehab::control
