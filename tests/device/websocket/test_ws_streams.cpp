// The WebSocket server's subprotocol and bounded stream queues (what
// rehab-bridge builds on): a client that never reads beside one that
// receives everything, and removal of a stream's queued messages.
#include <gtest/gtest.h>

#include <atomic>
#include <cstdio>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "device/websocket/ws_server.hpp"
#include "tests/device/websocket/ws_test_client.hpp"

namespace rehab::display {
namespace {

using namespace std::chrono_literals;

TEST(WsServerStreams, SubprotocolIsRequiredAndSelected) {
  WsServer::Options o;
  o.path = "/";
  o.subprotocol = "foxglove.websocket.v1";
  auto s = WsServer::start(o, {});
  ASSERT_TRUE(s) << s.error().message;
  test::WsTestClient none, other, good;
  EXPECT_NE(none.open((*s)->port(), "/").find("400"), std::string::npos);
  EXPECT_NE(other.open((*s)->port(), "/", "", "", "chat.v2").find("400"), std::string::npos);
  const auto head = good.open((*s)->port(), "/", "", "", "chat.v2, foxglove.websocket.v1");
  EXPECT_NE(head.find("101"), std::string::npos) << head;
  EXPECT_NE(head.find("Sec-WebSocket-Protocol: foxglove.websocket.v1\r\n"), std::string::npos) << head;
}

TEST(WsServerStreams, SlowClientDropsOldestAndOthersGetEverything) {
  WsServer::Options o;
  o.path = "/";
  o.max_stream_messages = 256;
  o.socket_send_buffer_bytes = 16384;
  o.ping_interval = 60s;
  std::vector<std::uint64_t> opened;
  std::mutex mu;
  WsServer::Handlers h;
  h.on_open = [&](std::uint64_t id) {
    std::lock_guard<std::mutex> l(mu);
    opened.push_back(id);
  };
  auto s = WsServer::start(o, h);
  ASSERT_TRUE(s) << s.error().message;
  test::WsTestClient slow, fast;
  ASSERT_NE(slow.open((*s)->port(), "/", "", "", "", 2048).find("101"), std::string::npos);
  ASSERT_NE(fast.open((*s)->port(), "/").find("101"), std::string::npos);
  for (int i = 0; i < 200; ++i) {
    {
      std::lock_guard<std::mutex> l(mu);
      if (opened.size() == 2) break;
    }
    std::this_thread::sleep_for(10ms);
  }
  std::uint64_t slow_id = 0, fast_id = 0;
  {
    std::lock_guard<std::mutex> l(mu);
    ASSERT_EQ(opened.size(), 2u);
    slow_id = opened[0];
    fast_id = opened[1];
  }
  // The fast client reads while 3000 messages of 1 kB each go to both.
  std::atomic<int> received{0};
  std::atomic<bool> in_order{true};
  std::thread reader([&] {
    int expect = 0;
    while (expect < 3000) {
      auto m = fast.next(5s);
      if (!m) break;
      if (m->opcode != ws::Opcode::kBinary) continue;
      if (std::stoi(m->payload.substr(0, 8)) != expect) in_order = false;
      ++expect;
      ++received;
    }
  });
  for (int i = 0; i < 3000; ++i) {
    char num[16];
    std::snprintf(num, sizeof num, "%08d", i);
    std::string payload = std::string(num) + std::string(1016, 'x');
    (*s)->stream(slow_id, 1, payload);
    (*s)->stream(fast_id, 1, payload);
    if (i % 10 == 9) std::this_thread::sleep_for(10ms);  // 1 MB/s: the fast reader keeps up on a busy machine
  }
  reader.join();
  EXPECT_EQ(received.load(), 3000);  // everything, in order, while the other one is stuck
  EXPECT_TRUE(in_order.load());
  const auto slow_stats = (*s)->client_stats(slow_id);
  const auto fast_stats = (*s)->client_stats(fast_id);
  EXPECT_EQ(fast_stats.stream_dropped, 0u);
  EXPECT_EQ(fast_stats.stream_sent, 3000u);
  EXPECT_GT(slow_stats.stream_dropped, 2000u);  // bounded: 256 queued plus what the kernel holds
  EXPECT_LE(slow_stats.stream_sent + slow_stats.stream_dropped, 3000u);
  // What is neither sent nor dropped is still queued (at most 256) or being written (1).
  EXPECT_GE(slow_stats.stream_sent + slow_stats.stream_dropped + 257, 3000u);
}

TEST(WsServerStreams, DropStreamRemovesQueuedMessagesOfThatTagOnly) {
  WsServer::Options o;
  o.path = "/";
  o.socket_send_buffer_bytes = 4096;
  o.ping_interval = 60s;
  std::atomic<std::uint64_t> id{0};
  WsServer::Handlers h;
  h.on_open = [&](std::uint64_t c) { id = c; };
  auto s = WsServer::start(o, h);
  ASSERT_TRUE(s);
  test::WsTestClient c;
  ASSERT_NE(c.open((*s)->port(), "/", "", "", "", 2048).find("101"), std::string::npos);
  for (int i = 0; i < 100 && id == 0; ++i) std::this_thread::sleep_for(10ms);
  // Not reading yet: most of these wait in the queue.
  for (int i = 0; i < 200; ++i) (*s)->stream(id, static_cast<std::uint64_t>(1 + i % 2), std::string(i % 2 ? "B" : "A") + std::string(1000, '.'));
  (*s)->drop_stream(id, 2);
  int a = 0, b = 0;
  while (auto m = c.next(500ms)) {
    if (m->opcode != ws::Opcode::kBinary) continue;
    (m->payload[0] == 'A' ? a : b)++;
  }
  EXPECT_EQ(a, 100);      // tag 1 untouched
  EXPECT_LT(b, 100);      // tag 2: only what had left the queue before the drop
}

}  // namespace
}  // namespace rehab::display
