#pragma once
// Frame decimation for the display stream: at most one frame per period
// (60 Hz by default), always carrying the latest state sample.
//
// The state arrives at the device's rate (100..1000 Hz). A sample that
// arrives when a frame slot is free goes out at once (no added latency at
// low rates); otherwise it waits, replaced by any newer sample, until the
// next slot. Slots stay on a fixed grid while the stream is continuous (an
// average of exactly 1 / period frames per second, late wake-ups do not
// lower the rate) and restart from the next send after a pause. Times are
// monotonic nanoseconds supplied by the caller (testable without a clock).
//
// Not thread-safe: one owner thread. Real-time safe (no allocation).
#include <cstdint>
#include <limits>

namespace rehab::display {

class FrameDecimator {
 public:
  static constexpr std::int64_t kNever = std::numeric_limits<std::int64_t>::max();

  explicit FrameDecimator(std::int64_t period_ns) : period_ns_(period_ns > 0 ? period_ns : 1) {}

  // A new sample is available (the caller keeps only the latest).
  void offer() { pending_ = true; }
  bool pending() const { return pending_; }

  // True when the pending sample should be sent now; the send is then
  // recorded (the caller must send it).
  bool due(std::int64_t now_ns) {
    if (!pending_ || now_ns < next_slot_ns_) return false;
    pending_ = false;
    // On the grid when this send is within one period of its slot, else a
    // fresh start: no burst of catch-up frames after a pause.
    next_slot_ns_ = (now_ns - next_slot_ns_ < period_ns_) ? next_slot_ns_ + period_ns_ : now_ns + period_ns_;
    ++sent_;
    return true;
  }

  // When the pending sample becomes due; kNever when nothing is pending.
  std::int64_t deadline_ns() const { return pending_ ? next_slot_ns_ : kNever; }
  std::int64_t period_ns() const { return period_ns_; }
  std::uint64_t sent() const { return sent_; }

 private:
  std::int64_t period_ns_;
  std::int64_t next_slot_ns_ = std::numeric_limits<std::int64_t>::min() / 2;
  bool pending_ = false;
  std::uint64_t sent_ = 0;
};

}  // namespace rehab::display
