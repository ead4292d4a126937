#pragma once
// StatusTracker: a device's low-rate DeviceStatus (idl/device_status.idl)
// from its state samples, for the clinic.
//
// Why: the clinic shows the newest mode, safety, fault, session and block
// of each device; reading the full-rate DeviceState for that cost it one
// DDS message per sample, and Fast DDS 2.9.1 has no reader-side time-based
// filter. The device summarises instead: a status every period, and at
// once with the first sample that changes what the clinic shows, so a fault
// reaches the console with the sample that raised it, not a period later.
//
// Runs on the device service's DDS publisher thread (the control loop's
// state queue is drained there): never on the RT thread. update() is
// allocation-free once constructed (fixed-size fields and bounded strings).
// The period is measured in the samples' own time (stamp_mono_ns): while
// the loop hands over no samples, no status goes out, so a clinic's "no
// status for a while" means what "no state for a while" meant.
// Not thread-safe: one publisher thread owns it.
#include <cstdint>
#include <string>
#include <string_view>

#include "device/control/types.hpp"
#include "device/core/result.hpp"
#include "rehab/msg/device_status.h"

namespace rehab::device {

struct StatusOptions {
  std::int64_t period_ns = 500'000'000;  // 10 ms..60 s: a status at least this often while samples arrive
};

// Refuses a period outside 10 ms..60 s, naming the option and the bound.
Status validate(const StatusOptions& o);

class StatusTracker {
 public:
  // device_id: 1..31 characters (DeviceId bound).
  static Result<StatusTracker> create(std::string_view device_id, StatusOptions opt);

  // Takes the newest state sample s; session_id is the id of
  // s.session_number ("" outside a session). True when status() is to be
  // written now: the first sample, a change of mode, safety, active fault,
  // session or block (trigger CHANGE), or period_ns of sample time since
  // the last status (PERIODIC). Each true advances status_sequence; the
  // caller sets status().published when it writes.
  bool update(const control::StateSample& s, const std::string& session_id) noexcept;

  msg::DeviceStatus& status() noexcept { return status_; }
  const msg::DeviceStatus& status() const noexcept { return status_; }
  // Statuses update() asked for by trigger (the first one in neither).
  std::uint64_t periodic() const noexcept { return periodic_; }
  std::uint64_t changes() const noexcept { return changes_; }
  const StatusOptions& options() const noexcept { return opt_; }

 private:
  StatusTracker() = default;
  StatusOptions opt_;
  msg::DeviceStatus status_;
  bool started_ = false;
  std::uint64_t session_number_ = 0;
  std::int64_t last_mono_ns_ = 0;  // sample time of the last status
  std::uint64_t periodic_ = 0, changes_ = 0;
};

}  // namespace rehab::device
