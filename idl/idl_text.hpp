#pragma once
// The OMG IDL text of the platform's types, as MCAP "omgidl" schemas carry
// it: for each root file of idl/, that file and every file it includes, in
// include order, without the #include lines (one self-contained document).
// Generated at build time from the .idl files (cmake/IdlText.cmake), never
// copied by hand. Thread-safe (constant data).
#include <string_view>

namespace rehab::idl_text {

std::string_view device() noexcept;     // DeviceState, FaultEvent, ... (device.idl, exercise.idl, common.idl)
std::string_view session() noexcept;    // SessionEvent, SessionSummary (session.idl, common.idl)
std::string_view recording() noexcept;  // RecordingProgress, SequenceGap (recording.idl, common.idl)

}  // namespace rehab::idl_text
