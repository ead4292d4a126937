#include "device/http/bounded_server.hpp"

#include <arpa/inet.h>
#include <netdb.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cstring>
#include <optional>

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
// line and headers one byte at a time.
class DeadlineStream final : public httplib::Stream {
 public:
  DeadlineStream(socket_t sock, const ServerLimits& limits, const std::atomic<socket_t>& listener)
      : sock_(sock), limits_(limits), listener_(listener) {}

  // Waits for the first byte of the next request (idle_timeout); then the
  // request's deadlines start. False: closed, timed out, stopping, or error.
  bool next_request() {
    if (off_ == len_) {
      const auto end = Clock::now() + limits_.idle_timeout;
      if (!wait(POLLIN, end)) return false;
      if (!fill()) return false;
    }
    const auto now = Clock::now();
    request_end_ = now + limits_.request_timeout;
    last_read_ = now;
    request_bytes_ = 0;
    write_end_.reset();
    return true;
  }

  bool is_readable() const override { return off_ < len_ || poll_now(POLLIN); }
  bool is_writable() const override { return poll_now(POLLOUT); }

  ssize_t read(char* ptr, std::size_t size) override {
    if (off_ == len_) {
      const auto end = std::min(request_end_, last_read_ + limits_.read_timeout);
      if (!wait(POLLIN, end) || !fill()) return -1;
    }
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
  bool fill() {
    for (;;) {
      const ssize_t n = ::recv(sock_, buf_.data(), buf_.size(), MSG_DONTWAIT);
      if (n > 0) {
        off_ = 0;
        len_ = static_cast<std::size_t>(n);
        last_read_ = Clock::now();
        return true;
      }
      if (n < 0 && errno == EINTR) continue;
      return false;  // closed (0), nothing after all (EAGAIN: the caller's deadline logic retries no more), error
    }
  }

  socket_t sock_;
  const ServerLimits& limits_;
  const std::atomic<socket_t>& listener_;
  std::array<char, 4096> buf_{};
  std::size_t off_ = 0;
  std::size_t len_ = 0;
  std::size_t request_bytes_ = 0;
  Clock::time_point request_end_{};
  Clock::time_point last_read_{};
  std::optional<Clock::time_point> write_end_;
};

}  // namespace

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

void BoundedServer::set_busy_response(std::string content_type, std::string body) {
  busy_content_type_ = std::move(content_type);
  busy_body_ = std::move(body);
}

void BoundedServer::refuse_busy(socket_t sock) {
  ++refused_;
  const std::string r = "HTTP/1.1 503 Service Unavailable\r\nContent-Type: " + busy_content_type_ +
                        "\r\nContent-Length: " + std::to_string(busy_body_.size()) +
                        "\r\nRetry-After: 1\r\nConnection: close\r\n\r\n" + busy_body_;
  // Best effort and without waiting: a fresh socket's buffer takes this.
  [[maybe_unused]] const ssize_t n = ::send(sock, r.data(), r.size(), MSG_NOSIGNAL | MSG_DONTWAIT);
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
      DeadlineStream strm(sock, limits_, svr_sock_);
      for (std::size_t left = limits_.keep_alive_max_requests; left > 0; --left) {
        if (!strm.next_request()) break;
        bool closed = false;
        ok = process_request(strm, left == 1, closed, nullptr);
        if (!ok || closed) break;
      }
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
