#pragma once
// A cpp-httplib server (Debian's 0.11.4) whose connections are bounded, so
// that a few idle or slowly sending clients cannot stall everybody else.
//
// cpp-httplib 0.11.4 serves each connection on one thread of a fixed pool
// and waits for a request with per-read timeouts only: with 4 threads, 4
// idle connections queued every other client behind them, and a client
// sending one byte every few seconds held its thread for ever. Here:
//  - a connection is served at once by a thread of its own, up to
//    max_connections; one more is answered 503 and closed (no queue);
//  - a connection waits at most idle_timeout for (the next) request;
//  - a request must arrive whole (line, headers, body) within
//    request_timeout of its first byte, with no gap longer than
//    read_timeout, and hold at most max_request_bytes;
//  - its response must be written within write_timeout;
//  - at most keep_alive_max_requests requests share a connection;
//  - an exception out of cpp-httplib's request handling (its exception
//    handler runs only around the routing) closes that connection, never
//    the process;
//  - bind() listens with a backlog of `backlog` (cpp-httplib's is 5: a
//    burst of connections on a busy machine waited for SYN retransmission,
//    a second or more each).
// The server's own handlers, error and exception handlers are set as with
// httplib::Server.
//
// Thread safety: as httplib::Server; connections() and refused() from any thread.
#include <atomic>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <string>

#include <httplib.h>

namespace rehab::http {

struct ServerLimits {
  std::size_t max_connections = 64;
  std::chrono::milliseconds idle_timeout{5000};
  std::chrono::milliseconds read_timeout{3000};
  std::chrono::milliseconds request_timeout{10000};
  std::chrono::milliseconds write_timeout{10000};
  std::size_t keep_alive_max_requests = 100;
  std::size_t max_request_bytes = (1U << 20) + (64U << 10);  // body + head
  int backlog = 256;
};

class BoundedServer : public httplib::Server {
 public:
  explicit BoundedServer(ServerLimits limits = {});
  ~BoundedServer() override;

  // Binds to host:port (0: any free port) and listens with the limits'
  // backlog; returns the port, or -1. Use this, not bind_to_port().
  int bind(const std::string& host, int port);
  const ServerLimits& limits() const { return limits_; }
  // The answer to a connection over max_connections (then closed).
  void set_busy_response(std::string content_type, std::string body);
  std::size_t connections() const { return active_.load(); }
  std::uint64_t refused() const { return refused_.load(); }

 private:
  bool process_and_close_socket(socket_t sock) override;
  void refuse_busy(socket_t sock);

  ServerLimits limits_;
  std::string busy_content_type_ = "text/plain; charset=utf-8";
  std::string busy_body_ = "too many connections: try again\n";
  std::atomic<std::size_t> active_{0};
  std::atomic<std::uint64_t> refused_{0};
};

}  // namespace rehab::http
