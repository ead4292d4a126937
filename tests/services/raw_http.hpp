#pragma once
// A raw HTTP/1.1 client for the HTTP boundary tests: sends exactly the bytes
// it is given (malformed requests, half-sent requests, bytes that are not
// UTF-8) over a loopback TCP connection and reads what comes back, with a
// deadline. No HTTP library in between, so nothing is normalised or
// percent-encoded on the way. raw_tls.hpp has the same over TLS.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cctype>
#include <chrono>
#include <cstdint>
#include <cstdlib>
#include <string>

namespace rehab::testing {

// One TCP connection to 127.0.0.1:port (closed by the destructor). The
// byte transport is virtual: RawTlsConnection (raw_tls.hpp) sends the same
// bytes through TLS.
class RawConnection {
 public:
  explicit RawConnection(int port) {
    fd_ = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(static_cast<std::uint16_t>(port));
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (fd_ >= 0 && ::connect(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
      ::close(fd_);
      fd_ = -1;
    }
    if (fd_ >= 0) {
      const int one = 1;
      ::setsockopt(fd_, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
    }
  }
  virtual ~RawConnection() {
    if (fd_ >= 0) ::close(fd_);
  }
  RawConnection(const RawConnection&) = delete;
  RawConnection& operator=(const RawConnection&) = delete;

  bool ok() const { return fd_ >= 0; }
  int fd() const { return fd_; }
  bool send(const std::string& bytes) {
    std::size_t off = 0;
    while (fd_ >= 0 && off < bytes.size()) {
      const ssize_t n = write_some(bytes.data() + off, bytes.size() - off);
      if (n <= 0) return false;
      off += static_cast<std::size_t>(n);
    }
    return fd_ >= 0;
  }
  // No more bytes from this side: the server sees the end of the request.
  void finish_sending() {
    if (fd_ >= 0) end_sending();
  }
  // Reads until the server closes, a whole response (by Content-Length) has
  // arrived, or the timeout passes; returns what was read.
  std::string receive(std::chrono::milliseconds timeout) {
    std::string out;
    const auto end = std::chrono::steady_clock::now() + timeout;
    while (fd_ >= 0) {
      if (complete(out)) break;
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(end - std::chrono::steady_clock::now());
      if (left.count() <= 0) break;
      pollfd p{fd_, POLLIN, 0};
      if (!has_buffered() && ::poll(&p, 1, static_cast<int>(left.count())) <= 0) break;
      char buf[8192];
      const ssize_t n = read_some(buf, sizeof buf);
      if (n == kNothingYet) continue;
      if (n <= 0) break;
      out.append(buf, static_cast<std::size_t>(n));
    }
    return out;
  }

  // True when `r` holds a response head and as many body bytes as its
  // Content-Length says.
  static bool complete(const std::string& r) {
    const auto head_end = r.find("\r\n\r\n");
    if (head_end == std::string::npos) return false;
    std::string head = r.substr(0, head_end);
    for (auto& ch : head) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
    const auto cl = head.find("\r\ncontent-length:");
    if (cl == std::string::npos) return false;
    const std::size_t length = std::strtoul(head.c_str() + cl + 17, nullptr, 10);
    return r.size() >= head_end + 4 + length;
  }

 protected:
  // read_some(): bytes came, but none for the caller yet (TLS: a record not whole, a session ticket).
  static constexpr ssize_t kNothingYet = -2;
  virtual ssize_t write_some(const char* p, std::size_t n) { return ::send(fd_, p, n, MSG_NOSIGNAL); }
  virtual ssize_t read_some(char* p, std::size_t n) { return ::recv(fd_, p, n, 0); }
  virtual bool has_buffered() const { return false; }  // bytes read but not yet returned
  virtual void end_sending() { ::shutdown(fd_, SHUT_WR); }
  int fd_ = -1;
};

struct RawResponse {
  int status = 0;  // 0: no (parsable) answer
  std::string head;
  std::string body;
  std::string raw;
};

inline RawResponse parse_response(const std::string& raw) {
  RawResponse r;
  r.raw = raw;
  if (raw.rfind("HTTP/1.", 0) != 0 || raw.size() < 12) return r;
  r.status = std::atoi(raw.c_str() + 9);
  const auto head_end = raw.find("\r\n\r\n");
  if (head_end == std::string::npos) return r;
  r.head = raw.substr(0, head_end);
  r.body = raw.substr(head_end + 4);
  return r;
}

// Sends `request` on a new connection and returns the answer. half_close:
// end the sending side after the request, so that a server waiting for
// more bytes of a malformed request sees their end at once.
inline RawResponse exchange(int port, const std::string& request,
                            std::chrono::milliseconds timeout = std::chrono::milliseconds(5000),
                            bool half_close = false) {
  RawConnection c(port);
  if (!c.ok() || !c.send(request)) return {};
  if (half_close) c.finish_sending();
  return parse_response(c.receive(timeout));
}

}  // namespace rehab::testing
