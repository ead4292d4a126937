// The WebSocket server over real loopback sockets (no DDS).
#include "device/websocket/ws_server.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <stdexcept>
#include <thread>
#include <vector>

#include "tests/device/websocket/ws_test_client.hpp"

namespace rehab::display {
namespace {

using namespace std::chrono_literals;
using test::WsTestClient;

struct Fixture {
  std::atomic<int> opened{0};
  std::atomic<int> closed{0};
  std::mutex m;
  std::vector<std::string> texts;
  std::unique_ptr<WsServer> server;

  explicit Fixture(WsServer::Options o = {}) {
    WsServer::Handlers h;
    h.on_open = [this](WsServer::ClientId id) {
      ++opened;
      server->send(id, "hello " + std::to_string(id));
    };
    h.on_text = [this](WsServer::ClientId, std::string_view t) {
      std::lock_guard<std::mutex> lock(m);
      texts.emplace_back(t);
    };
    h.on_close = [this](WsServer::ClientId) { ++closed; };
    o.bind_address = "127.0.0.1";
    o.port = 0;
    auto s = WsServer::start(o, h);
    EXPECT_TRUE(s) << (s ? "" : s.error().message);
    server = std::move(*s);
  }
};

TEST(WsServer, HandshakeHelloAndTextBothWays) {
  Fixture f;
  WsTestClient c;
  const auto head = c.open(f.server->port());
  ASSERT_NE(head.find("101 Switching Protocols"), std::string::npos) << head;
  auto hello = c.next(2s);
  ASSERT_TRUE(hello);
  EXPECT_EQ(hello->payload, "hello 1");
  c.send_text("{\"t\":\"command\",\"action\":\"stop\"}");
  for (int i = 0; i < 100; ++i) {
    {
      std::lock_guard<std::mutex> lock(f.m);
      if (!f.texts.empty()) break;
    }
    std::this_thread::sleep_for(10ms);
  }
  std::lock_guard<std::mutex> lock(f.m);
  ASSERT_EQ(f.texts.size(), 1u);
  EXPECT_EQ(f.texts[0], "{\"t\":\"command\",\"action\":\"stop\"}");
  EXPECT_EQ(f.server->clients(), 1u);
}

TEST(WsServer, AnswersPingsAndCloses) {
  Fixture f;
  WsTestClient c;
  c.open(f.server->port());
  ASSERT_TRUE(c.next(2s));  // hello
  c.send_raw(ws::encode_frame(ws::Opcode::kPing, "abc", 1U));
  auto pong = c.next(2s);
  ASSERT_TRUE(pong);
  EXPECT_EQ(pong->opcode, ws::Opcode::kPong);
  EXPECT_EQ(pong->payload, "abc");
  c.send_raw(ws::encode_close(ws::CloseCode::kNormal, "done", 2U));
  auto close = c.next(2s);
  ASSERT_TRUE(close);
  EXPECT_EQ(close->opcode, ws::Opcode::kClose);
  EXPECT_EQ(close->close_code, 1000);
  for (int i = 0; i < 100 && f.closed.load() == 0; ++i) std::this_thread::sleep_for(10ms);
  EXPECT_EQ(f.closed.load(), 1);
}

TEST(WsServer, AHandlerThatThrowsClosesItsClientAndTheServerGoesOn) {
  WsServer::Handlers h;
  std::unique_ptr<WsServer> server;
  h.on_open = [&](WsServer::ClientId id) { server->send(id, "hello"); };
  h.on_text = [](WsServer::ClientId, std::string_view t) {
    if (t == "boom") throw std::runtime_error("handler failure injected by the test");
  };
  WsServer::Options o;
  o.port = 0;
  auto s = WsServer::start(o, h);
  ASSERT_TRUE(s) << s.error().message;
  server = std::move(*s);
  WsTestClient c;
  c.open(server->port());
  ASSERT_TRUE(c.next(2s));  // hello
  c.send_text("boom");
  auto close = c.next(2s);
  ASSERT_TRUE(close);
  EXPECT_EQ(close->opcode, ws::Opcode::kClose);
  EXPECT_EQ(close->close_code, 1011);
  EXPECT_EQ(server->stats().handler_errors, 1u);
  WsTestClient again;  // the server still serves
  EXPECT_NE(again.open(server->port()).find("101"), std::string::npos);
  auto hello = again.next(2s);
  ASSERT_TRUE(hello);
  EXPECT_EQ(hello->payload, "hello");
}

TEST(WsServer, IdleConnectionsCannotKeepANewClientOut) {
  WsServer::Options o;
  o.max_handshakes = 8;
  o.max_clients = 64;
  Fixture f(o);
  std::vector<std::unique_ptr<WsTestClient>> idle;
  std::vector<int> fds;
  for (int i = 0; i < 20; ++i) {
    // TCP only: no handshake ever comes.
    const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(static_cast<std::uint16_t>(f.server->port()));
    ::inet_pton(AF_INET, "127.0.0.1", &a.sin_addr);
    ASSERT_EQ(::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a), 0);
    fds.push_back(fd);
  }
  std::this_thread::sleep_for(200ms);
  WsTestClient c;
  EXPECT_NE(c.open(f.server->port()).find("101"), std::string::npos);
  EXPECT_TRUE(c.next(2s));  // hello
  EXPECT_GE(f.server->stats().refused, 12u);  // the oldest idle ones, closed to stay within 8
  for (const int fd : fds) ::close(fd);
}

TEST(WsServer, UnmaskedClientFrameIsAProtocolError) {
  Fixture f;
  WsTestClient c;
  c.open(f.server->port());
  ASSERT_TRUE(c.next(2s));
  c.send_raw(ws::encode_frame(ws::Opcode::kText, "not masked"));
  auto close = c.next(2s);
  ASSERT_TRUE(close);
  EXPECT_EQ(close->opcode, ws::Opcode::kClose);
  EXPECT_EQ(close->close_code, 1002);
  EXPECT_EQ(f.server->stats().protocol_errors, 1u);
}

TEST(WsServer, RefusesWrongPathAndWhatAdmitRejects) {
  WsServer::Options o;
  o.admit = [](const std::string&, const std::string& origin, int) -> std::string {
    return origin == "http://evil.example" ? "Origin not allowed" : "";
  };
  Fixture f(o);
  {
    WsTestClient c;
    EXPECT_NE(c.open(f.server->port(), "/other").find("404"), std::string::npos);
  }
  {
    WsTestClient c;
    const auto head = c.open(f.server->port(), "/ws", "", "http://evil.example");
    EXPECT_NE(head.find("403"), std::string::npos) << head;
  }
  {
    WsTestClient c;
    EXPECT_NE(c.open(f.server->port(), "/ws", "", "http://127.0.0.1:8710").find("101"), std::string::npos);
  }
  EXPECT_EQ(f.server->stats().refused, 2u);
}

TEST(WsServer, ASlowClientGetsTheLatestFrameNotABacklog) {
  Fixture f;
  WsTestClient c;
  c.open(f.server->port());
  ASSERT_TRUE(c.next(2s));
  // The client reads nothing while 2000 frames of 16 KiB are published:
  // the socket buffers fill and the latest-frame slot keeps being replaced.
  const std::string pad(16384, 'x');
  for (int i = 0; i < 2000; ++i) f.server->publish_latest("frame " + std::to_string(i) + " " + pad);
  std::this_thread::sleep_for(200ms);
  int received = 0;
  std::string last;
  while (auto m = c.next(500ms)) {
    if (m->opcode != ws::Opcode::kText) continue;
    ++received;
    last = m->payload.substr(0, m->payload.find(' ', 6));
  }
  EXPECT_EQ(last, "frame 1999") << "the last frame published must arrive";
  EXPECT_LT(received, 2000) << "stale frames must have been replaced";
  EXPECT_GT(f.server->stats().frames_replaced, 0u);
  EXPECT_EQ(f.server->stats().frames_sent, static_cast<std::uint64_t>(received));
}

TEST(WsServer, ReliableMessagesAreNeverDroppedAndKeepTheirOrder) {
  Fixture f;
  WsTestClient c;
  c.open(f.server->port());
  ASSERT_TRUE(c.next(2s));
  for (int i = 0; i < 500; ++i) f.server->broadcast("event " + std::to_string(i));
  for (int i = 0; i < 500; ++i) {
    auto m = c.next(2s);
    ASSERT_TRUE(m) << i;
    EXPECT_EQ(m->payload, "event " + std::to_string(i));
  }
}

}  // namespace
}  // namespace rehab::display
