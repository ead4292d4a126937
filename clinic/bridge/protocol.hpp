#pragma once
// The Foxglove WebSocket protocol (subprotocol "foxglove.websocket.v1") as
// rehab-bridge speaks it: the server's JSON messages, binary message data,
// and the client requests it accepts. No I/O here (bridge.hpp does it).
//
// Read-only: the server announces no capability (no clientPublish,
// parameters, services or time), so the only client requests are
// subscribe and unsubscribe; anything else is refused with a status message
// naming it, and the connection stays open.
//
// Thread safety: pure functions. Not real-time code (allocates).
#include <cstdint>
#include <map>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include "device/core/result.hpp"

namespace rehab::bridge::foxglove {

inline constexpr std::string_view kSubprotocol = "foxglove.websocket.v1";

// Opcode of binary server messages.
inline constexpr std::uint8_t kMessageData = 0x01;

struct Channel {
  std::uint32_t id = 0;
  std::string topic;
  std::string encoding;         // "cdr"
  std::string schema_name;      // "rehab::msg::DeviceState"
  std::string schema;           // text (omgidl)
  std::string schema_encoding;  // "omgidl"
};

// {"op":"serverInfo","name":...,"capabilities":[],"metadata":{...},"sessionId":...}
std::string server_info(std::string_view name, std::string_view session_id,
                        const std::map<std::string, std::string>& metadata);
// {"op":"advertise","channels":[...]}
std::string advertise(const std::vector<Channel>& channels);
// {"op":"unadvertise","channelIds":[...]}
std::string unadvertise(const std::vector<std::uint32_t>& channel_ids);
enum class StatusLevel { kInfo = 0, kWarning = 1, kError = 2 };
// {"op":"status","level":0|1|2,"message":...}
std::string status(StatusLevel level, std::string_view message);

// Binary message data: opcode 0x01, subscription id (u32 LE), timestamp
// (u64 LE, nanoseconds since the epoch), then the payload.
std::string message_data(std::uint32_t subscription_id, std::uint64_t timestamp_ns, std::string_view payload);

struct Subscription {
  std::uint32_t id = 0;          // chosen by the client
  std::uint32_t channel_id = 0;  // an advertised channel
};
struct Subscribe {
  std::vector<Subscription> subscriptions;
};
struct Unsubscribe {
  std::vector<std::uint32_t> subscription_ids;
};
using ClientRequest = std::variant<Subscribe, Unsubscribe>;

// Parses one text message of a client. Errors name what is wrong (not JSON,
// no "op", an unknown or unsupported op, a missing or mistyped field, an id
// outside 0..2^32-1); at most 1024 entries per request.
Result<ClientRequest> parse_client_message(std::string_view text);

}  // namespace rehab::bridge::foxglove
