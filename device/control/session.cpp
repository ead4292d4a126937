#include "device/control/session.hpp"

#include <algorithm>
#include <cmath>

#include "device/control/modes/registry.hpp"

namespace rehab::control {

// ---------------------------------------------------------------- sequencer

void SessionSequencer::event(SessionEventKind kind, FaultCode cause) noexcept {
  SessionEventRecord e;
  e.kind = kind;
  e.session_number = session_;
  e.plan_id = running_ ? running_->id : 0;
  e.block_index = block_;
  e.repetition = reps_;
  e.cause = cause;
  e.range_min = metrics_.range_min().axes();
  e.range_max = metrics_.range_max().axes();
  e.tracking_md_si = metrics_.md().axes();
  e.tracking_rmsd_si = metrics_.rmsd().axes();
  host_.emit_session_event(e);
}

void SessionSequencer::retire(const Plan* p) noexcept {
  if (p == nullptr || p == prescription_ || p == adhoc_ || p == running_) return;
  host_.retire_plan(p);
}

// The end of a session (or of a single SET_MODE block): the only place that
// writes STOP or ABORT.
void SessionSequencer::end(SessionEventKind kind, FaultCode cause) noexcept {
  event(kind, cause);
  session_ = 0;
  block_active_ = paused_ = resting_ = false;
  const Plan* old = running_;
  running_ = nullptr;
  retire(old);
}

void SessionSequencer::start_block(std::uint32_t index) noexcept {
  if (running_ == nullptr || index >= running_->blocks.size()) return;
  block_ = index;
  reps_ = 0;
  t_block_ = 0.0;
  resting_ = false;
  paused_ = false;
  block_active_ = true;
  metrics_.reset();
  const PreparedBlock& b = running_->blocks[index];
  host_.enter_mode(b.spec.mode, &b);
  event(SessionEventKind::kBlockStart);
}

void SessionSequencer::next_block_or_end() noexcept {
  if (block_ + 1 < running_->blocks.size()) {
    start_block(block_ + 1);
  } else {
    end(SessionEventKind::kStop, FaultCode::kNone);
  }
}

void SessionSequencer::finish_block() noexcept {
  event(SessionEventKind::kBlockEnd);
  block_active_ = false;
  const double rest = running_ ? running_->blocks[block_].spec.rest_s : 0.0;
  host_.enter_mode(Mode::kHold, nullptr);
  if (session_ == 0) {
    // A single block (SET_MODE) ends in hold; its plan stays SET_MODE's.
    const Plan* old = running_;
    running_ = nullptr;
    retire(old);
    return;
  }
  if (rest > 0.0) {
    resting_ = true;
    t_rest_ = 0.0;
    event(SessionEventKind::kRestStart);
    return;
  }
  next_block_or_end();
}

void SessionSequencer::update(double dt) noexcept {
  if (paused_ || running_ == nullptr) return;
  if (resting_) {
    t_rest_ += dt;
    if (t_rest_ >= running_->blocks[block_].spec.rest_s) {
      resting_ = false;
      event(SessionEventKind::kRestEnd);
      next_block_or_end();
    }
    return;
  }
  if (!block_active_) return;
  t_block_ += dt;
  const BlockSpec& s = running_->blocks[block_].spec;
  if (s.repetitions > 0 && reps_ >= s.repetitions) {
    finish_block();
    return;
  }
  if (s.duration_s > 0.0 && t_block_ >= s.duration_s) finish_block();
}

void SessionSequencer::count_repetitions(std::uint32_t n) noexcept {
  if (!block_active_) return;
  for (std::uint32_t k = 0; k < n; ++k) {
    ++reps_;
    event(SessionEventKind::kRepetition);
  }
}

void SessionSequencer::set_prescription(const Plan* p) noexcept {
  const Plan* old = prescription_;
  prescription_ = p;
  if (p == nullptr && old != nullptr && running_ == old && session_ != 0) {
    // Revoked while running: the session ends (end() hands the plan back), hold.
    end(SessionEventKind::kStop, FaultCode::kNone);
    host_.enter_mode(Mode::kHold, nullptr);
    return;
  }
  retire(old);
}

CommandAck::Reason SessionSequencer::start(std::uint64_t session_number) noexcept {
  if (prescription_ == nullptr || prescription_->blocks.empty()) return CommandAck::Reason::kNoPrescription;
  if (session_ != 0) return CommandAck::Reason::kBadRequest;
  const Plan* old = running_;
  running_ = prescription_;
  retire(old);
  session_ = session_number != 0 ? session_number : 1;
  paused_ = resting_ = false;
  block_ = 0;
  reps_ = 0;
  event(SessionEventKind::kStart);
  start_block(0);
  return CommandAck::Reason::kNone;
}

CommandAck::Reason SessionSequencer::pause() noexcept {
  if (!block_active_ && !resting_) return CommandAck::Reason::kNoSession;
  if (!paused_) {
    paused_ = true;
    host_.enter_mode(Mode::kHold, nullptr);
    event(SessionEventKind::kPause);
  }
  return CommandAck::Reason::kNone;
}

CommandAck::Reason SessionSequencer::resume() noexcept {
  if (!paused_) return block_active_ || resting_ ? CommandAck::Reason::kNone : CommandAck::Reason::kNoSession;
  paused_ = false;
  event(SessionEventKind::kResume);
  if (block_active_ && running_ != nullptr) {
    // The interrupted repetition starts again from the current pose.
    const PreparedBlock& b = running_->blocks[block_];
    host_.enter_mode(b.spec.mode, &b);
  }
  return CommandAck::Reason::kNone;
}

CommandAck::Reason SessionSequencer::stop() noexcept {
  if (session_ == 0 && !block_active_) return CommandAck::Reason::kNone;
  end(SessionEventKind::kStop, FaultCode::kNone);
  host_.enter_mode(Mode::kHold, nullptr);
  return CommandAck::Reason::kNone;
}

CommandAck::Reason SessionSequencer::set_mode(const Plan* one_block) noexcept {
  if (one_block == nullptr || one_block->blocks.empty()) return CommandAck::Reason::kBadRequest;
  if (session_ != 0 || block_active_) end(SessionEventKind::kStop, FaultCode::kNone);
  const Plan* old_adhoc = adhoc_;
  const Mode m = one_block->blocks[0].spec.mode;
  if (!is_exercise(m)) {
    // Idle or hold: a state, not a block; the plan is not kept.
    adhoc_ = nullptr;
    retire(old_adhoc);
    host_.enter_mode(m == Mode::kIdle ? Mode::kIdle : Mode::kHold, nullptr);
    host_.retire_plan(one_block);
  } else {
    adhoc_ = one_block;
    running_ = one_block;
    retire(old_adhoc);
    start_block(0);
  }
  return CommandAck::Reason::kNone;
}

void SessionSequencer::on_stop(bool emergency, FaultCode cause) noexcept {
  if (session_ == 0 && !block_active_) return;
  if (emergency) {
    end(SessionEventKind::kAbort, cause);
    return;
  }
  if (paused_) return;
  const bool exercising = block_active_ && !resting_;
  paused_ = true;
  if (exercising || resting_) event(SessionEventKind::kPause, cause);
}

void SessionSequencer::end_for_shutdown() noexcept {
  if (session_ != 0 || block_active_) end(SessionEventKind::kStop, FaultCode::kNone);
}

}  // namespace rehab::control
