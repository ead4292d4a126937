#pragma once
// Fuzz entry point of the WebSocket protocol code (built with REHAB_FUZZ as
// fuzz_websocket, replayed by test_websocket_corpus in every build).
//
// Input: byte 0 chooses the parser options (bit 0: a server parser, which
// requires masked frames; bit 1: a 64 KiB message limit instead of 1 KiB)
// and the feed size (bits 4-7: 1..16 bytes at a time); the rest is the byte
// stream a peer sends. The same bytes are also parsed as an upgrade request.
//
// Invariants: nothing throws; a message is never larger than the limit, a
// control payload never over 125 bytes, text and close reasons are UTF-8; a
// failed parser stays failed with the same error; every message re-encoded
// (masked as a client would) parses back to the same message; an accepted
// upgrade request has a key of 24 characters and gets an answer.
#include <cstddef>
#include <cstdint>
#include <exception>
#include <string>
#include <string_view>

#include "device/websocket/websocket.hpp"
#include "tests/support/fuzz_check.hpp"

namespace rehab::display::ws::fuzz {

inline void check_message(const Message& m, std::size_t max) {
  const bool control = m.opcode == Opcode::kClose || m.opcode == Opcode::kPing || m.opcode == Opcode::kPong;
  REHAB_FUZZ_CHECK(m.payload.size() <= max, "a message larger than the limit");
  REHAB_FUZZ_CHECK(!control || m.payload.size() <= 125, "a control payload over 125 bytes");
  REHAB_FUZZ_CHECK(m.opcode != Opcode::kText || valid_utf8(m.payload), "a text message that is not UTF-8");
  REHAB_FUZZ_CHECK(m.opcode != Opcode::kClose || valid_utf8(m.payload), "a close reason that is not UTF-8");
  // Re-encoded as a client frame, it parses back the same. Not checked for a
  // close frame that carried the code 1005 itself: RFC 6455 reserves 1005 for
  // "no code sent", and the parser takes it as sent (a peer's protocol error
  // it could refuse), so it cannot be told apart from a close without a code.
  if (m.opcode == Opcode::kClose && m.close_code == 1005 && !m.payload.empty()) return;
  std::string frame;
  if (m.opcode == Opcode::kClose) {
    if (m.close_code == 1005) {
      frame = encode_frame(Opcode::kClose, "", 0x01020304u);
    } else {
      std::string p{static_cast<char>(m.close_code >> 8), static_cast<char>(m.close_code & 0xFF)};
      frame = encode_frame(Opcode::kClose, p + m.payload, 0x01020304u);
    }
  } else {
    frame = encode_frame(m.opcode, m.payload, 0xA1B2C3D4u);
  }
  FrameParser again(FrameParser::Options{true, max});
  again.feed(frame);
  auto back = again.next();
  REHAB_FUZZ_CHECK(back.has_value() && back->has_value(), "a re-encoded message does not parse");
  REHAB_FUZZ_CHECK((*back)->opcode == m.opcode && (*back)->payload == m.payload && (*back)->close_code == m.close_code,
                   "a re-encoded message parses differently");
  REHAB_FUZZ_CHECK(again.buffered() == 0, "bytes left after a re-encoded message");
}

inline void fuzz_websocket(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return;
  try {
    const std::uint8_t opt = data[0];
    FrameParser::Options o;
    o.require_mask = (opt & 1) != 0;
    o.max_message_bytes = (opt & 2) != 0 ? std::size_t{1} << 16 : 1024;
    const std::size_t step = 1 + (opt >> 4);
    const std::string_view stream(reinterpret_cast<const char*>(data) + 1, size - 1);
    FrameParser p(o);
    std::optional<ProtocolError> failed;
    std::size_t fed = 0;
    while (fed < stream.size() && !failed) {
      const std::size_t n = std::min(step, stream.size() - fed);
      p.feed(stream.substr(fed, n));
      fed += n;
      for (;;) {
        auto r = p.next();
        if (!r) {
          failed = r.error();
          break;
        }
        if (!r->has_value()) break;
        check_message(**r, o.max_message_bytes);
      }
      REHAB_FUZZ_CHECK(p.buffered() <= fed, "more bytes buffered than fed");
    }
    if (failed) {
      auto again = p.next();
      REHAB_FUZZ_CHECK(!again && again.error().code == failed->code && again.error().reason == failed->reason,
                       "a failed parser did not stay failed");
      REHAB_FUZZ_CHECK(valid_utf8(failed->reason), "a protocol error reason that is not UTF-8");
    }
    // The same bytes as an upgrade request head.
    const auto end = find_head_end(stream);
    auto req = parse_upgrade_request(end == std::string_view::npos ? stream : stream.substr(0, end));
    if (req) {
      REHAB_FUZZ_CHECK(req->key.size() == 24, "an accepted key that is not 24 characters");
      REHAB_FUZZ_CHECK(handshake_response(*req).find(accept_key(req->key)) != std::string::npos, "no accept key");
    } else {
      const std::string refusal = handshake_refusal(req.error());
      REHAB_FUZZ_CHECK(refusal.rfind("HTTP/1.1 " + std::to_string(req.error().status), 0) == 0, "a bad refusal");
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "exception: %s\n", e.what());
    REHAB_FUZZ_CHECK(false, "the WebSocket code threw");
  }
}

}  // namespace rehab::display::ws::fuzz
