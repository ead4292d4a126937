#pragma once
// A blocking WebSocket client for the display and bridge tests (loopback only).
#include <arpa/inet.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <optional>
#include <string>

#include "device/websocket/websocket.hpp"

namespace rehab::display::test {

class WsTestClient {
 public:
  ~WsTestClient() {
    if (fd_ >= 0) ::close(fd_);
  }
  // Connects and sends the request head; returns the server's response head.
  // protocol: a Sec-WebSocket-Protocol header; rcvbuf > 0: a small receive
  // buffer (a client that stops reading fills up fast).
  std::string open(int port, const std::string& path = "/ws", const std::string& host_header = "",
                   const std::string& origin = "", const std::string& protocol = "", int rcvbuf = 0) {
    fd_ = ::socket(AF_INET, SOCK_STREAM, 0);
    if (rcvbuf > 0) ::setsockopt(fd_, SOL_SOCKET, SO_RCVBUF, &rcvbuf, sizeof rcvbuf);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(static_cast<std::uint16_t>(port));
    ::inet_pton(AF_INET, "127.0.0.1", &a.sin_addr);
    if (::connect(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) return {};
    const int one = 1;
    ::setsockopt(fd_, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
    std::string req = "GET " + path + " HTTP/1.1\r\nHost: " +
                      (host_header.empty() ? "127.0.0.1:" + std::to_string(port) : host_header) +
                      "\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                      "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n";
    if (!origin.empty()) req += "Origin: " + origin + "\r\n";
    if (!protocol.empty()) req += "Sec-WebSocket-Protocol: " + protocol + "\r\n";
    req += "\r\n";
    send_raw(req);
    std::string head;
    const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(5);
    while (std::chrono::steady_clock::now() < end) {
      const auto pos = ws::find_head_end(buf_);
      if (pos != std::string::npos) {
        head = buf_.substr(0, pos);
        parser_.feed(std::string_view(buf_).substr(pos));
        buf_.clear();
        return head;
      }
      if (!read_some(100)) {
        if (closed_) break;
      }
    }
    return buf_;
  }
  void send_raw(const std::string& bytes) {
    std::size_t off = 0;
    while (off < bytes.size()) {
      const auto n = ::send(fd_, bytes.data() + off, bytes.size() - off, MSG_NOSIGNAL);
      if (n <= 0) return;
      off += static_cast<std::size_t>(n);
    }
  }
  void send_text(const std::string& text) { send_raw(ws::encode_frame(ws::Opcode::kText, text, 0x12345678U)); }
  // The next message within timeout, or nullopt (timeout, close of the TCP
  // connection); pings are answered and skipped, as a browser does.
  std::optional<ws::Message> next(std::chrono::milliseconds timeout) {
    const auto end = std::chrono::steady_clock::now() + timeout;
    for (;;) {
      auto m = parser_.next();
      if (!m) return std::nullopt;
      if (m->has_value()) {
        if ((*m)->opcode == ws::Opcode::kPing) {
          send_raw(ws::encode_frame(ws::Opcode::kPong, (*m)->payload, 0x01020304U));
          continue;
        }
        return std::move(**m);
      }
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(end - std::chrono::steady_clock::now());
      if (left.count() <= 0 || closed_) return std::nullopt;
      if (read_some(static_cast<int>(left.count())) && !buf_.empty()) {
        parser_.feed(buf_);
        buf_.clear();
      }
    }
  }
  bool closed() const { return closed_; }
  int fd() const { return fd_; }

 private:
  bool read_some(int timeout_ms) {
    pollfd p{fd_, POLLIN, 0};
    if (::poll(&p, 1, timeout_ms) <= 0) return false;
    char tmp[65536];
    const auto n = ::recv(fd_, tmp, sizeof tmp, 0);
    if (n <= 0) {
      closed_ = true;
      return false;
    }
    buf_.append(tmp, static_cast<std::size_t>(n));
    return true;
  }
  int fd_ = -1;
  bool closed_ = false;
  std::string buf_;
  ws::FrameParser parser_{ws::FrameParser::Options{false, 1U << 24}};
};

}  // namespace rehab::display::test
