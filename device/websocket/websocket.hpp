#pragma once
// RFC 6455 WebSocket protocol pieces for the patient display: the opening
// handshake (request validation, Sec-WebSocket-Accept), frame encoding and
// an incremental frame parser. No I/O here: ws_server.hpp does the sockets.
//
// Scope (what the display and the Foxglove bridge need, nothing more):
// version 13, no extensions, at most one subprotocol chosen by the server
// (Sec-WebSocket-Protocol); text and binary messages, fragmented messages are
// reassembled; ping / pong / close. Client frames must be masked (RFC 6455
// 5.1), server frames are never masked. Text messages must be valid UTF-8.
//
// Thread safety: the functions are pure; a FrameParser belongs to one
// connection and one thread. Not real-time code (allocates).
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "device/core/result.hpp"

namespace rehab::display::ws {

enum class Opcode : std::uint8_t {
  kContinuation = 0x0,
  kText = 0x1,
  kBinary = 0x2,
  kClose = 0x8,
  kPing = 0x9,
  kPong = 0xA,
};

// Close status codes used here (RFC 6455 7.4.1).
enum class CloseCode : std::uint16_t {
  kNormal = 1000,
  kGoingAway = 1001,
  kProtocolError = 1002,
  kUnsupportedData = 1003,
  kInvalidPayload = 1007,  // e.g. text that is not UTF-8
  kPolicyViolation = 1008,
  kMessageTooBig = 1009,
  kInternalError = 1011,
};

// Sec-WebSocket-Accept for a client's Sec-WebSocket-Key:
// base64(SHA-1(key + "258EAFA5-E914-47DA-95CA-C5AB0DC85B11")).
std::string accept_key(std::string_view client_key);

// A parsed HTTP/1.1 upgrade request.
struct UpgradeRequest {
  std::string path;    // request target, e.g. "/ws"
  std::string host;    // Host header
  std::string origin;  // Origin header; empty when absent (non-browser client)
  std::string key;     // Sec-WebSocket-Key
  std::vector<std::string> protocols;  // Sec-WebSocket-Protocol tokens offered, in order
};

// What the server answers to a request it refuses.
struct HandshakeError {
  int status = 400;     // 400, 403, 404, 405, 426
  std::string reason;   // one line, for the response body and the log
};

// Parses and validates the request head (everything up to and including the
// blank line). Checks: GET, HTTP/1.1, Upgrade: websocket, Connection has the
// token "upgrade", Sec-WebSocket-Version: 13, a key that is base64 of 16 bytes.
Expected<UpgradeRequest, HandshakeError> parse_upgrade_request(std::string_view head);

// "HTTP/1.1 101 Switching Protocols" with the accept key and, when
// `protocol` is not empty, the selected subprotocol (one the client offered).
std::string handshake_response(const UpgradeRequest& req, std::string_view protocol = {});
// An HTTP error response that closes the connection.
std::string handshake_refusal(const HandshakeError& e);

// Position of the end of the request head ("\r\n\r\n") in buf, or npos.
std::size_t find_head_end(std::string_view buf);

// One unmasked server frame with FIN set (or a masked client frame when mask
// is given: for tests and tools that act as a client).
std::string encode_frame(Opcode op, std::string_view payload,
                         std::optional<std::uint32_t> mask = std::nullopt);
// A close frame: 2-byte code + reason (reason truncated to fit 125 bytes).
std::string encode_close(CloseCode code, std::string_view reason = {},
                         std::optional<std::uint32_t> mask = std::nullopt);

// RFC 6455 8.1: text payloads and close reasons are UTF-8 (utf8::valid).
bool valid_utf8(std::string_view s);

// A complete message (reassembled data message or a control frame).
struct Message {
  Opcode opcode = Opcode::kText;  // kText, kBinary, kClose, kPing or kPong
  std::string payload;            // unmasked; for kClose: the reason only
  std::uint16_t close_code = 0;   // kClose: received code, 1005 when none was sent
};

struct ProtocolError {
  CloseCode code = CloseCode::kProtocolError;
  std::string reason;
};

// Incremental parser of the frames one peer sends.
class FrameParser {
 public:
  struct Options {
    bool require_mask = true;            // server side: clients must mask
    std::size_t max_message_bytes = 1 << 16;
  };
  FrameParser() = default;
  explicit FrameParser(Options opt) : opt_(opt) {}

  // Appends received bytes.
  void feed(std::string_view bytes) { buf_.append(bytes); }
  // The next complete message, nullopt when more bytes are needed, or the
  // protocol error that must close the connection (after which the parser
  // stays failed).
  Expected<std::optional<Message>, ProtocolError> next();
  std::size_t buffered() const { return buf_.size() - pos_; }

 private:
  Options opt_{};
  std::string buf_;
  std::size_t pos_ = 0;
  bool in_message_ = false;  // inside a fragmented data message
  Opcode message_op_ = Opcode::kText;
  std::string message_;
  std::optional<ProtocolError> failed_;
};

}  // namespace rehab::display::ws
