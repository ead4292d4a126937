#pragma once
// Sequence-gap detection for one device's DeviceState stream.
// DeviceState.sequence_number grows by one per published sample, so every
// jump forward is a set of lost samples: first missing number and count.
// O(1), no allocation, noexcept: usable on any thread.
#include <cstdint>

namespace rehab::recording {

class GapDetector {
 public:
  enum class Kind {
    kFirst,      // first sample seen (nothing to compare with)
    kInOrder,    // last + 1
    kGap,        // last + 1 + count: count samples lost, starting at first_missing
    kDuplicate,  // same number again (a re-delivery): not stored twice
    kReset,      // went backwards: the device (service) restarted its counter
  };
  struct Observation {
    Kind kind = Kind::kFirst;
    std::uint64_t first_missing = 0;
    std::uint64_t count = 0;
  };

  // Continue from a number seen before (a restarted recorder: the last stored
  // sequence number), so what was lost while it was down is a gap too.
  void resume_after(std::uint64_t last) noexcept {
    last_ = last;
    have_last_ = true;
    soft_ = false;
  }
  // Expect `last + 1` next (a session's START event told where the stream
  // stands before any sample arrived). Softer than resume_after: a sample at
  // or before `last` (sent before the event, delivered after it) is taken as
  // a first sample, not as a counter reset.
  void anchor(std::uint64_t last) noexcept {
    last_ = last;
    have_last_ = true;
    soft_ = true;
  }
  bool has_last() const noexcept { return have_last_; }
  std::uint64_t last() const noexcept { return last_; }

  Observation observe(std::uint64_t seq) noexcept {
    Observation o;
    const bool soft = soft_;
    soft_ = false;
    if (!have_last_ || (soft && seq <= last_)) {
      o.kind = Kind::kFirst;
    } else if (seq == last_ + 1) {
      o.kind = Kind::kInOrder;
    } else if (seq > last_) {
      o.kind = Kind::kGap;
      o.first_missing = last_ + 1;
      o.count = seq - last_ - 1;
    } else if (seq == last_) {
      return {Kind::kDuplicate, 0, 0};  // keep last_
    } else {
      o.kind = Kind::kReset;
    }
    last_ = seq;
    have_last_ = true;
    return o;
  }

 private:
  std::uint64_t last_ = 0;
  bool have_last_ = false;
  bool soft_ = false;
};

}  // namespace rehab::recording
