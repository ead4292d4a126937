#include "device/dds/silence_ladder.hpp"

#include <algorithm>
#include <string>

namespace rehab::dds {

Status validate(const SilenceLadderOptions& o) {
  if (o.silence_ns <= 0) return error("the silence deadline must be positive, got " + std::to_string(o.silence_ns) + " ns");
  if (o.max_backoff_ns < o.silence_ns)
    return error("the maximum back-off (" + std::to_string(o.max_backoff_ns / 1'000'000) +
                 " ms) must not be shorter than the silence deadline (" + std::to_string(o.silence_ns / 1'000'000) +
                 " ms)");
  return {};
}

RecoveryAction SilenceLadder::poll(std::int64_t now_ns, bool matched, std::int64_t last_heard_ns) {
  recovered_now_ = false;
  abandoned_now_ = false;
  if (climbing() && last_heard_ns > heard_ns_) {
    ++recoveries_;
    recovered_now_ = true;
    step_ = 0;
    silent_ns_ = 0;
    unmatched_ = false;
    in_match_ = matched;
    matched_since_ns_ = now_ns;
    return RecoveryAction::kNone;
  }
  // The silence counts from the later of the last sample heard and the
  // start of the current match: a peer that matched only now is not silent.
  if (matched && !in_match_) {
    in_match_ = true;
    matched_since_ns_ = now_ns;
  } else if (!matched && !climbing()) {
    in_match_ = false;
  }
  silent_ns_ = now_ns - (last_heard_ns != 0 ? last_heard_ns : matched_since_ns_);
  if (!climbing()) {
    if (!matched) return RecoveryAction::kNone;
    if (now_ns - std::max(last_heard_ns, matched_since_ns_) < o_.silence_ns) return RecoveryAction::kNone;
    heard_ns_ = last_heard_ns;
    step_ = 1;
    delay_ns_ = o_.silence_ns;
    next_ns_ = now_ns + delay_ns_;
    ++endpoints_;
    return RecoveryAction::kRecreateEndpoints;
  }
  if (!o_.climb_unmatched) {
    if (matched) {
      unmatched_ = false;
    } else {
      // A recreated reader takes a while to match again (seconds with
      // DDS-Security over TCP): no step meanwhile, and the climb ends only
      // when the peer stays unmatched for a whole silence deadline.
      if (!unmatched_) {
        unmatched_ = true;
        unmatched_since_ns_ = now_ns;
      }
      if (now_ns - unmatched_since_ns_ < o_.silence_ns) return RecoveryAction::kNone;
      step_ = 0;
      in_match_ = false;
      unmatched_ = false;
      abandoned_now_ = true;
      return RecoveryAction::kNone;
    }
  }
  if (now_ns < next_ns_) return RecoveryAction::kNone;
  ++step_;
  delay_ns_ = std::min(delay_ns_ * 2, o_.max_backoff_ns);
  next_ns_ = now_ns + delay_ns_;
  if (o_.participant_steps) {
    ++participants_;
    return RecoveryAction::kRecreateParticipant;
  }
  ++endpoints_;
  return RecoveryAction::kRecreateEndpoints;
}

}  // namespace rehab::dds
