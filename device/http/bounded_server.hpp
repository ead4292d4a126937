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
//    a second or more each);
//  - with set_tls(), every connection is TLS (a TlsContext): the same
//    limits, deadlines and handlers apply, the bytes are only read and
//    written through OpenSSL; the handshake must end within idle_timeout
//    of the connection (a refused one's within a fraction of a second).
//    cpp-httplib's own SSLServer is not used: its connection loop is the
//    unbounded one described above.
// The server's own handlers, error and exception handlers are set as with
// httplib::Server.
//
// Thread safety: as httplib::Server; connections() and refused() from any thread.
#include <atomic>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <utility>

#include <httplib.h>
#include <openssl/ssl.h>

#include "device/core/result.hpp"

namespace rehab::http {

// A server's TLS setup: its certificate (chain, PEM), its private key (PEM,
// not encrypted) and the protocol policy: TLS 1.2 or 1.3 only, and for TLS
// 1.2 only ECDHE key exchange with AEAD ciphers (AES-GCM, ChaCha20-Poly1305);
// no compression, no renegotiation. Immutable once loaded; shared by every
// connection (OpenSSL's SSL_CTX is thread-safe for that).
class TlsContext {
 public:
  // Reads and checks both files. Refused, with a message naming the file:
  // a file that cannot be read, a key file that its group or other users
  // may access (it must be 0600 or 0400, owned by the service's user), a
  // file OpenSSL cannot parse (its reason is given), a key that does not
  // belong to the certificate, an encrypted key, an expired certificate.
  static Result<std::shared_ptr<TlsContext>> load(const std::string& cert_file, const std::string& key_file);
  ~TlsContext();
  TlsContext(const TlsContext&) = delete;
  TlsContext& operator=(const TlsContext&) = delete;
  SSL_CTX* native() const { return ctx_; }
  const std::string& cert_file() const { return cert_file_; }

 private:
  TlsContext() = default;
  SSL_CTX* ctx_ = nullptr;
  std::string cert_file_;
};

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
  // Serves TLS (before listen). nullptr: plain HTTP (the default). Over TLS
  // every response carries HSTS (kHstsMaxAge: browsers then use HTTPS only
  // for a year), errors and the raw 503 over max_connections included; it
  // is set as the server's default header (a later set_default_headers
  // must include it).
  void set_tls(std::shared_ptr<const TlsContext> tls);
  static constexpr const char* kHstsMaxAge = "max-age=31536000";
  bool tls() const { return tls_ != nullptr; }
  // The answer to a connection over max_connections (then closed).
  void set_busy_response(std::string content_type, std::string body);
  std::size_t connections() const { return active_.load(); }
  std::uint64_t refused() const { return refused_.load(); }

 private:
  bool process_and_close_socket(socket_t sock) override;
  void refuse_busy(socket_t sock);

  ServerLimits limits_;
  std::shared_ptr<const TlsContext> tls_;
  std::string busy_content_type_ = "text/plain; charset=utf-8";
  std::string busy_body_ = "too many connections: try again\n";
  std::atomic<std::size_t> active_{0};
  std::atomic<std::uint64_t> refused_{0};
};

}  // namespace rehab::http
