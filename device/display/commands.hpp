#pragma once
// What the page sends, and the ExerciseCommands the buttons become.
//
// Page -> bridge messages (JSON text, one per WebSocket message):
//   {"t":"command","action":"pause"|"resume"|"stop","id":7}
//   {"t":"latency","frame_ms":[31.2, ...],"render_ms":[1.1, ...]}
// "stop" is the patient's Stop button: a protective stop (the device
// decelerates and holds; a re-arm is needed to move again). The id is the
// page's correlation number, echoed in the acknowledgement.
//
// Pure functions; thread-safe.
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include "device.h"
#include "device/core/result.hpp"

namespace rehab::display {

enum class Action : std::uint8_t { kPause, kResume, kStop };

std::optional<Action> parse_action(std::string_view s);  // "pause", "resume", "stop"
std::string_view to_string(Action a);
// pause -> COMMAND_PAUSE, resume -> COMMAND_RESUME, stop -> COMMAND_PROTECTIVE_STOP.
msg::CommandKind command_kind(Action a);

struct CommandRequest {
  Action action = Action::kPause;
  std::int64_t id = 0;
};
struct LatencyReport {
  std::vector<double> frame_ms;   // device state sample -> frame on screen
  std::vector<double> render_ms;  // time to draw one frame
};
using ClientMessage = std::variant<CommandRequest, LatencyReport>;

// Parses one message; the error names what is wrong in one line.
Expected<ClientMessage, std::string> parse_client_message(std::string_view text);

// The command published on rehab/command, issuer "display".
msg::ExerciseCommand make_command(msg::CommandKind kind, const std::string& device_id, std::uint64_t sequence,
                                  const std::string& session_id, std::int64_t utc_ns, std::int64_t mono_ns);

// {"t":"ack","id":7,"ok":true,"action":"pause","command":"pause","sequence":12}
// or {"t":"ack","id":7,"ok":false,"error":"..."}.
std::string ack_json(std::int64_t id, std::optional<Action> action, std::uint64_t sequence, bool ok,
                     std::string_view error = {});

}  // namespace rehab::display
