#include "device/http/bounded_server.hpp"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netdb.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <climits>
#include <cstring>
#include <fstream>
#include <optional>
#include <vector>

#include <openssl/err.h>
#include <openssl/x509.h>

namespace rehab::http {

namespace {

using Clock = std::chrono::steady_clock;
// Waits are cut into slices so that a stopping server ends its connections soon.
constexpr std::chrono::milliseconds kSlice{100};
// Threads beyond max_connections: they answer the connections over the cap
// (a few microseconds each), so that refusing never waits for a slot.
constexpr std::size_t kRefusingThreads = 2;
// How long a refused connection is read (and discarded) before it is closed.
constexpr std::chrono::milliseconds kRefuseDrain{100};
// How long a refused TLS connection may take for its handshake (a few
// milliseconds on a LAN; the refusing threads must not be held longer).
constexpr std::chrono::milliseconds kRefuseHandshake{500};
// TLS 1.2: forward-secret key exchange and AEAD ciphers only (TLS 1.3's
// suites are all of that kind and left at OpenSSL's defaults).
constexpr const char* kTls12Ciphers =
    "ECDHE-ECDSA-AES128-GCM-SHA256:ECDHE-RSA-AES128-GCM-SHA256:ECDHE-ECDSA-AES256-GCM-SHA384:"
    "ECDHE-RSA-AES256-GCM-SHA384:ECDHE-ECDSA-CHACHA20-POLY1305:ECDHE-RSA-CHACHA20-POLY1305";

void peer_or_local(socket_t sock, bool peer, std::string& ip, int& port) {
  sockaddr_storage a{};
  socklen_t len = sizeof a;
  const int rc = peer ? ::getpeername(sock, reinterpret_cast<sockaddr*>(&a), &len)
                      : ::getsockname(sock, reinterpret_cast<sockaddr*>(&a), &len);
  if (rc != 0) return;
  std::array<char, NI_MAXHOST> host{};
  std::array<char, NI_MAXSERV> serv{};
  if (::getnameinfo(reinterpret_cast<sockaddr*>(&a), len, host.data(), host.size(), serv.data(), serv.size(),
                    NI_NUMERICHOST | NI_NUMERICSERV) != 0)
    return;
  ip = host.data();
  port = std::atoi(serv.data());
}

// A connection's byte stream with deadlines (cpp-httplib's SocketStream has
// per-read timeouts only). Reads are buffered: cpp-httplib reads a request
// line and headers one byte at a time. With `ssl` (a non-blocking socket),
// the bytes go through OpenSSL under the same deadlines.
class DeadlineStream final : public httplib::Stream {
 public:
  DeadlineStream(socket_t sock, const ServerLimits& limits, const std::atomic<socket_t>& listener, SSL* ssl = nullptr)
      : sock_(sock), limits_(limits), listener_(listener), ssl_(ssl) {}

  // The TLS handshake, until `end`. False: failed, timed out or stopping.
  bool handshake(Clock::time_point end) {
    for (;;) {
      ERR_clear_error();
      const int r = SSL_accept(ssl_);
      if (r == 1) return true;
      const short want = tls_want(r);
      if (want == 0 || !wait(want, end)) return false;
    }
  }
  // Ends TLS politely (close_notify) unless it failed; the caller closes the socket.
  void end_tls() {
    if (ssl_ != nullptr && !tls_failed_ && SSL_is_init_finished(ssl_) == 1) {
      ERR_clear_error();
      SSL_shutdown(ssl_);  // once, without waiting for the peer's
    }
  }

  // Waits for the first byte of the next request (idle_timeout); then the
  // request's deadlines start. False: closed, timed out, stopping, or error.
  bool next_request() {
    if (off_ == len_ && !fill(Clock::now() + limits_.idle_timeout)) return false;
    const auto now = Clock::now();
    request_end_ = now + limits_.request_timeout;
    last_read_ = now;
    request_bytes_ = 0;
    write_end_.reset();
    return true;
  }

  bool is_readable() const override {
    return off_ < len_ || (ssl_ != nullptr && SSL_pending(ssl_) > 0) || poll_now(POLLIN);
  }
  bool is_writable() const override { return poll_now(POLLOUT); }

  ssize_t read(char* ptr, std::size_t size) override {
    if (off_ == len_ && !fill(std::min(request_end_, last_read_ + limits_.read_timeout))) return -1;
    const std::size_t n = std::min(size, len_ - off_);
    if (request_bytes_ + n > limits_.max_request_bytes) return -1;
    std::memcpy(ptr, buf_.data() + off_, n);
    off_ += n;
    request_bytes_ += n;
    return static_cast<ssize_t>(n);
  }

  ssize_t write(const char* ptr, std::size_t size) override {
    if (!write_end_) write_end_ = Clock::now() + limits_.write_timeout;
    std::size_t done = 0;
    while (ssl_ != nullptr && done < size) {
      ERR_clear_error();
      const int n = SSL_write(ssl_, ptr + done, static_cast<int>(std::min<std::size_t>(size - done, INT_MAX)));
      if (n > 0) {
        done += static_cast<std::size_t>(n);
        continue;
      }
      // Retried with the same bytes, as OpenSSL requires.
      const short want = tls_want(n);
      if (want == 0 || !wait(want, *write_end_)) return done > 0 ? static_cast<ssize_t>(done) : -1;
    }
    while (done < size) {
      if (!wait(POLLOUT, *write_end_)) return done > 0 ? static_cast<ssize_t>(done) : -1;
      const ssize_t n = ::send(sock_, ptr + done, size - done, MSG_NOSIGNAL | MSG_DONTWAIT);
      if (n < 0) {
        if (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR) continue;
        return done > 0 ? static_cast<ssize_t>(done) : -1;
      }
      done += static_cast<std::size_t>(n);
    }
    return static_cast<ssize_t>(done);
  }

  void get_remote_ip_and_port(std::string& ip, int& port) const override { peer_or_local(sock_, true, ip, port); }
  void get_local_ip_and_port(std::string& ip, int& port) const override { peer_or_local(sock_, false, ip, port); }
  socket_t socket() const override { return sock_; }

 private:
  bool poll_now(short events) const {
    pollfd p{sock_, events, 0};
    return ::poll(&p, 1, 0) > 0 && (p.revents & (events | POLLHUP | POLLERR)) != 0;
  }
  // Until `events` (or the peer's end or an error, which the next call
  // sees), the deadline, or the server stopping.
  bool wait(short events, Clock::time_point end) const {
    for (;;) {
      if (listener_.load() == INVALID_SOCKET) return false;
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(end - Clock::now());
      if (left.count() <= 0) return false;
      pollfd p{sock_, events, 0};
      const int n = ::poll(&p, 1, static_cast<int>(std::min(left, kSlice).count()));
      if (n > 0) return true;
      if (n < 0 && errno != EINTR) return false;
    }
  }
  // What OpenSSL waits for after a call returned `r` (0: it failed, or the peer ended TLS).
  short tls_want(int r) {
    switch (SSL_get_error(ssl_, r)) {
      case SSL_ERROR_WANT_READ: return POLLIN;
      case SSL_ERROR_WANT_WRITE: return POLLOUT;
      case SSL_ERROR_ZERO_RETURN: return 0;
      default: tls_failed_ = true; return 0;
    }
  }
  // Reads what has come (a whole TLS record's bytes with TLS) into the
  // buffer, waiting until `end`. False: closed, timed out, stopping, error.
  bool fill(Clock::time_point end) {
    for (;;) {
      short want = POLLIN;
      if (ssl_ != nullptr) {
        ERR_clear_error();
        const int n = SSL_read(ssl_, buf_.data(), static_cast<int>(buf_.size()));
        if (n > 0) return filled(static_cast<std::size_t>(n));
        want = tls_want(n);
        if (want == 0) return false;
      } else {
        const ssize_t n = ::recv(sock_, buf_.data(), buf_.size(), MSG_DONTWAIT);
        if (n > 0) return filled(static_cast<std::size_t>(n));
        if (n < 0 && errno == EINTR) continue;
        if (n == 0 || (errno != EAGAIN && errno != EWOULDBLOCK)) return false;  // closed or error
      }
      if (!wait(want, end)) return false;
    }
  }
  bool filled(std::size_t n) {
    off_ = 0;
    len_ = n;
    last_read_ = Clock::now();
    return true;
  }

  socket_t sock_;
  const ServerLimits& limits_;
  const std::atomic<socket_t>& listener_;
  SSL* ssl_;
  bool tls_failed_ = false;
  std::array<char, 4096> buf_{};
  std::size_t off_ = 0;
  std::size_t len_ = 0;
  std::size_t request_bytes_ = 0;
  Clock::time_point request_end_{};
  Clock::time_point last_read_{};
  std::optional<Clock::time_point> write_end_;
};

using SslPtr = std::unique_ptr<SSL, void (*)(SSL*)>;

// A TLS session on an accepted socket, which becomes non-blocking (the
// stream's deadlines poll); nullptr when OpenSSL cannot make one.
SslPtr new_session(SSL_CTX* ctx, socket_t sock) {
  SslPtr ssl(nullptr, SSL_free);
  const int flags = ::fcntl(sock, F_GETFL, 0);
  if (flags < 0 || ::fcntl(sock, F_SETFL, flags | O_NONBLOCK) != 0) return ssl;
  ssl.reset(SSL_new(ctx));
  if (ssl && SSL_set_fd(ssl.get(), sock) != 1) ssl.reset();
  return ssl;
}

// OpenSSL's reasons for the last failure, oldest first ("no start line"), and clears them.
std::string openssl_reasons() {
  std::string out;
  while (const unsigned long e = ERR_get_error()) {
    const char* r = ERR_reason_error_string(e);
    std::string reason = r != nullptr ? r : "error " + std::to_string(ERR_GET_REASON(e));
    if (out.find(reason) == std::string::npos) out += (out.empty() ? "" : "; ") + reason;
  }
  return out.empty() ? "unknown OpenSSL error" : out;
}

// Empty when `path` is a regular file this process can read, else why not.
std::string unreadable(const std::string& path) {
  std::ifstream f(path);
  if (!f) return std::strerror(errno);
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0 || !S_ISREG(st.st_mode)) return "not a regular file";
  return {};
}

}  // namespace

Result<std::shared_ptr<TlsContext>> TlsContext::load(const std::string& cert_file, const std::string& key_file) {
  if (cert_file.empty() || key_file.empty()) return error("TLS needs both a certificate file and a key file");
  if (auto why = unreadable(cert_file); !why.empty()) return error("cannot read TLS certificate " + cert_file + ": " + why);
  if (auto why = unreadable(key_file); !why.empty()) return error("cannot read TLS key " + key_file + ": " + why);
  struct stat st {};
  if (::stat(key_file.c_str(), &st) == 0 && (st.st_mode & (S_IRWXG | S_IRWXO)) != 0) {
    char mode[8];
    std::snprintf(mode, sizeof mode, "%04o", static_cast<unsigned>(st.st_mode & 07777));
    return error("refusing TLS key " + key_file + ": its group or other users may access it (mode " + mode +
                 "); make it readable by its owner only: chmod 0600 " + key_file);
  }
  std::shared_ptr<TlsContext> t(new TlsContext());
  t->cert_file_ = cert_file;
  ERR_clear_error();
  t->ctx_ = SSL_CTX_new(TLS_server_method());
  if (t->ctx_ == nullptr) return error("cannot set up TLS: " + openssl_reasons());
  SSL_CTX* ctx = t->ctx_;
  SSL_CTX_set_min_proto_version(ctx, TLS1_2_VERSION);
  SSL_CTX_set_options(ctx, SSL_OP_NO_COMPRESSION | SSL_OP_NO_RENEGOTIATION | SSL_OP_CIPHER_SERVER_PREFERENCE);
  SSL_CTX_set_mode(ctx, SSL_MODE_ENABLE_PARTIAL_WRITE | SSL_MODE_ACCEPT_MOVING_WRITE_BUFFER);
  if (SSL_CTX_set_cipher_list(ctx, kTls12Ciphers) != 1) return error("cannot set the TLS ciphers: " + openssl_reasons());
  // An encrypted key would make OpenSSL ask on the terminal: fail instead.
  SSL_CTX_set_default_passwd_cb(ctx, [](char*, int, int, void*) { return 0; });
  if (SSL_CTX_use_certificate_chain_file(ctx, cert_file.c_str()) != 1)
    return error("TLS certificate " + cert_file + ": " + openssl_reasons() + " (a PEM certificate is expected)");
  if (SSL_CTX_use_PrivateKey_file(ctx, key_file.c_str(), SSL_FILETYPE_PEM) != 1) {
    const unsigned long e = ERR_peek_last_error();
    if (ERR_GET_LIB(e) == ERR_LIB_X509 && ERR_GET_REASON(e) == X509_R_KEY_VALUES_MISMATCH)
      return error("TLS key " + key_file + " does not belong to the certificate " + cert_file + " (" +
                   openssl_reasons() + ")");
    return error("TLS key " + key_file + ": " + openssl_reasons() + " (an unencrypted PEM private key is expected)");
  }
  if (SSL_CTX_check_private_key(ctx) != 1)
    return error("TLS key " + key_file + " does not belong to the certificate " + cert_file + ": " + openssl_reasons());
  if (X509* cert = SSL_CTX_get0_certificate(ctx); cert != nullptr && X509_cmp_current_time(X509_get0_notAfter(cert)) <= 0)
    return error("TLS certificate " + cert_file + " has expired: issue a new one (rehab-pki web)");
  return t;
}

TlsContext::~TlsContext() { SSL_CTX_free(ctx_); }

BoundedServer::BoundedServer(ServerLimits limits) : limits_(limits) {
  limits_.max_connections = std::max<std::size_t>(1, limits_.max_connections);
  limits_.keep_alive_max_requests = std::max<std::size_t>(1, limits_.keep_alive_max_requests);
  const std::size_t threads = limits_.max_connections + kRefusingThreads;
  new_task_queue = [threads] { return new httplib::ThreadPool(threads); };
  // Used by cpp-httplib itself (413 before reading a body that is too large).
  set_payload_max_length(limits_.max_request_bytes);
  set_keep_alive_max_count(limits_.keep_alive_max_requests);
}

BoundedServer::~BoundedServer() = default;

int BoundedServer::bind(const std::string& host, int port) {
  int bound = port;
  if (port == 0) {
    bound = bind_to_any_port(host);
    if (bound <= 0) return -1;
  } else if (!bind_to_port(host, port)) {
    return -1;
  }
  // Listening again on a listening socket only changes its backlog (Linux).
  if (::listen(svr_sock_.load(), limits_.backlog) != 0) return -1;
  return bound;
}

void BoundedServer::set_tls(std::shared_ptr<const TlsContext> tls) {
  tls_ = std::move(tls);
  if (tls_) set_default_headers({{"Strict-Transport-Security", kHstsMaxAge}});
}

void BoundedServer::set_busy_response(std::string content_type, std::string body) {
  busy_content_type_ = std::move(content_type);
  busy_body_ = std::move(body);
}

void BoundedServer::refuse_busy(socket_t sock) {
  ++refused_;
  const std::string r = "HTTP/1.1 503 Service Unavailable\r\nContent-Type: " + busy_content_type_ +
                        "\r\nContent-Length: " + std::to_string(busy_body_.size()) +
                        "\r\nRetry-After: 1\r\nConnection: close\r\n" +
                        (tls_ ? std::string("Strict-Transport-Security: ") + kHstsMaxAge + "\r\n" : std::string()) +
                        "\r\n" + busy_body_;
  if (tls_) {
    // The answer needs a TLS session; a handshake that takes long is cut off.
    SslPtr ssl = new_session(tls_->native(), sock);
    if (ssl) {
      DeadlineStream strm(sock, limits_, svr_sock_, ssl.get());
      if (strm.handshake(Clock::now() + kRefuseHandshake)) {
        [[maybe_unused]] const ssize_t n = strm.write(r.data(), r.size());
        strm.end_tls();
      }
    }
  } else {
    // Best effort and without waiting: a fresh socket's buffer takes this.
    [[maybe_unused]] const ssize_t n = ::send(sock, r.data(), r.size(), MSG_NOSIGNAL | MSG_DONTWAIT);
  }
  // Closing with the client's request unread would reset the connection,
  // and the client might never see the answer: end our side, then read
  // what comes for a moment (bounded: this thread serves other refusals).
  ::shutdown(sock, SHUT_WR);
  const auto end = Clock::now() + kRefuseDrain;
  std::array<char, 4096> sink{};
  for (;;) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(end - Clock::now());
    if (left.count() <= 0) break;
    pollfd p{sock, POLLIN, 0};
    if (::poll(&p, 1, static_cast<int>(left.count())) <= 0) break;
    if (::recv(sock, sink.data(), sink.size(), MSG_DONTWAIT) <= 0) break;
  }
}

bool BoundedServer::process_and_close_socket(socket_t sock) {
  bool ok = false;
  if (active_.fetch_add(1) >= limits_.max_connections) {
    try {
      refuse_busy(sock);
    } catch (...) {
    }
  } else {
    try {
      SslPtr ssl(nullptr, SSL_free);
      if (tls_) ssl = new_session(tls_->native(), sock);
      DeadlineStream strm(sock, limits_, svr_sock_, ssl.get());
      // The same request loop with TLS or without: only the stream differs.
      if (!tls_ || (ssl && strm.handshake(Clock::now() + limits_.idle_timeout))) {
        for (std::size_t left = limits_.keep_alive_max_requests; left > 0; --left) {
          if (!strm.next_request()) break;
          bool closed = false;
          ok = process_request(strm, left == 1, closed, nullptr);
          if (!ok || closed) break;
        }
      }
      strm.end_tls();
    } catch (...) {
      ok = false;  // the connection ends; the server goes on
    }
  }
  --active_;
  ::shutdown(sock, SHUT_RDWR);
  ::close(sock);
  return ok;
}

}  // namespace rehab::http
