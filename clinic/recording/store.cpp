// The store interface's vocabulary that is not a storage format: clearing a
// batch and the names of end reasons and event kinds.
#include "clinic/recording/records.hpp"
#include "clinic/recording/store.hpp"

namespace rehab::recording {

void WriteBatch::clear() noexcept {
  device_infos.clear();
  device_progress.clear();
  sessions.clear();
  blocks.clear();
  samples.clear();
  events.clear();
  faults.clear();
  commands.clear();
  prescriptions.clear();
  gaps.clear();
  summaries.clear();
  run.reset();
}

const char* to_string(EndReason r) noexcept {
  switch (r) {
    case EndReason::kOpen: return "open";
    case EndReason::kStopped: return "stopped";
    case EndReason::kAborted: return "aborted";
  }
  return "unknown";
}

const char* to_string(EventKind k) noexcept {
  switch (k) {
    case EventKind::kStart: return "start";
    case EventKind::kBlockStart: return "block_start";
    case EventKind::kRepetition: return "repetition";
    case EventKind::kBlockEnd: return "block_end";
    case EventKind::kRestStart: return "rest_start";
    case EventKind::kRestEnd: return "rest_end";
    case EventKind::kPause: return "pause";
    case EventKind::kResume: return "resume";
    case EventKind::kStop: return "stop";
    case EventKind::kAbort: return "abort";
    case EventKind::kRecorderSequenceReset: return "recorder_sequence_reset";
    case EventKind::kRecorderResumed: return "recorder_resumed";
  }
  return "unknown";
}

}  // namespace rehab::recording
