#pragma once
// StateBatcher: groups one device's state samples into DeviceStateBatch
// messages (idl/state_batch.idl) for the recorder.
//
// Why: receiving a DDS message costs about 50 us of CPU on the reference
// machine, so the recorder cannot take 100 devices x 1 kHz one sample per
// message; N samples per message divide that cost by N (40 by default:
// clinic/recording/README.md, "The batched state stream"). The per-sample
// DeviceState stream is published as before (display, clinic, calibration).
//
// Runs on the device service's DDS publisher thread, which drains the
// control loop's lock-free state queue: never on the RT thread. add() and
// flush_due() allocate nothing once constructed (the sample sequence is
// reserved to its bound), so batching adds no allocation to that path.
//
// A batch goes out (emit is called) when
//   * it is full (max_samples),
//   * the next sample belongs to another session (a batch carries one
//     session id; idle state is the empty session), or
//   * flush_due(now) finds its oldest sample read max_age_ns or more before
//     now (bounds what a device-side batch holds back: 40 ms by default,
//     so a full batch of 40 at 1 kHz (40 ms) is not cut short, and the
//     200 ms a kill -9 of the recorder may lose still hold), or
//   * flush() (shutdown).
// emit(const msg::DeviceStateBatch&) is called synchronously; the batch is
// cleared after it returns, whether or not it was written (a sample that
// could not be written becomes a sequence gap at the recorder, never a
// silent loss).
// Not thread-safe: one publisher thread owns it.
#include <cstddef>
#include <cstdint>
#include <limits>
#include <string>
#include <string_view>

#include "device/control/types.hpp"
#include "device/core/result.hpp"
#include "rehab/msg/device.h"
#include "rehab/msg/state_batch.h"

namespace rehab::device {

// The IDL bound of DeviceStateBatch.samples.
inline constexpr std::size_t kMaxStateBatchSamples = msg::STATE_BATCH_MAX_SAMPLES;

struct StateBatchOptions {
  std::size_t max_samples = 40;           // 1..64 (the IDL bound); 40 at 1 kHz = 25 messages/s per device
  std::int64_t max_age_ns = 40'000'000;   // 1 ms..100 ms: oldest sample's age at which a partial batch goes out
};

// Refuses values outside the bounds above, naming the option and the bound.
Status validate(const StateBatchOptions& o);

// The stored fields of a controller state sample, in the IDL's units.
void to_batch_sample(const control::StateSample& s, msg::StateBatchSample& out) noexcept;
// Every field of the per-sample DeviceState (rehab/device_state) except
// device_id and session_id, which the publisher owns. The same field names and
// units as to_batch_sample; loop_period_error_ns is clamped to int32.
// Allocation-free (fixed-size fields only).
void to_device_state(const control::StateSample& s, msg::DeviceState& out) noexcept;

class StateBatcher {
 public:
  // device_id: 1..32 characters (DeviceId bound, contract::kDeviceIdMaxLength); model: its task-space layout.
  static Result<StateBatcher> create(std::string_view device_id, msg::DeviceModel model, StateBatchOptions opt);

  // Appends s. session_id is the id of s.session_number ("" outside a session).
  template <class Emit>
  void add(const control::StateSample& s, std::string_view session_id, Emit&& emit) {
    auto& v = batch_.samples();
    if (!v.empty() && (s.session_number != session_number_ || session_id != session_id_)) flush(emit);
    if (v.empty()) {
      session_number_ = s.session_number;
      if (session_id != session_id_) {
        session_id_.assign(session_id);  // within its capacity: reserved at create()
        batch_.session_id(session_id_);
      }
      oldest_mono_ns_ = s.stamp_mono_ns;
    }
    v.emplace_back();
    to_batch_sample(s, v.back());
    if (v.size() >= opt_.max_samples) flush(emit);
  }

  // Sends a partial batch whose oldest sample is at least max_age_ns old at
  // now_mono_ns (CLOCK_MONOTONIC, the clock of StateSample::stamp_mono_ns).
  // True when a batch went out.
  template <class Emit>
  bool flush_due(std::int64_t now_mono_ns, Emit&& emit) {
    if (batch_.samples().empty() || now_mono_ns - oldest_mono_ns_ < opt_.max_age_ns) return false;
    return flush(emit);
  }

  // Sends the pending samples, if any. True when a batch went out.
  template <class Emit>
  bool flush(Emit&& emit) {
    if (batch_.samples().empty()) return false;
    batch_.batch_sequence(++batches_);
    emit(static_cast<const msg::DeviceStateBatch&>(batch_));
    samples_sent_ += batch_.samples().size();
    batch_.samples().clear();  // keeps the capacity
    return true;
  }

  std::size_t pending() const noexcept { return batch_.samples().size(); }
  // Batches and samples handed to emit so far.
  std::uint64_t batches() const noexcept { return batches_; }
  std::uint64_t samples_sent() const noexcept { return samples_sent_; }
  // When flush_due() will send the pending batch (max() when none is pending).
  std::int64_t due_mono_ns() const noexcept {
    return batch_.samples().empty() ? std::numeric_limits<std::int64_t>::max() : oldest_mono_ns_ + opt_.max_age_ns;
  }
  const StateBatchOptions& options() const noexcept { return opt_; }

 private:
  StateBatcher() = default;
  StateBatchOptions opt_;
  msg::DeviceStateBatch batch_;
  std::string session_id_;  // what batch_.session_id() holds, for an allocation-free comparison
  std::uint64_t session_number_ = 0;
  std::int64_t oldest_mono_ns_ = 0;
  std::uint64_t batches_ = 0, samples_sent_ = 0;
};

}  // namespace rehab::device
