#pragma once
// rehab-bridge: live device data for Foxglove over its WebSocket protocol
// (protocol.hpp), read-only.
//
//   DDS thread:  waits on DeviceState, takes state, session events and
//                faults of one device (partition "device/<id>") or of every
//                device (partition "device/*"); each sample is attributed
//                to its writer's device partition (dds::Reader::take_from_devices).
//                A device seen for the first time gets its channels, advertised
//                to every client: /state, /events, /faults (CDR of the bus
//                types, omgidl schemas), /tf (foxglove.FrameTransform) and /log
//                (foxglove.Log): the channels and bytes of rehab-review's MCAP
//                export (clinic/review/channels.hpp). With one device the topics
//                are "/state" ...; with every device "/<device id>/state" ...
//                A sample goes, as message data, to each client subscribed to
//                its channel: /state and /tf at most max_rate_hz per
//                subscription (on a fixed grid: 1 kHz at 100 Hz is every tenth
//                sample), events, faults and log lines all.
//   WebSocket:   its own thread (device/websocket/ws_server.hpp): handshakes
//                (subprotocol foxglove.websocket.v1, Host allow-list, Origin
//                allow-list), serverInfo and advertise on open, subscribe and
//                unsubscribe. Message data goes into a bounded queue per
//                client (max_queue_messages; when full the oldest is dropped
//                and counted), so a slow client only loses its own messages:
//                the DDS thread never waits for a client.
// No DDS entity is created after start (none in a callback: there are none).
//
// Thread safety: the public functions may be called from any thread.
#include <atomic>
#include <chrono>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "device/core/version.hpp"
#include "clinic/review/channels.hpp"
#include "device/core/result.hpp"
#include "devicePubSubTypes.h"
#include "device/dds/dds.hpp"
#include "device/websocket/decimator.hpp"
#include "sessionPubSubTypes.h"

namespace rehab::display {
class WsServer;
}

namespace rehab::bridge {

struct BridgeOptions {
  std::string device_id;                 // empty: every device the bridge sees
  std::string bind_address = "127.0.0.1";
  int port = 8765;                       // Foxglove's default; 0: an ephemeral port
  std::vector<std::string> allowed_hosts;    // Host names beyond the listen address (http::HostAllowList)
  std::vector<std::string> allowed_origins;  // browser Origins admitted ("https://app.foxglove.dev"); none by default
  double max_rate_hz = 100.0;            // /state and /tf per subscription
  std::size_t max_queue_messages = 1024;  // per client
  std::size_t max_clients = 16;
  int socket_send_buffer_bytes = 256 * 1024;  // bounded kernel buffering per client
  std::chrono::milliseconds ping_interval{2000};  // a client silent for 3 intervals is closed
  // All-devices mode: a device silent this long has its channels unadvertised.
  std::chrono::milliseconds forget_after{30000};
  dds::ParticipantOptions dds;
  std::string version = rehab::version::project();  // what the protocol advertises
};

// Counters since start.
struct BridgeStats {
  std::uint64_t states = 0;          // DeviceState samples taken
  std::uint64_t events = 0;          // SessionEvent samples taken
  std::uint64_t faults = 0;          // FaultEvent samples taken
  std::uint64_t dropped_foreign = 0;  // samples not from their device's partition
  std::uint64_t messages_queued = 0;  // message data handed to clients' queues
  std::uint64_t rate_limited = 0;     // /state and /tf samples a subscription skipped
  std::uint64_t messages_sent = 0;    // message data fully written to clients
  std::uint64_t messages_dropped = 0;  // message data dropped from full client queues
  std::uint64_t clients = 0;          // open now
  std::uint64_t devices = 0;          // with channels now
  std::uint64_t refused_requests = 0;  // client requests answered with an error status
};

class Bridge {
 public:
  static Result<std::unique_ptr<Bridge>> start(BridgeOptions opt);
  ~Bridge();
  Bridge(const Bridge&) = delete;
  Bridge& operator=(const Bridge&) = delete;

  int port() const;
  BridgeStats stats() const;
  // Message data sent to / dropped for each open client, by client id
  // (ids grow in the order connections were accepted).
  struct ClientCounters {
    std::uint64_t sent = 0;
    std::uint64_t dropped = 0;
    std::uint64_t queued = 0;  // handed to its queue
  };
  std::map<std::uint64_t, ClientCounters> client_counters() const;

  // The admission rule of a handshake (Host, Origin) for the bound port:
  // empty to accept, else the reason of the 403. Exposed for tests.
  std::string admit(const std::string& host, const std::string& origin, int port) const;

 private:
  enum Kind : std::size_t { kState, kEvents, kFaults, kTf, kLog, kKinds };
  struct Device {
    std::uint32_t channel[kKinds] = {};
    std::chrono::steady_clock::time_point last_seen;
  };
  struct Sub {
    std::uint32_t channel = 0;
    display::FrameDecimator limit;
  };
  struct Session {
    std::map<std::uint32_t, Sub> subs;  // by subscription id
    std::uint64_t queued = 0;
  };

  explicit Bridge(BridgeOptions opt);
  Status setup_dds();
  Status setup_ws();
  void dds_loop();
  void on_open(std::uint64_t client);
  void on_text(std::uint64_t client, std::string_view text);
  void on_close(std::uint64_t client);

  // Under mu_.
  Device& device_locked(const std::string& id);
  std::vector<review::channels::Schema> schemas_;  // by Kind (channels.hpp)
  std::string topic_of(const std::string& device, Kind k) const;
  std::string channel_list_json_locked() const;
  void forget_silent_locked();
  // Sends `payload` (made on first need) to each subscription of `channel`.
  template <class MakePayload>
  void publish_locked(std::uint32_t channel, bool limited, std::int64_t utc_ns, MakePayload&& make);

  void on_state(const msg::DeviceState& s, const std::string& device);
  void on_event(const msg::SessionEvent& e, const std::string& device);
  void on_fault(const msg::FaultEvent& f, const std::string& device);

  BridgeOptions opt_;
  std::string session_id_;

  std::unique_ptr<dds::Participant> participant_;
  std::unique_ptr<dds::Reader<msg::DeviceStatePubSubType>> state_reader_;
  std::unique_ptr<dds::Reader<msg::SessionEventPubSubType>> event_reader_;
  std::unique_ptr<dds::Reader<msg::FaultEventPubSubType>> fault_reader_;

  mutable std::mutex mu_;
  std::map<std::string, Device> devices_;
  std::map<std::uint32_t, std::pair<std::string, Kind>> channels_;  // id -> device, kind
  std::uint32_t next_channel_ = 1;
  std::map<std::uint64_t, Session> sessions_;
  review::channels::CdrSerializer cdr_;  // DDS thread (under mu_)
  BridgeStats stats_;

  std::unique_ptr<display::WsServer> ws_;
  std::atomic<bool> stop_{false};
  std::thread dds_thread_;
};

}  // namespace rehab::bridge
