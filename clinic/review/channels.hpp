#pragma once
// A device's channels as Foxglove reads them, shared by rehab-review's MCAP
// export (export.cpp) and the live bridge rehab-bridge (clinic/bridge), so
// a recorded session and a live device look the same in Foxglove:
//   /state   rehab::msg::DeviceState    the bytes the device puts on the bus
//   /events  rehab::msg::SessionEvent   (fastddsgen's CDR of the type)
//   /faults  rehab::msg::FaultEvent
//   /gaps    rehab::msg::SequenceGap    (export only: the recorder's gaps)
//   /tf      foxglove::FrameTransform   the handle's pose, frame "base" -> "handle"
//   /log     foxglove::Log              session events and faults as text
// Every channel: message encoding "cdr", schema encoding "omgidl" (the
// platform's IDL generated from idl/ at build time, Foxglove's own
// definitions for the two foxglove types).
//
// Thread safety: the free functions are pure; a CdrSerializer belongs to
// one thread. Not real-time code (allocates).
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>

#include "device.h"      // rehab::msg::DeviceState, FaultEvent
#include "recording.h"   // rehab::msg::SequenceGap
#include "session.h"     // rehab::msg::SessionEvent

namespace rehab::review::channels {

inline constexpr std::string_view kMessageEncoding = "cdr";
inline constexpr std::string_view kSchemaEncoding = "omgidl";

enum class Channel { kState, kEvents, kFaults, kGaps, kTf, kLog };

struct Schema {
  std::string_view topic;        // "/state", ...
  std::string_view schema_name;  // "rehab::msg::DeviceState", ...
  std::string schema;            // OMG IDL text
};
Schema schema(Channel c);

// fastddsgen's serialisation of the bus types (what DDS puts on the wire:
// encapsulation header + plain CDR, little endian). Empty when a message
// does not fit its type's bounds.
class CdrSerializer {
 public:
  CdrSerializer();
  ~CdrSerializer();
  CdrSerializer(const CdrSerializer&) = delete;
  CdrSerializer& operator=(const CdrSerializer&) = delete;
  std::string state(const msg::DeviceState& m);
  std::string event(const msg::SessionEvent& m);
  std::string fault(const msg::FaultEvent& m);
  std::string gap(const msg::SequenceGap& m);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// foxglove::FrameTransform of a state sample at its UTC time: translation =
// position_m (the ULRR's handle; zero for SPINDLE), rotation =
// orientation_wxyz (SPINDLE's platform; identity for the ULRR).
std::string frame_transform(const msg::DeviceState& s, std::string_view parent_frame = "base",
                            std::string_view child_frame = "handle");

enum class LogLevel : std::uint32_t { kUnknown = 0, kDebug = 1, kInfo = 2, kWarning = 3, kError = 4, kFatal = 5 };

// foxglove::Log at `utc_ns` (negative: 0), `name` = the device id.
std::string log(std::int64_t utc_ns, LogLevel level, std::string_view message, std::string_view name);

struct LogLine {
  LogLevel level = LogLevel::kInfo;
  std::string text;
};
// "block_start (block 0, repetition 0, passive_trajectory): detail"; an abort
// is a warning, every other event information.
LogLine event_log(const msg::SessionEvent& e);
// "fault joint_limit raised on axis 1: message", the level by severity.
LogLine fault_log(const msg::FaultEvent& f);

}  // namespace rehab::review::channels
