// rehab-bridge without DDS: the Foxglove protocol pieces, the WebSocket
// server's subprotocol and bounded streams, the command line's refusals.
#include <gtest/gtest.h>

#include <sys/wait.h>

#include <atomic>
#include <cstdio>
#include <mutex>
#include <vector>
#include <string>
#include <thread>

#include <nlohmann/json.hpp>

#include "services/bridge/protocol.hpp"
#include "services/display/ws_server.hpp"
#include "tests/services/bridge/fox_test_client.hpp"

namespace rehab::bridge {
namespace {

using namespace std::chrono_literals;
using nlohmann::json;
namespace fg = foxglove;

TEST(FoxgloveProtocol, MessageDataIsOpcodeSubscriptionTimestampPayload) {
  const auto m = fg::message_data(0x04030201u, 0x0807060504030201ull, "xyz");
  ASSERT_EQ(m.size(), 1u + 4 + 8 + 3);
  EXPECT_EQ(m[0], '\x01');
  EXPECT_EQ(m.substr(1, 4), std::string("\x01\x02\x03\x04", 4));  // little endian
  EXPECT_EQ(m.substr(5, 8), std::string("\x01\x02\x03\x04\x05\x06\x07\x08", 8));
  EXPECT_EQ(m.substr(13), "xyz");
}

TEST(FoxgloveProtocol, ServerInfoAnnouncesNoCapability) {
  const auto j = json::parse(fg::server_info("rehab-bridge", "42", {{"devices", "all"}}));
  EXPECT_EQ(j["op"], "serverInfo");
  EXPECT_EQ(j["name"], "rehab-bridge");
  EXPECT_TRUE(j["capabilities"].is_array());
  EXPECT_TRUE(j["capabilities"].empty());  // read-only: no clientPublish
  EXPECT_EQ(j["sessionId"], "42");
  EXPECT_EQ(j["metadata"]["devices"], "all");
}

TEST(FoxgloveProtocol, AdvertiseAndUnadvertise) {
  const auto a = json::parse(fg::advertise({{7, "/state", "cdr", "rehab::msg::DeviceState", "module x {};", "omgidl"}}));
  EXPECT_EQ(a["op"], "advertise");
  ASSERT_EQ(a["channels"].size(), 1u);
  EXPECT_EQ(a["channels"][0]["id"], 7);
  EXPECT_EQ(a["channels"][0]["topic"], "/state");
  EXPECT_EQ(a["channels"][0]["encoding"], "cdr");
  EXPECT_EQ(a["channels"][0]["schemaName"], "rehab::msg::DeviceState");
  EXPECT_EQ(a["channels"][0]["schema"], "module x {};");
  EXPECT_EQ(a["channels"][0]["schemaEncoding"], "omgidl");
  const auto u = json::parse(fg::unadvertise({1, 2}));
  EXPECT_EQ(u["op"], "unadvertise");
  EXPECT_EQ(u["channelIds"], json::array({1, 2}));
  const auto s = json::parse(fg::status(fg::StatusLevel::kError, "no"));
  EXPECT_EQ(s["level"], 2);
}

TEST(FoxgloveProtocol, ParsesSubscribeAndUnsubscribe) {
  auto s = fg::parse_client_message(R"({"op":"subscribe","subscriptions":[{"id":0,"channelId":3},{"id":1,"channelId":5}]})");
  ASSERT_TRUE(s) << s.error().message;
  const auto& sub = std::get<fg::Subscribe>(*s);
  ASSERT_EQ(sub.subscriptions.size(), 2u);
  EXPECT_EQ(sub.subscriptions[1].id, 1u);
  EXPECT_EQ(sub.subscriptions[1].channel_id, 5u);
  auto u = fg::parse_client_message(R"({"op":"unsubscribe","subscriptionIds":[0,4294967295]})");
  ASSERT_TRUE(u) << u.error().message;
  EXPECT_EQ(std::get<fg::Unsubscribe>(*u).subscription_ids, (std::vector<std::uint32_t>{0, 4294967295u}));
}

TEST(FoxgloveProtocol, RefusesWhatIsWrongByName) {
  auto why = [](const char* text) {
    auto r = fg::parse_client_message(text);
    return r ? std::string("accepted") : r.error().message;
  };
  EXPECT_NE(why("{").find("not a JSON"), std::string::npos);
  EXPECT_NE(why("[1]").find("JSON object"), std::string::npos);
  EXPECT_NE(why(R"({"subscriptions":[]})").find("\"op\""), std::string::npos);
  EXPECT_NE(why(R"({"op":"subscribe"})").find("subscriptions"), std::string::npos);
  EXPECT_NE(why(R"({"op":"subscribe","subscriptions":[{"id":1}]})").find("channelId"), std::string::npos);
  EXPECT_NE(why(R"({"op":"subscribe","subscriptions":[{"id":-1,"channelId":1}]})").find("0..4294967295"),
            std::string::npos);
  EXPECT_NE(why(R"({"op":"subscribe","subscriptions":[{"id":4294967296,"channelId":1}]})").find("0..4294967295"),
            std::string::npos);
  EXPECT_NE(why(R"({"op":"subscribe","subscriptions":[{"id":"1","channelId":1}]})").find("integer"),
            std::string::npos);
  EXPECT_NE(why(R"({"op":"unsubscribe","subscriptionIds":[1.5]})").find("integer"), std::string::npos);
  // Read-only: client publishing is refused with the reason.
  EXPECT_NE(why(R"({"op":"advertise","channels":[]})").find("read-only"), std::string::npos);
  EXPECT_NE(why(R"({"op":"setParameters","parameters":[]})").find("not supported"), std::string::npos);
}

// The WebSocket server's side of the bridge, without DDS.
TEST(WsServerStreams, SubprotocolIsRequiredAndSelected) {
  display::WsServer::Options o;
  o.path = "/";
  o.subprotocol = "foxglove.websocket.v1";
  auto s = display::WsServer::start(o, {});
  ASSERT_TRUE(s) << s.error().message;
  test::FoxTestClient none, other, good;
  EXPECT_NE(none.open((*s)->port(), "").find("400"), std::string::npos);
  EXPECT_NE(other.open((*s)->port(), "chat.v2").find("400"), std::string::npos);
  const auto head = good.open((*s)->port(), "chat.v2, foxglove.websocket.v1");
  EXPECT_NE(head.find("101"), std::string::npos) << head;
  EXPECT_NE(head.find("Sec-WebSocket-Protocol: foxglove.websocket.v1\r\n"), std::string::npos) << head;
}

TEST(WsServerStreams, SlowClientDropsOldestAndOthersGetEverything) {
  display::WsServer::Options o;
  o.path = "/";
  o.max_stream_messages = 256;
  o.socket_send_buffer_bytes = 16384;
  o.ping_interval = 60s;
  std::vector<std::uint64_t> opened;
  std::mutex mu;
  display::WsServer::Handlers h;
  h.on_open = [&](std::uint64_t id) {
    std::lock_guard<std::mutex> l(mu);
    opened.push_back(id);
  };
  auto s = display::WsServer::start(o, h);
  ASSERT_TRUE(s) << s.error().message;
  test::FoxTestClient slow, fast;
  ASSERT_NE(slow.open((*s)->port(), "", 2048).find("101"), std::string::npos);
  ASSERT_NE(fast.open((*s)->port(), "").find("101"), std::string::npos);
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
      if (m->opcode != display::ws::Opcode::kBinary) continue;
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
  display::WsServer::Options o;
  o.path = "/";
  o.socket_send_buffer_bytes = 4096;
  o.ping_interval = 60s;
  std::atomic<std::uint64_t> id{0};
  display::WsServer::Handlers h;
  h.on_open = [&](std::uint64_t c) { id = c; };
  auto s = display::WsServer::start(o, h);
  ASSERT_TRUE(s);
  test::FoxTestClient c;
  ASSERT_NE(c.open((*s)->port(), "", 2048).find("101"), std::string::npos);
  for (int i = 0; i < 100 && id == 0; ++i) std::this_thread::sleep_for(10ms);
  // Not reading yet: most of these wait in the queue.
  for (int i = 0; i < 200; ++i) (*s)->stream(id, static_cast<std::uint64_t>(1 + i % 2), std::string(i % 2 ? "B" : "A") + std::string(1000, '.'));
  (*s)->drop_stream(id, 2);
  int a = 0, b = 0;
  while (auto m = c.next(500ms)) {
    if (m->opcode != display::ws::Opcode::kBinary) continue;
    (m->payload[0] == 'A' ? a : b)++;
  }
  EXPECT_EQ(a, 100);      // tag 1 untouched
  EXPECT_LT(b, 100);      // tag 2: only what had left the queue before the drop
}

// ---- the command line ----

struct Run {
  int code = -1;
  std::string output;
};
Run run(const std::string& args) {
  const char* b = std::getenv("REHAB_BINARY_DIR");
  const std::string cmd = std::string(b ? b : ".") + "/bin/rehab-bridge " + args + " 2>&1";
  Run r;
  FILE* p = ::popen(cmd.c_str(), "r");
  if (!p) return r;
  char buf[4096];
  while (std::fgets(buf, sizeof buf, p)) r.output += buf;
  const int st = ::pclose(p);
  r.code = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return r;
}

TEST(BridgeCli, RefusesBadValuesNamingTheOption) {
  const std::pair<const char*, const char*> cases[] = {
      {"--max-rate-hz 0", "--max-rate-hz"},
      {"--max-rate-hz fast", "--max-rate-hz"},
      {"--max-rate-hz 5000", "--max-rate-hz"},
      {"--port 70000", "--port"},
      {"--port -1", "--port"},
      {"--max-queue 1", "--max-queue"},
      {"--max-clients 0", "--max-clients"},
      {"--bind localhost", "--bind"},
      {"--bind 10.0.0.300", "--bind"},
      {"--device-id 'bad id!'", "--device-id"},
      {"--device-id 'device/*'", "--device-id"},
      {"--allowed-origin app.foxglove.dev", "--allowed-origin"},
      {"--allowed-origin ftp://x", "--allowed-origin"},
      {"--allowed-origin https://x/path", "--allowed-origin"},
      {"--allowed-host 'a b'", "--allowed-host"},
      {"--forget-after-s 0", "--forget-after-s"},
      {"--dds-domain 999", "--dds-domain"},
      {"--no-such-option", "no-such-option"},
  };
  for (const auto& [args, name] : cases) {
    const auto r = run(args);
    EXPECT_EQ(r.code, 2) << args << ": " << r.output;
    EXPECT_NE(r.output.find(name), std::string::npos) << args << ": " << r.output;
    EXPECT_EQ(r.output.find("ready"), std::string::npos) << args;
  }
  // A port in use: exit 1 with the reason, before any DDS participant exists.
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  ::inet_pton(AF_INET, "127.0.0.1", &a.sin_addr);
  ASSERT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a), 0);
  ASSERT_EQ(::listen(fd, 1), 0);
  socklen_t len = sizeof a;
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  const auto busy = run("--port " + std::to_string(ntohs(a.sin_port)));
  ::close(fd);
  EXPECT_EQ(busy.code, 1) << busy.output;
  EXPECT_NE(busy.output.find("Address already in use"), std::string::npos) << busy.output;
  const auto help = run("--help");
  EXPECT_EQ(help.code, 0);
  EXPECT_NE(help.output.find("foxglove.websocket.v1"), std::string::npos);
}

}  // namespace
}  // namespace rehab::bridge
