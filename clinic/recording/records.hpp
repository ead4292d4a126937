#pragma once
// Plain C++ records the recorder stores: one per DDS topic, without DDS types,
// so the DDS subscriber process (services/recorder) only converts and pushes.
//
// StateSample is trivially copyable with fixed-size ids (DeviceId is
// string<32>, EntityId string<64> in idl/common.idl: idl/contract/ids.hpp), so
// pushing one from a DDS listener thread never allocates. The other records are low-rate and use
// std::string.
// Units: SI as in the IDL; arrays follow the device's axes (idl/common.idl):
//   SPINDLE joints: 3 motors (rad); task: pose_x, pose_y (unit-vector
//     components of the handle axis Z'), phi (rad); task velocity: angular
//     velocity in the base frame (rad/s).
//   ULRR joints: drive 1, drive 2 (rad), lift (m); task: x, y, z (m);
//     task velocity: linear velocity (m/s).
#include <array>
#include <cstdint>
#include <cstring>
#include <string>
#include <string_view>
#include <type_traits>

#include "idl/contract/device.hpp"
#include "idl/contract/enums.hpp"
#include "idl/contract/ids.hpp"

namespace rehab::recording {

using contract::Axes;

// Fixed-capacity, NUL-padded id. assign() refuses (returns false) rather than
// truncates: a truncated id could merge two sessions.
template <std::size_t N>
struct FixedId {
  std::array<char, N + 1> chars{};

  bool assign(std::string_view s) noexcept {
    if (s.size() > N || s.find('\0') != std::string_view::npos) return false;
    chars.fill('\0');
    std::memcpy(chars.data(), s.data(), s.size());
    return true;
  }
  std::string_view view() const noexcept { return std::string_view(chars.data()); }
  std::string str() const { return std::string(view()); }
  bool empty() const noexcept { return chars[0] == '\0'; }
  friend bool operator==(const FixedId& a, const FixedId& b) noexcept { return a.view() == b.view(); }
};

using DeviceKey = FixedId<contract::kDeviceIdMaxLength>;
using EntityKey = FixedId<contract::kEntityIdMaxLength>;

using contract::DeviceModel;

// rehab::msg::SessionEventKind values, plus recorder notes (>= 1000) that the
// recorder itself writes to the event log (never sent by devices).
enum class EventKind : std::int32_t {
  kStart = 0,
  kBlockStart = 1,
  kRepetition = 2,
  kBlockEnd = 3,
  kRestStart = 4,
  kRestEnd = 5,
  kPause = 6,
  kResume = 7,
  kStop = 8,
  kAbort = 9,
  kRecorderSequenceReset = 1000,  // device sequence number went backwards
  kRecorderResumed = 1001,        // a restarted recorder continued this session
};

const char* to_string(EventKind k) noexcept;
// The device's kinds are the contract's (contract::SessionEventKind, 0..9).
static_assert(static_cast<int>(EventKind::kStart) == static_cast<int>(contract::SessionEventKind::kStart) &&
              static_cast<int>(EventKind::kAbort) == static_cast<int>(contract::SessionEventKind::kAbort) &&
              contract::kSessionEventKindCount == 10);

// DeviceState (idl/device.idl), the fields the platform stores.
struct StateSample {
  DeviceKey device_id;
  EntityKey session_id;  // empty outside a session
  std::uint64_t sequence = 0;
  std::uint64_t cycle = 0;
  std::int64_t t_utc_ns = 0;
  std::int64_t t_mono_ns = 0;
  Axes joint_position_si{};
  Axes joint_velocity_si{};
  Axes joint_effort_si{};
  Axes joint_reference_si{};
  Axes task_position_si{};
  Axes task_velocity_si{};
  Axes task_reference_si{};
  Axes force_N{};
  Axes torque_Nm{};
  std::int32_t mode = 0;           // rehab::msg::ExerciseMode
  std::int32_t safety = 0;         // rehab::msg::SafetyStatus
  std::int32_t active_fault = 0;   // rehab::msg::FaultCode
  std::uint32_t block_index = 0;
  std::uint32_t repetition = 0;
  double condition_number = 0.0;
  std::uint64_t loop_overruns = 0;
};
static_assert(std::is_trivially_copyable_v<StateSample>);

struct DeviceInfoRecord {
  std::string device_id;
  DeviceModel model = DeviceModel::kUnknown;
  std::string serial;
  std::string software_version;
  std::string hardware_backend;
  double control_rate_hz = 0.0;
  double state_rate_hz = 0.0;
  std::uint32_t calibration_version = 0;
  std::int64_t started_utc_ns = 0;
  std::string detail_json;  // the full DeviceInfo as JSON (geometry, limits), for audit
};

struct SessionEventRecord {
  std::string device_id;
  std::string session_id;
  std::uint64_t event_sequence = 0;
  std::int64_t t_utc_ns = 0;
  EventKind kind = EventKind::kStart;
  std::string patient_id;
  std::string prescription_id;
  std::uint32_t prescription_version = 0;
  std::uint32_t block_index = 0;
  std::uint32_t repetition = 0;
  std::int32_t mode = 0;
  std::uint64_t state_sequence = 0;  // DeviceState.sequence_number at the event
  std::string detail;
};

struct FaultRecord {
  std::string device_id;
  std::string session_id;  // filled by the recorder: the device's session at the time
  std::uint64_t fault_sequence = 0;
  std::int64_t t_utc_ns = 0;
  std::int32_t code = 0;
  std::int32_t severity = 0;
  bool active = false;
  std::uint32_t axis = 0xFFFFFFFFu;
  double measured_si = 0.0;
  double limit_si = 0.0;
  std::string message;
};

struct CommandRecord {
  std::string device_id;
  std::string session_id;  // the command's session_id field
  std::uint64_t command_sequence = 0;
  std::int64_t t_utc_ns = 0;
  std::int32_t kind = 0;  // rehab::msg::CommandKind
  std::string issuer;
  std::string block_json;  // ExerciseBlock as JSON ("" when not meaningful)
  std::uint32_t calibration_version = 0;
};

struct PrescriptionRecord {
  std::string device_id;
  std::string prescription_id;
  std::uint32_t version = 0;
  std::string patient_id;
  std::string therapist_id;
  std::int64_t issued_utc_ns = 0;
  bool active = true;
  std::string body_json;  // limits, schedule, blocks, notes
  std::int64_t seen_utc_ns = 0;
};

}  // namespace rehab::recording
