#pragma once
// A small WebSocket server (RFC 6455, websocket.hpp) for the patient display
// and the Foxglove bridge (clinic/bridge).
//
// One thread runs a poll() loop over non-blocking sockets. Three kinds of
// outgoing messages:
//  - reliable ones (send / broadcast): queued in order, never dropped; a
//    client whose queue passes max_queued_bytes is too slow and is closed;
//  - the latest frame (publish_latest): one slot per client. A new frame
//    replaces a frame that has not started to go out, so a slow client gets
//    the freshest state and never a backlog of stale frames. A frame already
//    partly written is finished first (frames cannot be cut);
//  - stream messages (stream): binary messages in order in a bounded queue
//    per client (max_stream_messages, max_stream_bytes). When it is full the
//    oldest message not yet started is dropped and counted, so a slow client
//    gets a recent tail of the stream and never slows the others or the
//    thread that posts. Each carries a tag; drop_stream removes the queued
//    messages of a tag (an unsubscribed channel).
// Reliable messages go before stream messages, and those before a waiting frame.
//
// Security: binds to the given address (127.0.0.1 by default); the admit
// callback refuses requests by Host (DNS rebinding) and Origin (cross-site
// WebSocket hijacking by another page in the same browser).
//
// Thread safety: send, broadcast, publish_latest, stream, drop_stream,
// clients, stats and client_stats may be called from any thread; operations
// posted from threads take effect in the order they were posted. Handlers
// run on the server thread; they may call the methods above (the effect is
// applied on the next loop turn). A
// handler that throws closes its client with 1011 (internal error), logged
// on stderr; the server goes on. Not real-time code.
#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

#include "device/core/result.hpp"

namespace rehab::display {

class WsServer {
 public:
  using ClientId = std::uint64_t;

  struct Options {
    std::string bind_address = "127.0.0.1";
    int port = 0;                            // 0: an ephemeral port (see port())
    std::string path = "/ws";
    // Admission of a handshake: Host header, Origin header (empty when the
    // client sent none) and the bound port; returns an empty string to
    // accept, else the reason for a 403. Unset: every request is accepted.
    std::function<std::string(const std::string& host, const std::string& origin, int port)> admit;
    std::size_t max_clients = 8;
    std::size_t max_handshakes = 64;         // connections still in their handshake; over it the oldest is closed
    std::size_t max_queued_bytes = 1U << 20;
    std::size_t max_message_bytes = 1U << 16;
    std::chrono::milliseconds handshake_timeout{5000};
    std::chrono::milliseconds ping_interval{2000};  // a client silent for 3 intervals is closed
    // Non-empty: the WebSocket subprotocol every client must offer in
    // Sec-WebSocket-Protocol (else 400); it is selected in the answer.
    std::string subprotocol;
    std::size_t max_stream_messages = 1024;   // per client
    std::size_t max_stream_bytes = 4U << 20;  // per client
    // SO_SNDBUF of client sockets (0: the kernel's autotuning, up to
    // megabytes). Bounded, the kernel holds little beyond the stream queue,
    // so what a slow client misses is dropped here and counted.
    int socket_send_buffer_bytes = 0;
  };

  struct Handlers {
    std::function<void(ClientId)> on_open;
    std::function<void(ClientId, std::string_view)> on_text;
    std::function<void(ClientId)> on_close;
  };

  struct Stats {
    std::uint64_t accepted = 0;          // handshakes completed
    std::uint64_t refused = 0;           // handshakes refused
    std::uint64_t frames_sent = 0;       // latest-slot frames fully written
    std::uint64_t frames_replaced = 0;   // latest-slot frames replaced before sending
    std::uint64_t reliable_sent = 0;
    std::uint64_t dropped_slow = 0;      // clients closed for a full queue
    std::uint64_t protocol_errors = 0;
    std::uint64_t handler_errors = 0;    // a handler threw: that client was closed (1011)
    std::uint64_t stream_sent = 0;       // stream messages fully written
    std::uint64_t stream_dropped = 0;    // stream messages dropped from a full queue
  };

  // One open client's stream counters.
  struct ClientStats {
    std::uint64_t stream_sent = 0;
    std::uint64_t stream_dropped = 0;
  };

  // Binds and listens, then starts the server thread.
  static Result<std::unique_ptr<WsServer>> start(Options opt, Handlers handlers);
  ~WsServer();
  WsServer(const WsServer&) = delete;
  WsServer& operator=(const WsServer&) = delete;

  int port() const { return port_; }

  void send(ClientId id, std::string text);
  void broadcast(std::string text);
  void publish_latest(std::string text);
  // A binary stream message (see above) for one client.
  void stream(ClientId id, std::uint64_t tag, std::string binary);
  // Removes the queued stream messages of `tag` (one partly written is finished).
  void drop_stream(ClientId id, std::uint64_t tag);
  std::size_t clients() const { return open_clients_.load(); }
  Stats stats() const;
  // Counters of a client (zero for an unknown one; kept until it closes).
  ClientStats client_stats(ClientId id) const;

 private:
  struct Client;
  struct Op {
    enum class Kind { kSend, kBroadcast, kLatest, kStream, kDropStream } kind;
    ClientId id = 0;
    std::uint64_t tag = 0;  // kStream, kDropStream
    std::shared_ptr<const std::string> frame;  // encoded WebSocket frame
  };

  WsServer(Options opt, Handlers handlers);
  void post(Op op);
  void run();
  void accept_clients();
  void read_client(Client& c);
  void handle_head(Client& c);
  void handle_frames(Client& c);
  void write_client(Client& c);
  void apply_ops();
  void close_client(Client& c, std::uint16_t code, std::string_view reason);
  void drop_client(Client& c);
  void count_handler_error();

  Options opt_;
  Handlers handlers_;
  int listen_fd_ = -1;
  int wake_fd_ = -1;
  int port_ = 0;
  std::atomic<bool> stop_{false};
  std::atomic<std::size_t> open_clients_{0};
  std::thread thread_;

  std::mutex ops_mutex_;
  std::vector<Op> ops_;

  mutable std::mutex stats_mutex_;
  Stats stats_;
  std::map<ClientId, ClientStats> client_stats_;  // open clients

  // Server thread only.
  std::vector<std::unique_ptr<Client>> clients_;
  ClientId next_id_ = 1;
};

}  // namespace rehab::display
