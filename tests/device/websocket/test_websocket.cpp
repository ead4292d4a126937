// RFC 6455 pieces: handshake, framing, parser (no sockets).
#include "device/websocket/websocket.hpp"

#include <gtest/gtest.h>

#include <string>

namespace rehab::display::ws {
namespace {

std::string request(const std::string& extra_headers, const std::string& line = "GET /ws HTTP/1.1") {
  return line + "\r\nHost: 127.0.0.1:8711\r\n" + extra_headers + "\r\n";
}
const std::string kGood =
    "Upgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
    "Sec-WebSocket-Version: 13\r\nOrigin: http://127.0.0.1:8710\r\n";

TEST(WebSocketHandshake, AcceptKeyOfRfc6455Example) {
  // RFC 6455 section 1.3.
  EXPECT_EQ(accept_key("dGhlIHNhbXBsZSBub25jZQ=="), "s3pPLMBiTxaQ9kYGzzhZRbK+xOo=");
}

TEST(WebSocketHandshake, ParsesAValidRequest) {
  auto r = parse_upgrade_request(request(kGood, "GET /ws?x=1 HTTP/1.1"));
  ASSERT_TRUE(r) << r.error().reason;
  EXPECT_EQ(r->path, "/ws");
  EXPECT_EQ(r->host, "127.0.0.1:8711");
  EXPECT_EQ(r->origin, "http://127.0.0.1:8710");
  const auto resp = handshake_response(*r);
  EXPECT_NE(resp.find("HTTP/1.1 101 Switching Protocols\r\n"), std::string::npos);
  EXPECT_NE(resp.find("Sec-WebSocket-Accept: s3pPLMBiTxaQ9kYGzzhZRbK+xOo=\r\n"), std::string::npos);
  EXPECT_EQ(resp.substr(resp.size() - 4), "\r\n\r\n");
}

TEST(WebSocketHandshake, HeaderNamesAndTokensAreCaseInsensitive) {
  auto r = parse_upgrade_request(request(
      "upgrade: WebSocket\r\nconnection: keep-alive, UPGRADE\r\nsec-websocket-key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
      "SEC-WEBSOCKET-VERSION: 13\r\n"));
  ASSERT_TRUE(r) << r.error().reason;
  EXPECT_TRUE(r->origin.empty());
}

TEST(WebSocketHandshake, RefusesBadRequestsWithTheRightStatus) {
  EXPECT_EQ(parse_upgrade_request(request(kGood, "POST /ws HTTP/1.1")).error().status, 405);
  EXPECT_EQ(parse_upgrade_request(request(kGood, "GET /ws HTTP/1.0")).error().status, 400);
  EXPECT_EQ(parse_upgrade_request(request("Connection: Upgrade\r\nSec-WebSocket-Version: 13\r\n")).error().status, 426);
  auto v = parse_upgrade_request(request(
      "Upgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
      "Sec-WebSocket-Version: 8\r\n"));
  EXPECT_EQ(v.error().status, 426);
  EXPECT_NE(handshake_refusal(v.error()).find("Sec-WebSocket-Version: 13"), std::string::npos);
  auto k = parse_upgrade_request(
      request("Upgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Key: short\r\nSec-WebSocket-Version: 13\r\n"));
  EXPECT_EQ(k.error().status, 400);
  EXPECT_NE(k.error().reason.find("Sec-WebSocket-Key"), std::string::npos);
  auto c = parse_upgrade_request(request(
      "Upgrade: websocket\r\nConnection: keep-alive\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
      "Sec-WebSocket-Version: 13\r\n"));
  EXPECT_EQ(c.error().status, 400);
}

TEST(WebSocketHandshake, FindsTheEndOfTheHead) {
  EXPECT_EQ(find_head_end("GET / HTTP/1.1\r\nHost: x\r\n"), std::string::npos);
  EXPECT_EQ(find_head_end("GET / HTTP/1.1\r\n\r\nabc"), 18u);
}

TEST(WebSocketFrames, HeaderLengthsFollowThePayloadSize) {
  EXPECT_EQ(encode_frame(Opcode::kText, std::string(0, 'a')).size(), 2u);
  EXPECT_EQ(encode_frame(Opcode::kText, std::string(125, 'a')).size(), 2u + 125);
  EXPECT_EQ(encode_frame(Opcode::kText, std::string(126, 'a')).size(), 4u + 126);
  EXPECT_EQ(encode_frame(Opcode::kText, std::string(65535, 'a')).size(), 4u + 65535);
  EXPECT_EQ(encode_frame(Opcode::kText, std::string(65536, 'a')).size(), 10u + 65536);
  const auto f = encode_frame(Opcode::kText, "hi");
  EXPECT_EQ(static_cast<unsigned char>(f[0]), 0x81u);  // FIN + text
  EXPECT_EQ(static_cast<unsigned char>(f[1]), 0x02u);  // unmasked, length 2
  EXPECT_EQ(f.substr(2), "hi");
}

TEST(WebSocketFrames, MaskedFramesRoundTripThroughTheParser) {
  for (std::size_t n : {0u, 1u, 125u, 126u, 1000u, 65535u, 65536u}) {
    std::string payload(n, '\0');
    for (std::size_t i = 0; i < n; ++i) payload[i] = static_cast<char>('a' + i % 26);
    FrameParser p({true, 1U << 20});
    p.feed(encode_frame(Opcode::kText, payload, 0xA1B2C3D4U));
    auto m = p.next();
    ASSERT_TRUE(m && m->has_value()) << n;
    EXPECT_EQ((*m)->opcode, Opcode::kText);
    EXPECT_EQ((*m)->payload, payload) << n;
    EXPECT_EQ(p.buffered(), 0u);
  }
}

TEST(WebSocketFrames, ParserWorksOneByteAtATime) {
  const std::string bytes = encode_frame(Opcode::kText, "{\"t\":\"command\"}", 7U) + encode_frame(Opcode::kPing, "x", 9U);
  FrameParser p;
  std::vector<Message> got;
  for (char c : bytes) {
    p.feed(std::string_view(&c, 1));
    auto m = p.next();
    ASSERT_TRUE(m);
    if (m->has_value()) got.push_back(**m);
  }
  ASSERT_EQ(got.size(), 2u);
  EXPECT_EQ(got[0].payload, "{\"t\":\"command\"}");
  EXPECT_EQ(got[1].opcode, Opcode::kPing);
  EXPECT_EQ(got[1].payload, "x");
}

std::string frame_raw(bool fin, unsigned op, std::string_view payload, std::uint32_t mask = 0x01020304U) {
  std::string f = encode_frame(static_cast<Opcode>(op), payload, mask);
  if (!fin) f[0] = static_cast<char>(static_cast<unsigned char>(f[0]) & 0x7FU);
  return f;
}

TEST(WebSocketFrames, FragmentsAreReassembledAroundControlFrames) {
  FrameParser p;
  p.feed(frame_raw(false, 0x1, "hel"));
  p.feed(frame_raw(true, 0x9, "ping"));   // a control frame between fragments
  p.feed(frame_raw(false, 0x0, "lo "));
  p.feed(frame_raw(true, 0x0, "world"));
  auto a = p.next();
  ASSERT_TRUE(a && a->has_value());
  EXPECT_EQ((*a)->opcode, Opcode::kPing);
  auto b = p.next();
  ASSERT_TRUE(b && b->has_value());
  EXPECT_EQ((*b)->opcode, Opcode::kText);
  EXPECT_EQ((*b)->payload, "hello world");
}

TEST(WebSocketFrames, ProtocolViolationsCloseWithTheirCodes) {
  {
    FrameParser p;  // servers require masked client frames
    p.feed(encode_frame(Opcode::kText, "x"));
    auto m = p.next();
    ASSERT_FALSE(m);
    EXPECT_EQ(m.error().code, CloseCode::kProtocolError);
    EXPECT_FALSE(p.next());  // stays failed
  }
  {
    FrameParser p;
    auto f = frame_raw(true, 0x1, "x");
    f[0] = static_cast<char>(static_cast<unsigned char>(f[0]) | 0x40U);  // RSV1
    p.feed(f);
    EXPECT_EQ(p.next().error().code, CloseCode::kProtocolError);
  }
  {
    FrameParser p;
    p.feed(frame_raw(true, 0x3, "x"));  // reserved opcode
    EXPECT_EQ(p.next().error().code, CloseCode::kProtocolError);
  }
  {
    FrameParser p;
    p.feed(frame_raw(false, 0x9, "x"));  // fragmented control frame
    EXPECT_EQ(p.next().error().code, CloseCode::kProtocolError);
  }
  {
    FrameParser p;
    p.feed(frame_raw(true, 0x0, "x"));  // continuation without a message
    EXPECT_EQ(p.next().error().code, CloseCode::kProtocolError);
  }
  {
    FrameParser p({true, 100});
    p.feed(frame_raw(true, 0x1, std::string(101, 'a')));
    EXPECT_EQ(p.next().error().code, CloseCode::kMessageTooBig);
  }
  {
    FrameParser p({true, 100});  // the limit holds over fragments too
    p.feed(frame_raw(false, 0x1, std::string(60, 'a')));
    p.feed(frame_raw(true, 0x0, std::string(60, 'a')));
    EXPECT_EQ(p.next().error().code, CloseCode::kMessageTooBig);
  }
  {
    FrameParser p;
    p.feed(frame_raw(true, 0x1, "\xC3\x28"));  // invalid UTF-8
    EXPECT_EQ(p.next().error().code, CloseCode::kInvalidPayload);
  }
}

TEST(WebSocketFrames, CloseFramesCarryCodeAndReason) {
  FrameParser p;
  p.feed(encode_close(CloseCode::kGoingAway, "bye", 5U));
  auto m = p.next();
  ASSERT_TRUE(m && m->has_value());
  EXPECT_EQ((*m)->opcode, Opcode::kClose);
  EXPECT_EQ((*m)->close_code, 1001);
  EXPECT_EQ((*m)->payload, "bye");
  FrameParser q;
  q.feed(frame_raw(true, 0x8, ""));
  auto e = q.next();
  ASSERT_TRUE(e && e->has_value());
  EXPECT_EQ((*e)->close_code, 1005);
  // Reasons are cut to fit the 125-byte control payload, on a character boundary.
  std::string long_reason;
  for (int i = 0; i < 100; ++i) long_reason += "\xC3\xA9";  // e-acute, 2 bytes
  const auto f = encode_close(CloseCode::kNormal, long_reason);
  EXPECT_LE(f.size() - 2, 125u);
  FrameParser r({false, 1 << 16});
  r.feed(f);
  auto c = r.next();
  ASSERT_TRUE(c && c->has_value()) << "the cut reason must stay valid UTF-8";
}

TEST(WebSocketUtf8, AcceptsValidAndRejectsInvalidSequences) {
  EXPECT_TRUE(valid_utf8(""));
  EXPECT_TRUE(valid_utf8("plain ascii"));
  EXPECT_TRUE(valid_utf8("\xC3\xA9\xE2\x82\xAC\xF0\x9F\x98\x80"));  // é € 😀
  EXPECT_FALSE(valid_utf8("\xC0\xAF"));                              // overlong
  EXPECT_FALSE(valid_utf8("\xED\xA0\x80"));                          // surrogate
  EXPECT_FALSE(valid_utf8("\xF4\x90\x80\x80"));                      // beyond U+10FFFF
  EXPECT_FALSE(valid_utf8("\xE2\x82"));                              // truncated
  EXPECT_FALSE(valid_utf8("\x80"));                                  // lone continuation
}

}  // namespace
}  // namespace rehab::display::ws
