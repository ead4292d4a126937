#pragma once
// rehab-display's bridge: DDS topics of one device -> the patient page, and
// the page's Pause / Resume / Stop buttons -> ExerciseCommands.
//
//   DDS thread:   waits on DeviceState, takes every topic, updates the
//                 DisplayModel, decimates to the frame rate and publishes
//                 the latest frame to the WebSocket server;
//   WebSocket:    its own thread (ws_server.hpp): frames, hello, events,
//                 acknowledgements; receives commands and latency reports;
//   HTTP:         cpp-httplib threads: the page's files, /api/config,
//                 /api/status, /api/latency, POST /api/command (a fallback
//                 for the buttons when the WebSocket is down).
// Only loopback by default. Host and Origin are checked on both servers.
//
// Thread safety: the public functions may be called from any thread.
#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "device/core/version.hpp"
#include "device/core/result.hpp"
#include "devicePubSubTypes.h"
#include "prescriptionPubSubTypes.h"
#include "sessionPubSubTypes.h"
#include "device/dds/dds.hpp"
#include "device/display/assets.hpp"
#include "device/display/commands.hpp"
#include "device/websocket/decimator.hpp"
#include "device/display/latency.hpp"
#include "device/display/model.hpp"

namespace httplib {
class Server;
}

namespace rehab::display {

class WsServer;

struct BridgeOptions {
  std::string device_id;
  std::string bind_address = "127.0.0.1";
  int http_port = 8710;   // 0: ephemeral
  int ws_port = 8711;     // 0: ephemeral
  // Twice the screen's 60 Hz: the page draws the newest frame at each of its
  // animation frames, so a frame waits at most half a screen frame here
  // whatever the phase between this grid and the screen's (at 60 Hz, up to a
  // whole one: 25 against 36 ms median latency between two runs, 22 Dec 2026).
  double frame_rate_hz = 120.0;
  std::int64_t keepalive_ns = 250'000'000;  // a frame at least this often, stale or not
  dds::ParticipantOptions dds;
  ModelOptions model;     // device_id is copied from above
  std::vector<Asset> assets;
  std::string version = rehab::version::project();  // what the protocol advertises
};

class Bridge {
 public:
  static Result<std::unique_ptr<Bridge>> start(BridgeOptions opt);
  ~Bridge();
  Bridge(const Bridge&) = delete;
  Bridge& operator=(const Bridge&) = delete;

  int http_port() const { return http_port_; }
  int ws_port() const;

  // What a button press does (also used by POST /api/command): publishes
  // the ExerciseCommand and returns the acknowledgement JSON.
  std::string press(Action a, std::int64_t client_id);

  std::string config_json() const;
  std::string status_json() const;
  std::string latency_json() const;
  void reset_latency();

 private:
  explicit Bridge(BridgeOptions opt);
  Status setup_dds();
  Status setup_ws();
  Status setup_http();
  void dds_loop();
  void on_text(std::uint64_t client, std::string_view text);
  void on_open(std::uint64_t client);
  bool host_allowed(const std::string& host, int port) const;
  bool origin_allowed(const std::string& origin) const;

  BridgeOptions opt_;
  std::atomic<int> http_port_{0};  // read by the WebSocket thread's admission check

  // DDS (the participant outlives its endpoints: declared first).
  std::unique_ptr<dds::Participant> participant_;
  std::unique_ptr<dds::Reader<msg::DeviceStatePubSubType>> state_reader_;
  std::unique_ptr<dds::Reader<msg::DeviceInfoPubSubType>> info_reader_;
  std::unique_ptr<dds::Reader<msg::SessionEventPubSubType>> session_reader_;
  std::unique_ptr<dds::Reader<msg::FaultEventPubSubType>> fault_reader_;
  std::unique_ptr<dds::Reader<msg::PrescriptionPubSubType>> prescription_reader_;
  std::unique_ptr<dds::Writer<msg::ExerciseCommandPubSubType>> command_writer_;

  mutable std::mutex model_mutex_;
  DisplayModel model_;
  std::string last_hello_;
  std::string last_frame_;

  std::mutex command_mutex_;
  std::uint64_t command_sequence_ = 0;

  mutable std::mutex latency_mutex_;
  LatencyStats page_latency_;
  LatencyStats render_time_;
  LatencyStats bridge_latency_;
  std::atomic<std::uint64_t> frames_published_{0};

  std::unique_ptr<WsServer> ws_;
  std::unique_ptr<httplib::Server> http_;
  std::thread http_thread_;
  std::atomic<bool> stop_{false};
  std::thread dds_thread_;
};

}  // namespace rehab::display
