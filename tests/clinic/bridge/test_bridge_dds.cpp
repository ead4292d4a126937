// rehab-bridge end to end (dds label: a private network namespace each):
// Foxglove's own client (@foxglove/ws-protocol, node) against the bridge
// fed by a DDS writer of the test and by a simulated rehab-device; a slow
// client beside a fast one.
#include "clinic/bridge/bridge.hpp"

#include <gtest/gtest.h>

#include <sys/wait.h>

#include <atomic>
#include <cstdio>
#include <cstring>
#include <set>
#include <map>
#include <mutex>
#include <string>
#include <thread>

#include <nlohmann/json.hpp>

#include "clinic/review/channels.hpp"
#include "device/core/clock.hpp"
#include "tests/clinic/bridge/fox_test_client.hpp"
#include "tests/services/process.hpp"

namespace rehab::bridge {
namespace {

using namespace std::chrono_literals;
using nlohmann::json;
namespace ch = review::channels;

constexpr const char* kDevice = "fox-01";

std::array<double, 3> joints_of(std::uint64_t seq) {
  const double s = static_cast<double>(seq);
  return {s * 1e-3, -s * 2.5e-4, 0.5 + s * 1e-6};
}

// A device of the test: state at 500 Hz with joint positions that tell the
// sequence number, a session event every 100 samples, a fault every 250.
struct FakeDevice {
  std::unique_ptr<dds::Participant> p;
  std::unique_ptr<dds::Writer<msg::DeviceStatePubSubType>> state;
  std::unique_ptr<dds::Writer<msg::SessionEventPubSubType>> events;
  std::unique_ptr<dds::Writer<msg::FaultEventPubSubType>> faults;
  std::atomic<bool> run{false};
  std::atomic<std::uint64_t> written{0};
  std::atomic<std::uint64_t> write_failed{0};
  std::mutex mu;
  std::map<std::uint64_t, msg::DeviceState> sent;  // by sequence number
  std::thread thread;

  FakeDevice() {
    auto part = dds::Participant::create({.domain_id = 0, .profiles_file = {}, .profile = "rehab_local", .name = "dev"});
    EXPECT_TRUE(part) << part.error().message;
    p = std::move(*part);
    const dds::EndpointOptions own{.partitions = {dds::partition::device(kDevice)}};
    state = std::move(*p->writer<msg::DeviceStatePubSubType>(dds::topic::kDeviceState, "device_state", own));
    events = std::move(*p->writer<msg::SessionEventPubSubType>(dds::topic::kSessionEvent, "session_event", own));
    faults = std::move(*p->writer<msg::FaultEventPubSubType>(dds::topic::kFault, "fault", own));
  }
  ~FakeDevice() { stop(); }
  void start(std::uint64_t samples = 0) {
    run = true;
    thread = std::thread([this, samples] {
      std::uint64_t seq = 0;
      auto next = std::chrono::steady_clock::now();
      // Stamped on the loop's 2 ms grid, as a device stamps its ticks: a
      // late wake-up on a loaded machine sends a burst, but the samples'
      // own clock (which the bridge's rate limit runs on) stays 500 Hz.
      const std::int64_t utc0 = utc_ns();
      while (run && (samples == 0 || seq < samples)) {
        next += 2ms;
        std::this_thread::sleep_until(next);
        msg::DeviceState s;
        s.device_id(kDevice);
        s.sequence_number(++seq);
        s.timestamp().utc_ns(utc0 + static_cast<std::int64_t>(seq) * 2'000'000);
        s.timestamp().mono_ns(mono_ns());
        s.joint_position_si(joints_of(seq));
        s.orientation_wxyz({1.0, 0.0, 0.0, 0.0});
        s.position_m({0.1, 0.2, static_cast<double>(seq) * 1e-6});
        {
          std::lock_guard<std::mutex> l(mu);
          sent[seq] = s;
        }
        if (state->write(s)) ++written;
        else ++write_failed;
        if (seq % 100 == 0) {
          msg::SessionEvent e;
          e.device_id(kDevice);
          e.event_sequence(seq / 100);
          e.timestamp().utc_ns(utc_ns());
          e.kind(msg::SESSION_EVENT_REPETITION);
          e.block_index(1);
          e.repetition(static_cast<std::uint32_t>(seq / 100));
          e.mode(msg::EXERCISE_MODE_PASSIVE_TRAJECTORY);
          e.detail("rep " + std::to_string(seq / 100));
          events->write(e);
        }
        if (seq % 250 == 0) {
          msg::FaultEvent f;
          f.device_id(kDevice);
          f.fault_sequence(seq / 250);
          f.timestamp().utc_ns(utc_ns());
          f.code(msg::FAULT_SPEED_LIMIT);
          f.severity(msg::FAULT_SEVERITY_PROTECTIVE_STOP);
          f.active((seq / 250) % 2 == 1);
          f.axis(1);
          f.message("test fault");
          faults->write(f);
        }
      }
    });
  }
  void stop() {
    run = false;
    if (thread.joinable()) thread.join();
  }
};

std::string node_client(int port, const json& plan) {
  if (std::string(REHAB_TEST_NODE).empty()) return "exit: node was not found when CMake ran (install nodejs)";
  const std::string cmd = std::string(REHAB_TEST_NODE) + " " + REHAB_TEST_SOURCE_DIR +
                          "/tests/clinic/bridge/foxglove_client.cjs " + REHAB_TEST_NODE_MODULES + " ws://127.0.0.1:" +
                          std::to_string(port) + "/ '" + plan.dump() + "'";
  std::string out;
  FILE* p = ::popen(cmd.c_str(), "r");
  if (!p) return out;
  char buf[65536];
  std::size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, n);
  const int st = ::pclose(p);
  if (!WIFEXITED(st) || WEXITSTATUS(st) != 0) return "exit " + std::to_string(st) + ": " + out;
  return out;
}

std::string hex(const std::string& b) {
  static const char* d = "0123456789abcdef";
  std::string h;
  for (unsigned char c : b) {
    h.push_back(d[c >> 4]);
    h.push_back(d[c & 15]);
  }
  return h;
}

BridgeOptions options(const std::string& device) {
  BridgeOptions o;
  o.device_id = device;
  o.port = 0;
  o.dds.profile = "rehab_local";
  return o;
}

TEST(BridgeFoxglove, NodeClientSubscribesDecodesAndUnsubscribes) {
  auto b = Bridge::start(options(kDevice));
  ASSERT_TRUE(b) << b.error().message;
  FakeDevice dev;
  ASSERT_TRUE(dev.state->wait_matched(1, 10s));
  ASSERT_TRUE(dev.events->wait_matched(1, 10s));
  dev.start();
  const json plan{{"topics", {"/state", "/log", "/tf", "/events", "/faults"}}, {"run_ms", 3000}, {"after_ms", 1500}};
  const auto text = node_client((*b)->port(), plan);
  dev.stop();
  const auto out = json::parse(text, nullptr, false);
  ASSERT_FALSE(out.is_discarded()) << text.substr(0, 4000);

  EXPECT_EQ(out["protocol"], "foxglove.websocket.v1");
  EXPECT_EQ(out["serverInfo"]["name"], "rehab-bridge");
  EXPECT_TRUE(out["serverInfo"]["capabilities"].empty()) << out["serverInfo"];  // no clientPublish
  // The channels and schemas of the MCAP export.
  const std::pair<const char*, ch::Channel> expected[] = {{"/state", ch::Channel::kState},
                                                          {"/events", ch::Channel::kEvents},
                                                          {"/faults", ch::Channel::kFaults},
                                                          {"/tf", ch::Channel::kTf},
                                                          {"/log", ch::Channel::kLog}};
  for (const auto& [topic, c] : expected) {
    const auto& chn = out["channels"][topic];
    ASSERT_TRUE(chn.is_object()) << topic;
    const auto sc = ch::schema(c);
    EXPECT_EQ(chn["encoding"], "cdr") << topic;
    EXPECT_EQ(chn["schemaEncoding"], "omgidl") << topic;
    EXPECT_EQ(chn["schemaName"], std::string(sc.schema_name)) << topic;
    EXPECT_EQ(chn["schema"], sc.schema) << topic;
  }

  // /state: decoded by Foxglove's OMG IDL reader, the joint positions the
  // device published with that sequence number, at most 100 Hz of device time.
  const auto& states = out["messages"]["/state"];
  ASSERT_GT(states.size(), 50u);
  std::uint64_t prev = 0;
  for (const auto& m : states) {
    const auto seq = std::stoull(m["seq"].get<std::string>());
    EXPECT_GT(seq, prev);
    prev = seq;
    EXPECT_EQ(m["device"], kDevice);
    const auto j = joints_of(seq);
    ASSERT_EQ(m["joints"].size(), 3u);
    for (int i = 0; i < 3; ++i) EXPECT_EQ(m["joints"][i].get<double>(), j[static_cast<std::size_t>(i)]) << seq;
  }
  const auto t0 = std::stoull(states.front()["t"].get<std::string>());
  const auto t1 = std::stoull(states.back()["t"].get<std::string>());
  const double span_periods = static_cast<double>(t1 - t0) / 10e6;  // 100 Hz
  EXPECT_LE(static_cast<double>(states.size()), span_periods + 2.0);
  EXPECT_GE(static_cast<double>(states.size()), 0.5 * span_periods);
  // Byte for byte what the bus carries (the fastddsgen type's CDR).
  const auto first_seq = std::stoull(states.front()["seq"].get<std::string>());
  msg::DeviceState first;
  {
    std::lock_guard<std::mutex> l(dev.mu);
    first = dev.sent.at(first_seq);
  }
  ch::CdrSerializer cdr;
  EXPECT_EQ(out["first_payload_hex"]["/state"], hex(cdr.state(first)));

  // /log: the session events and faults as text, named by the device.
  const auto& logs = out["messages"]["/log"];
  ASSERT_GE(logs.size(), 3u);
  int reps = 0, fault_lines = 0;
  for (const auto& l : logs) {
    EXPECT_EQ(l["name"], kDevice);
    const auto msg = l["message"].get<std::string>();
    if (msg.rfind("repetition (block 1, repetition ", 0) == 0) {
      ++reps;
      EXPECT_EQ(l["level"], 2) << msg;  // INFO
      EXPECT_NE(msg.find(": rep "), std::string::npos) << msg;
    }
    if (msg.rfind("fault speed_limit ", 0) == 0) {
      ++fault_lines;
      EXPECT_EQ(l["level"], 4) << msg;  // ERROR for a protective stop
      EXPECT_NE(msg.find("on axis 1: test fault"), std::string::npos) << msg;
    }
  }
  EXPECT_GE(reps, 3);
  EXPECT_GE(fault_lines, 1);
  EXPECT_GE(out["counts"]["/events"].get<int>(), 3);
  EXPECT_GE(out["counts"]["/faults"].get<int>(), 1);
  ASSERT_GE(out["messages"]["/tf"].size(), 1u);
  const auto& tf = out["messages"]["/tf"][0];
  EXPECT_EQ(tf["parent"], "base");
  EXPECT_EQ(tf["child"], "handle");
  EXPECT_EQ(tf["translation"]["x"].get<double>(), 0.1);
  EXPECT_EQ(tf["rotation"]["w"].get<double>(), 1.0);

  // Unsubscribed: nothing more once what was in flight has arrived.
  EXPECT_EQ(out["late"], 0) << "after unsubscribe: " << out["after_unsubscribe"];
  EXPECT_EQ((*b)->stats().messages_dropped, 0u);
  EXPECT_EQ(dev.write_failed.load(), 0u);
}

// Reads message data and decodes /state's sequence numbers.
struct Reader {
  test::FoxTestClient c;
  std::atomic<bool> run{true};
  std::atomic<std::uint64_t> states{0};
  std::atomic<std::uint64_t> backwards{0};  // a sequence number not above the previous one
  std::thread thread;
  std::uint32_t state_channel = 0;

  // Opens, reads serverInfo and advertise, subscribes to /state (subscription 7).
  bool subscribe(int port, int rcvbuf = 0) {
    if (c.open(port, "foxglove.websocket.v1", rcvbuf).find("101") == std::string::npos) return false;
    for (int i = 0; i < 10 && state_channel == 0; ++i) {
      auto m = c.next(2s);
      if (!m) return false;
      if (m->opcode != display::ws::Opcode::kText) continue;
      const auto j = json::parse(m->payload);
      if (j["op"] == "advertise")
        for (const auto& chn : j["channels"])
          if (chn["topic"] == "/state") state_channel = chn["id"];
    }
    if (state_channel == 0) return false;
    c.send_text(json{{"op", "subscribe"}, {"subscriptions", {{{"id", 7}, {"channelId", state_channel}}}}}.dump());
    return true;
  }
  void read() {
    thread = std::thread([this] {
      msg::DeviceStatePubSubType type;
      std::uint64_t prev = 0;
      while (run) {
        auto m = c.next(200ms);
        if (!m || m->opcode != display::ws::Opcode::kBinary) continue;
        if (m->payload.size() < 13 || m->payload[0] != 1) continue;
        eprosima::fastrtps::rtps::SerializedPayload_t p(static_cast<std::uint32_t>(m->payload.size()));
        std::memcpy(p.data, m->payload.data() + 13, m->payload.size() - 13);
        p.length = static_cast<std::uint32_t>(m->payload.size() - 13);
        msg::DeviceState s;
        if (!type.deserialize(&p, &s)) continue;
        if (prev != 0 && s.sequence_number() <= prev) ++backwards;
        prev = s.sequence_number();
        ++states;
      }
    });
  }
  ~Reader() {
    run = false;
    if (thread.joinable()) thread.join();
  }
};

TEST(BridgeFoxglove, SlowClientSlowsNeitherTheDeviceNorAnotherClient) {
  auto o = options(kDevice);
  o.max_rate_hz = 1000;  // every 500 Hz sample goes out (they are stamped 2 ms apart)
  o.max_queue_messages = 64;
  o.socket_send_buffer_bytes = 8192;
  o.ping_interval = 60s;  // the slow client never answers pings: keep it connected
  auto b = Bridge::start(o);
  ASSERT_TRUE(b) << b.error().message;
  FakeDevice dev;
  ASSERT_TRUE(dev.state->wait_matched(1, 10s));
  Reader slow, fast;
  ASSERT_TRUE(slow.subscribe((*b)->port(), 2048));  // then never reads again
  ASSERT_TRUE(fast.subscribe((*b)->port()));
  fast.read();
  for (int i = 0; i < 100 && (*b)->stats().clients < 2; ++i) std::this_thread::sleep_for(10ms);
  std::this_thread::sleep_for(200ms);  // both subscriptions are in
  const std::uint64_t kSamples = 2000;  // 4 s at 500 Hz
  dev.start(kSamples);
  dev.thread.join();
  // Everything published reaches the bridge's reader and the fast client.
  auto settled = [&] {
    const auto c = (*b)->client_counters();
    return (*b)->stats().states >= kSamples && !c.empty() && fast.states >= std::prev(c.end())->second.queued;
  };
  for (int i = 0; i < 500 && !settled(); ++i) std::this_thread::sleep_for(10ms);
  const auto st = (*b)->stats();
  const auto clients = (*b)->client_counters();
  EXPECT_EQ(dev.written.load(), kSamples);
  EXPECT_EQ(st.states, kSamples);  // the DDS reader kept up with the device
  ASSERT_EQ(clients.size(), 2u);
  const auto& slow_c = clients.begin()->second;  // accepted first
  const auto& fast_c = std::next(clients.begin())->second;
  // Both were offered every message (the rate limit is above the samples' rate) ...
  EXPECT_EQ(slow_c.queued, fast_c.queued);
  EXPECT_EQ(fast_c.queued, kSamples);
  // ... the other client got every one of them, in order ...
  EXPECT_EQ(fast.states.load(), fast_c.queued);
  EXPECT_EQ(fast.backwards.load(), 0u);
  EXPECT_EQ(fast_c.dropped, 0u);
  // ... and the slow one's queue stayed bounded: the oldest went, counted.
  EXPECT_GT(slow_c.dropped, fast_c.queued / 2);
  EXPECT_LE(slow_c.sent + slow_c.dropped, slow_c.queued);
  EXPECT_GE(slow_c.sent + slow_c.dropped + 64 + 1, slow_c.queued);  // the rest is in its queue (64) or being written
  EXPECT_EQ(st.messages_dropped, slow_c.dropped);
  std::printf("slow client: %llu sent, %llu dropped of %llu; fast client: %llu received\n",
              static_cast<unsigned long long>(slow_c.sent), static_cast<unsigned long long>(slow_c.dropped),
              static_cast<unsigned long long>(kSamples), static_cast<unsigned long long>(fast.states.load()));
}

TEST(BridgeFoxglove, AdmitsByHostAndOriginAndRefusesWithoutTheSubprotocol) {
  auto o = options("");
  o.allowed_origins = {"https://app.foxglove.dev"};
  auto b = Bridge::start(o);
  ASSERT_TRUE(b) << b.error().message;
  const int port = (*b)->port();
  const auto hp = [&](const std::string& h) { return h + ":" + std::to_string(port); };
  EXPECT_EQ((*b)->admit(hp("127.0.0.1"), "", port), "");
  EXPECT_EQ((*b)->admit(hp("localhost"), "https://app.foxglove.dev", port), "");
  EXPECT_NE((*b)->admit(hp("evil.example"), "", port).find("Host not allowed"), std::string::npos);
  EXPECT_NE((*b)->admit(hp("127.0.0.1"), "https://evil.example", port).find("Origin not allowed"), std::string::npos);
  test::FoxTestClient none, evil, good;
  EXPECT_NE(none.open(port, "").find("400"), std::string::npos);
  EXPECT_NE(evil.open(port, "foxglove.websocket.v1", 0, "https://evil.example").find("403"),
            std::string::npos);
  EXPECT_NE(good.open(port, "foxglove.websocket.v1").find("101"), std::string::npos);
  // Every device mode, none seen yet: serverInfo, then an empty advertise.
  auto info = good.next(2s);
  ASSERT_TRUE(info);
  EXPECT_EQ(json::parse(info->payload)["op"], "serverInfo");
  auto adv = good.next(2s);
  ASSERT_TRUE(adv);
  EXPECT_EQ(json::parse(adv->payload)["op"], "advertise");
  EXPECT_TRUE(json::parse(adv->payload)["channels"].empty());
  // A device appears: its channels are advertised as /<id>/...; client publishing is refused.
  FakeDevice dev;
  ASSERT_TRUE(dev.state->wait_matched(1, 10s));
  dev.start(50);
  dev.thread.join();
  std::set<std::string> topics;
  for (int i = 0; i < 5 && topics.size() < 5; ++i) {
    auto m = good.next(3s);
    if (!m) break;
    const auto j = json::parse(m->payload);
    if (j["op"] == "advertise")
      for (const auto& c : j["channels"]) topics.insert(c["topic"]);
  }
  EXPECT_EQ(topics, (std::set<std::string>{"/fox-01/state", "/fox-01/events", "/fox-01/faults", "/fox-01/tf",
                                           "/fox-01/log"}));
  good.send_text(R"({"op":"advertise","channels":[{"id":1,"topic":"/cmd","encoding":"json","schemaName":"x"}]})");
  auto st = good.next(2s);
  ASSERT_TRUE(st);
  const auto j = json::parse(st->payload);
  EXPECT_EQ(j["op"], "status");
  EXPECT_EQ(j["level"], 2);
  EXPECT_NE(j["message"].get<std::string>().find("read-only"), std::string::npos);
  good.send_text(R"({"op":"subscribe","subscriptions":[{"id":1,"channelId":999}]})");
  auto st2 = good.next(2s);
  ASSERT_TRUE(st2);
  EXPECT_NE(json::parse(st2->payload)["message"].get<std::string>().find("no channel 999"), std::string::npos);
}

// The executable against a simulated rehab-device: Foxglove's client
// decodes /state, and the joint positions are those the device published
// (seen by a DDS reader of the test) under the same sequence number.
TEST(BridgeFoxglove, ProcessBridgesASimulatedDevice) {
  using rehab::testing::binary;
  using rehab::testing::spawn;
  auto part = dds::Participant::create({.domain_id = 0, .profiles_file = {}, .profile = "rehab_local", .name = "obs"});
  ASSERT_TRUE(part) << part.error().message;
  const dds::EndpointOptions own{.partitions = {dds::partition::device("sim-fox")}};
  auto reader = (*part)->reader<msg::DeviceStatePubSubType>(dds::topic::kDeviceState, "device_state", own);
  ASSERT_TRUE(reader) << reader.error().message;
  // Both stopped on every way out of the test.
  struct Children {
    std::vector<pid_t> pids;
    ~Children() {
      for (auto p : pids)
        if (p > 0) {
          kill(p, SIGKILL);
          rehab::testing::wait_exit(p, 10s);
        }
    }
  } children;
  const pid_t device = spawn({binary("rehab-device"), "--model", "spindle", "--hardware", "sim", "--device-id", "sim-fox",
                              "--state-rate-hz", "500", "--rt", "try"});
  children.pids.push_back(device);
  const pid_t bridge = spawn({binary("rehab-bridge"), "--device-id", "sim-fox", "--port", "8765", "--max-rate-hz", "50"});
  children.pids.push_back(bridge);
  ASSERT_GT(device, 0);
  ASSERT_GT(bridge, 0);
  ASSERT_TRUE((*reader)->wait_matched(1, 15s));
  // A client that subscribes to /state and never reads, all along.
  std::unique_ptr<Reader> slow;
  for (int attempt = 0; attempt < 40; ++attempt) {  // until the bridge listens
    slow = std::make_unique<Reader>();
    if (slow->subscribe(8765, 2048)) break;
    std::this_thread::sleep_for(250ms);
  }
  ASSERT_NE(slow->state_channel, 0u) << "no /state channel from rehab-bridge";
  std::map<std::uint64_t, std::array<double, 3>> published;
  std::atomic<bool> observe{true};
  std::mutex mu;
  std::thread observer([&] {
    while (observe) {
      (*reader)->wait(50ms);
      (*reader)->take([&](const msg::DeviceState& s, const auto&) {
        std::lock_guard<std::mutex> l(mu);
        published[s.sequence_number()] = s.joint_position_si();
      });
    }
  });
  std::string text;
  for (int attempt = 0; attempt < 20; ++attempt) {  // until the bridge listens
    text = node_client(8765, json{{"topics", {"/state", "/log"}}, {"run_ms", 2000}, {"after_ms", 1000}});
    if (text.rfind("exit", 0) != 0) break;
    std::this_thread::sleep_for(250ms);
  }
  observe = false;
  observer.join();
  kill(bridge, SIGTERM);
  kill(device, SIGTERM);
  EXPECT_EQ(rehab::testing::wait_exit(bridge, 10s), 0);  // a clean stop on SIGTERM
  rehab::testing::wait_exit(device, 10s);
  children.pids.clear();
  const auto out = json::parse(text, nullptr, false);
  ASSERT_FALSE(out.is_discarded()) << text.substr(0, 4000);
  const auto& states = out["messages"]["/state"];
  ASSERT_GT(states.size(), 20u) << text.substr(0, 2000);
  std::size_t matched = 0;
  std::lock_guard<std::mutex> l(mu);
  for (const auto& m : states) {
    EXPECT_EQ(m["device"], "sim-fox");
    const auto seq = std::stoull(m["seq"].get<std::string>());
    auto it = published.find(seq);
    if (it == published.end()) continue;  // before the observer matched
    ++matched;
    for (int i = 0; i < 3; ++i)
      EXPECT_EQ(m["joints"][i].get<double>(), it->second[static_cast<std::size_t>(i)]) << "sequence " << seq;
  }
  EXPECT_GT(matched, states.size() * 9 / 10);
  // The device's publication, seen by the test's own reader: every sequence
  // number while the slow client was connected.
  ASSERT_GT(published.size(), 500u);
  EXPECT_EQ(published.rbegin()->first - published.begin()->first + 1, published.size());
  // 50 Hz of the device's 500 Hz.
  const auto t0 = std::stoull(states.front()["t"].get<std::string>());
  const auto t1 = std::stoull(states.back()["t"].get<std::string>());
  EXPECT_LE(static_cast<double>(states.size()), static_cast<double>(t1 - t0) / 20e6 + 2.0);
  EXPECT_EQ(out["late"], 0);
}

}  // namespace
}  // namespace rehab::bridge
