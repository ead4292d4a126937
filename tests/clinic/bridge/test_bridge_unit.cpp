// rehab-bridge without DDS: the Foxglove protocol pieces and the command
// line's refusals (the WebSocket server's streams: tests/device/websocket/test_ws_streams.cpp).
#include <gtest/gtest.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cstdio>
#include <mutex>
#include <vector>
#include <string>
#include <thread>

#include <nlohmann/json.hpp>

#include "clinic/bridge/protocol.hpp"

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
      {"--listen localhost", "--listen"},
      {"--listen 10.0.0.300", "--listen"},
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
    EXPECT_EQ(r.code, 64) << args << ": " << r.output;  // EX_USAGE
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
