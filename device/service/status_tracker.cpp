#include "device/service/status_tracker.hpp"

#include <string>

namespace rehab::device {

Status validate(const StatusOptions& o) {
  if (o.period_ns < 10'000'000 || o.period_ns > 60'000'000'000)
    return error("--status-period-ms " + std::to_string(o.period_ns / 1'000'000) +
                 " is outside 10..60000 ms");
  return {};
}

Result<StatusTracker> StatusTracker::create(std::string_view device_id, StatusOptions opt) {
  if (device_id.empty() || device_id.size() > 31)
    return error("device id must have 1..31 characters, got " + std::to_string(device_id.size()));
  if (auto ok = validate(opt); !ok) return tl::unexpected(ok.error());
  StatusTracker t;
  t.opt_ = opt;
  t.status_.device_id() = std::string(device_id);
  return t;
}

bool StatusTracker::update(const control::StateSample& s, const std::string& session_id) noexcept {
  const auto mode = static_cast<msg::ExerciseMode>(s.mode);
  const auto safety = static_cast<msg::SafetyStatus>(s.safety);
  const auto fault = static_cast<msg::FaultCode>(s.active_fault);
  msg::StatusTrigger trigger = msg::STATUS_TRIGGER_PERIODIC;
  if (!started_) {
    trigger = msg::STATUS_TRIGGER_FIRST;
  } else if (mode != status_.mode() || safety != status_.safety() || fault != status_.active_fault() ||
             s.session_number != session_number_ || s.block_index != status_.block_index()) {
    trigger = msg::STATUS_TRIGGER_CHANGE;
  } else if (s.stamp_mono_ns - last_mono_ns_ < opt_.period_ns) {
    // Nothing the clinic shows changed and the period has not passed: keep
    // the newest values for the next status.
    status_.repetition(s.repetition);
    return false;
  }
  last_mono_ns_ = s.stamp_mono_ns;
  if (trigger == msg::STATUS_TRIGGER_PERIODIC) ++periodic_;
  if (trigger == msg::STATUS_TRIGGER_CHANGE) ++changes_;
  if (s.session_number != session_number_ || !started_) {
    session_number_ = s.session_number;
    // From a NUL-terminated string: Fast DDS 2.9's fixed_string::assign(ptr,
    // n) does not terminate, and the sample is serialised through c_str().
    status_.session_id() = session_id;  // bounded string: no allocation
  }
  status_.status_sequence(status_.status_sequence() + 1);
  status_.trigger(trigger);
  status_.state_sequence_number(s.sequence_number);
  status_.last_sample().utc_ns(s.stamp_utc_ns);
  status_.last_sample().mono_ns(s.stamp_mono_ns);
  status_.mode(mode);
  status_.safety(safety);
  status_.active_fault(fault);
  status_.block_index(s.block_index);
  status_.repetition(s.repetition);
  status_.loop_overruns(s.loop_overruns);
  started_ = true;
  return true;
}

}  // namespace rehab::device
