// The bridge end to end without a browser: DDS in, WebSocket and HTTP out,
// buttons back to DDS. Runs inside a private network namespace (dds label).
#include "device/display/bridge.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <map>
#include <memory>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include <httplib.h>
#include <nlohmann/json.hpp>

#include "device/core/clock.hpp"
#include "tests/device/websocket/ws_test_client.hpp"
#include "tests/services/raw_http.hpp"

namespace rehab::display {
namespace {

using namespace std::chrono_literals;
using nlohmann::json;

constexpr const char* kDevice = "bridge-test";

struct Device {
  std::unique_ptr<dds::Participant> p;
  std::unique_ptr<dds::Writer<msg::DeviceInfoPubSubType>> info;
  std::unique_ptr<dds::Writer<msg::DeviceStatePubSubType>> state;
  std::unique_ptr<dds::Writer<msg::PrescriptionPubSubType>> rx;
  std::unique_ptr<dds::Reader<msg::ExerciseCommandPubSubType>> cmd;
  std::atomic<bool> run{false};
  std::thread thread;

  Device() {
    auto part = dds::Participant::create({.domain_id = 0, .profiles_file = {}, .profile = "rehab_local", .name = "dev"});
    EXPECT_TRUE(part);
    p = std::move(*part);
    // In the device's partition, as rehab-device and the clinic (docs/deployment.md section 2).
    const dds::EndpointOptions own{.partitions = {dds::partition::device(kDevice)}};
    info = std::move(*p->writer<msg::DeviceInfoPubSubType>(dds::topic::kDeviceInfo, "device_info", own));
    state = std::move(*p->writer<msg::DeviceStatePubSubType>(dds::topic::kDeviceState, "device_state", own));
    rx = std::move(*p->writer<msg::PrescriptionPubSubType>(dds::topic::kPrescription, "prescription", own));
    cmd = std::move(*p->reader<msg::ExerciseCommandPubSubType>(dds::topic::kCommand, "command", own));
    msg::DeviceInfo i;
    i.device_id(kDevice);
    i.model(msg::DEVICE_MODEL_ULRR);
    info->write(i);
    msg::Prescription r;
    r.device_id(kDevice);
    r.prescription_id("rx");
    msg::ExerciseBlock b;
    b.mode(msg::EXERCISE_MODE_PASSIVE_TRAJECTORY);
    b.trajectory(msg::TRAJECTORY_SQUARE);
    b.repetitions(2);
    r.blocks({b});
    rx->write(r);
  }
  ~Device() { stop(); }
  // State at 500 Hz, x = sequence number in mm (so a frame tells which sample it carries).
  void start() {
    run = true;
    thread = std::thread([this] {
      std::uint64_t seq = 0;
      auto next = std::chrono::steady_clock::now();
      while (run) {
        next += 2ms;
        std::this_thread::sleep_until(next);
        msg::DeviceState s;
        s.device_id(kDevice);
        s.sequence_number(++seq);
        msg::Stamp st;
        st.utc_ns(utc_ns());
        st.mono_ns(mono_ns());
        s.timestamp(st);
        s.position_m({static_cast<double>(seq) * 1e-3, 0.3, 0});
        state->write(s);
      }
    });
  }
  void stop() {
    run = false;
    if (thread.joinable()) thread.join();
  }
};

std::unique_ptr<Bridge> make_bridge() {
  BridgeOptions o;
  o.device_id = kDevice;
  o.http_port = 0;
  o.ws_port = 0;
  static const char kPage[] = "<!doctype html><title>test page</title>";
  o.assets = {{"/", "text/html; charset=utf-8", std::string_view(kPage)}};
  auto b = Bridge::start(o);
  EXPECT_TRUE(b) << (b ? "" : b.error().message);
  return b ? std::move(*b) : nullptr;
}

TEST(DisplayBridge, StreamsDecimatedLatestFramesAndCarriesButtonsToDds) {
  Device dev;
  auto bridge = make_bridge();
  ASSERT_TRUE(bridge);
  ASSERT_TRUE(dev.state->wait_matched(1, 10s)) << "the bridge's state reader was not discovered";
  ASSERT_TRUE(dev.cmd->wait_matched(1, 10s));

  test::WsTestClient c;
  ASSERT_NE(c.open(bridge->ws_port(), "/ws", "", "http://127.0.0.1:" + std::to_string(bridge->http_port()))
                .find("101"),
            std::string::npos);
  // hello first (transient-local info and plan may arrive a little later: wait for the ULRR one).
  bool have_plan = false;
  const auto until = std::chrono::steady_clock::now() + 5s;
  while (!have_plan && std::chrono::steady_clock::now() < until) {
    auto m = c.next(1s);
    if (!m) continue;
    const auto j = json::parse(m->payload);
    if (j["t"] == "hello" && j["device"]["model"] == "ulrr" && j["plan"]["blocks"].size() == 1) {
      have_plan = true;
      EXPECT_EQ(j["plan"]["blocks"][0]["trajectory"], "square");
      EXPECT_GT(j["plan"]["blocks"][0]["path"].size(), 3u);
    }
  }
  ASSERT_TRUE(have_plan);

  dev.start();
  // Count frames over 2 s once the stream runs.
  int frames = 0;
  int with_state = 0;
  double max_age_ms = 0;
  std::uint64_t first_seq = 0;
  std::uint64_t last_seq = 0;
  bool increasing = true;
  std::this_thread::sleep_for(300ms);
  // Drop what queued meanwhile (bounded: at 120 Hz a frame comes every 8 ms).
  for (const auto d0 = std::chrono::steady_clock::now(); std::chrono::steady_clock::now() - d0 < 200ms && c.next(2ms);) {
  }
  const auto t0 = std::chrono::steady_clock::now();
  while (std::chrono::steady_clock::now() - t0 < 2s) {
    auto m = c.next(100ms);
    if (!m || m->opcode != ws::Opcode::kText) continue;
    const auto j = json::parse(m->payload);
    if (j["t"] != "frame") continue;
    ++frames;
    if (!j["state"].get<bool>()) continue;
    ++with_state;
    const auto seq = j["seq"].get<std::uint64_t>();
    increasing = increasing && seq > last_seq;
    if (first_seq == 0) first_seq = seq;
    last_seq = seq;
    EXPECT_NEAR(j["p"][0].get<double>(), static_cast<double>(seq) * 1e-3, 1e-6);
    max_age_ms = std::max(max_age_ms, j["age"].get<double>());
  }
  // The rate is a ceiling (a loaded machine sends fewer frames, never more).
  EXPECT_LE(frames, 240 + 24) << "at most 120 frames per second (the default) from 500 Hz state";
  EXPECT_GE(frames, 24) << "the stream runs";
  EXPECT_EQ(with_state, frames);
  EXPECT_TRUE(increasing) << "every frame is newer than the last";
  // The latest sample, not the next queued one: 500 Hz state into 120 Hz
  // frames skips about 4 sequence numbers per frame; a queue would step by
  // exactly 1. Unlike the frames' age, this holds on a loaded machine.
  ASSERT_GT(frames, 1);
  const double step = static_cast<double>(last_seq - first_seq) / static_cast<double>(frames - 1);
  EXPECT_GT(step, 1.5) << "the bridge sends the latest sample, not an old one";
  std::printf("display bridge: %d frames in 2 s, %.2f sequence numbers per frame, oldest frame %.1f ms\n", frames,
              step, max_age_ms);

  // The Stop button over the WebSocket.
  c.send_text(R"({"t":"command","action":"stop","id":9})");
  bool acked = false;
  for (int i = 0; i < 200 && !acked; ++i) {
    auto m = c.next(50ms);
    if (!m) continue;
    const auto j = json::parse(m->payload);
    if (j["t"] == "ack") {
      acked = true;
      EXPECT_EQ(j["id"], 9);
      EXPECT_EQ(j["ok"], true);
      EXPECT_EQ(j["command"], "protective_stop");
      EXPECT_EQ(j["readers"], 1);
    }
  }
  EXPECT_TRUE(acked);
  msg::ExerciseCommand got;
  bool received = false;
  for (int i = 0; i < 100 && !received; ++i) {
    dev.cmd->wait(50ms);
    dev.cmd->take([&](const msg::ExerciseCommand& cmd, const auto&) {
      got = cmd;
      received = true;
    });
  }
  ASSERT_TRUE(received);
  EXPECT_EQ(got.kind(), msg::COMMAND_PROTECTIVE_STOP);
  EXPECT_EQ(got.issuer().to_string(), "display");
  EXPECT_EQ(got.device_id().to_string(), kDevice);

  // Pause over the HTTP fallback.
  httplib::Client http("127.0.0.1", bridge->http_port());
  auto r = http.Post("/api/command", R"({"action":"pause","id":3})", "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  EXPECT_EQ(json::parse(r->body)["command"], "pause");
  received = false;
  for (int i = 0; i < 100 && !received; ++i) {
    dev.cmd->wait(50ms);
    dev.cmd->take([&](const msg::ExerciseCommand& cmd, const auto&) {
      got = cmd;
      received = true;
    });
  }
  ASSERT_TRUE(received);
  EXPECT_EQ(got.kind(), msg::COMMAND_PAUSE);

  // Bad page messages are answered, not fatal.
  c.send_text(R"({"t":"command","action":"dance"})");
  bool error_seen = false;
  for (int i = 0; i < 100 && !error_seen; ++i) {
    auto m = c.next(50ms);
    if (m && json::parse(m->payload)["t"] == "error") error_seen = true;
  }
  EXPECT_TRUE(error_seen);

  // Stale: the state stops, frames keep coming (4 per second) flagged stale.
  dev.stop();
  std::this_thread::sleep_for(600ms);
  bool stale = false;
  for (int i = 0; i < 40 && !stale; ++i) {
    auto m = c.next(100ms);
    if (!m) continue;
    const auto j = json::parse(m->payload);
    if (j["t"] == "frame" && j["stale"].get<bool>()) stale = true;
  }
  EXPECT_TRUE(stale);
}

TEST(DisplayBridge, HttpServesThePageAndChecksHostOriginAndContentType) {
  auto bridge = make_bridge();
  ASSERT_TRUE(bridge);
  httplib::Client http("127.0.0.1", bridge->http_port());
  auto page = http.Get("/");
  ASSERT_TRUE(page);
  EXPECT_EQ(page->status, 200);
  EXPECT_EQ(page->body, "<!doctype html><title>test page</title>");
  EXPECT_NE(page->get_header_value("Content-Security-Policy").find("default-src 'none'"), std::string::npos);
  EXPECT_NE(page->get_header_value("Content-Security-Policy").find("ws://127.0.0.1:" + std::to_string(bridge->ws_port())),
            std::string::npos);

  auto cfg = http.Get("/api/config");
  ASSERT_TRUE(cfg);
  const auto j = json::parse(cfg->body);
  EXPECT_EQ(j["ws_port"], bridge->ws_port());
  EXPECT_EQ(j["device_id"], kDevice);

  // DNS rebinding: a foreign Host is refused.
  auto evil = http.Get("/api/config", {{"Host", "evil.example:80"}});
  ASSERT_TRUE(evil);
  EXPECT_EQ(evil->status, 403);
  // A cross-site POST is refused by Origin, and a form post by content type.
  auto xsite = http.Post("/api/command", {{"Origin", "http://evil.example"}}, R"({"action":"stop"})", "application/json");
  ASSERT_TRUE(xsite);
  EXPECT_EQ(xsite->status, 403);
  auto form = http.Post("/api/command", "action=stop", "application/x-www-form-urlencoded");
  ASSERT_TRUE(form);
  EXPECT_EQ(form->status, 415);
  auto bad = http.Post("/api/command", R"({"action":"rearm"})", "application/json");
  ASSERT_TRUE(bad);
  EXPECT_EQ(bad->status, 400);

  // The WebSocket refuses a page from another origin.
  test::WsTestClient c;
  EXPECT_NE(c.open(bridge->ws_port(), "/ws", "", "http://evil.example").find("403"), std::string::npos);
  test::WsTestClient c2;
  EXPECT_NE(c2.open(bridge->ws_port(), "/ws", "evil.example:1").find("403"), std::string::npos);

  auto lat = http.Get("/api/latency");
  ASSERT_TRUE(lat);
  EXPECT_TRUE(json::parse(lat->body).contains("page_frame"));
  auto st = http.Get("/api/status");
  ASSERT_TRUE(st);
  EXPECT_TRUE(json::parse(st->body).contains("websocket"));
}

// Hostile HTTP input: bytes that are not UTF-8, JSON look-alikes, idle and
// half-sent connections, a stream of malformed requests. Every answer is
// JSON and the server keeps serving.
TEST(DisplayBridge, HostileHttpRequestsAreAnsweredAndTheServerStaysUp) {
  auto bridge = make_bridge();
  ASSERT_TRUE(bridge);
  const int port = bridge->http_port();
  const std::string host = "127.0.0.1:" + std::to_string(port);
  auto request = [&](const std::string& head, const std::string& body = "", const std::string& type = "") {
    std::string r = head + " HTTP/1.1\r\nHost: " + host + "\r\nConnection: close\r\n";
    if (!type.empty()) r += "Content-Type: " + type + "\r\n";
    if (head.rfind("POST", 0) == 0) r += "Content-Length: " + std::to_string(body.size()) + "\r\n";
    return r + "\r\n" + body;
  };
  auto is_json = [](const std::string& body) { return !json::parse(body, nullptr, false).is_discarded(); };
  auto status_ok = [&] {
    const auto r = rehab::testing::exchange(port, request("GET /api/status"));
    return r.status == 200 && is_json(r.body);
  };
  for (const std::string target : {"/%FF", "/api/%FF%C3", "/api/command%FF", "/%C3"}) {
    for (const std::string method : {"GET", "POST"}) {
      SCOPED_TRACE(method + " " + target);
      const auto r = rehab::testing::exchange(port, request(method + " " + target, "{}", "application/json"));
      EXPECT_GE(r.status, 400);
      EXPECT_LT(r.status, 500);
      EXPECT_TRUE(is_json(r.body)) << r.raw;
    }
  }
  const std::string stop = R"({"action":"stop"})";
  const std::string multipart = "--x\r\nContent-Disposition: form-data; name=\"action\"\r\n\r\nstop\r\n--x--\r\n";
  for (const std::string type : {"application/json-patch+json", "multipart/form-data; boundary=x", "application/jsonx",
                                 "application/json; charset=latin1"}) {
    SCOPED_TRACE(type);
    const auto r = rehab::testing::exchange(
        port, request("POST /api/command", type.rfind("multipart", 0) == 0 ? multipart : stop, type));
    EXPECT_EQ(r.status, 415) << r.raw;
    EXPECT_TRUE(is_json(r.body)) << r.raw;
  }
  EXPECT_EQ(rehab::testing::exchange(port, request("POST /api/command", R"({"action":"pause"})",
                                                   "application/json; charset=utf-8"))
                .status,
            200);

  {
    std::vector<std::unique_ptr<rehab::testing::RawConnection>> slow;
    for (int i = 0; i < 24; ++i) {
      slow.push_back(std::make_unique<rehab::testing::RawConnection>(port));
      ASSERT_TRUE(slow.back()->ok());
      if (i % 3 == 0) slow.back()->send("POST /api/command HTTP/1.1\r\nHost: " + host + "\r\nContent-Length: 50\r\n\r\n{");
    }
    std::this_thread::sleep_for(200ms);
    const auto t0 = std::chrono::steady_clock::now();
    rehab::testing::RawConnection c(port);
    ASSERT_TRUE(c.send(request("GET /api/status")));
    const auto r = rehab::testing::parse_response(c.receive(3000ms));
    const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    std::printf("display /api/status with 16 idle and 8 half-sent connections open: HTTP %d after %.1f ms\n", r.status, ms);
    EXPECT_EQ(r.status, 200) << "no answer within 3 s";
  }

  std::mt19937 rng(20261224);
  std::map<int, int> by_status;
  // An action that is no command: the stream presses no button.
  const std::vector<std::string> bases = {request("POST /api/command", R"({"action":"noop","id":1})", "application/json"),
                                          request("GET /api/config"), request("GET /index.html")};
  for (int i = 0; i < 1000; ++i) {
    std::string req = bases[rng() % bases.size()];
    for (int m = 0, n = 1 + static_cast<int>(rng() % 6); m < n && !req.empty(); ++m) {
      const std::size_t at = rng() % req.size();
      switch (rng() % 4) {
        case 0: req[at] = static_cast<char>(rng()); break;
        case 1: req.insert(at, std::string(1 + rng() % 3, static_cast<char>(0x80 | rng()))); break;
        case 2: req.erase(at, 1 + rng() % 10); break;
        default: req.insert(at, "%FF%00\r\n"); break;
      }
    }
    ++by_status[rehab::testing::exchange(port, req, 2000ms, true).status];
  }
  std::printf("display: 1000 malformed requests, answers by HTTP status:");
  for (const auto& [st, n] : by_status) std::printf(" %d:%d", st, n);
  std::printf("\n");
  for (const auto& [st, n] : by_status) EXPECT_LT(st, 500) << n << " answers " << st;
  EXPECT_TRUE(status_ok());
}

}  // namespace
}  // namespace rehab::display
