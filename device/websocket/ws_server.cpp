#include "device/websocket/ws_server.hpp"

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <exception>
#include <deque>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/eventfd.h>
#include <sys/socket.h>
#include <unistd.h>

#include "device/core/log.hpp"
#include "device/websocket/websocket.hpp"

namespace rehab::display {

namespace {
using Clock = std::chrono::steady_clock;
constexpr std::size_t kMaxHeadBytes = 8192;

std::shared_ptr<const std::string> shared(std::string s) {
  return std::make_shared<const std::string>(std::move(s));
}

// Runs a handler; an exception out of it must not end the server thread
// (and with it the process). False if it threw.
template <class F>
bool guarded(const char* which, F&& f) noexcept {
  try {
    f();
    return true;
  } catch (const std::exception& e) {
    log::error("WebSocket %s handler failed: %s", which, e.what());
  } catch (...) {
    log::error("WebSocket %s handler failed (unknown exception)", which);
  }
  return false;
}
}  // namespace

struct WsServer::Client {
  enum class State { kHandshake, kOpen, kClosing };
  ClientId id = 0;
  int fd = -1;
  State state = State::kHandshake;
  std::string head;
  ws::FrameParser parser;
  std::deque<std::shared_ptr<const std::string>> reliable;
  std::size_t reliable_bytes = 0;
  std::shared_ptr<const std::string> latest;
  struct Streamed {
    std::uint64_t tag;
    std::shared_ptr<const std::string> frame;
  };
  std::deque<Streamed> streamed;
  std::size_t streamed_bytes = 0;
  std::shared_ptr<const std::string> current;
  std::size_t offset = 0;
  enum class Kind { kReliable, kStream, kFrame } current_kind = Kind::kReliable;
  bool close_after_flush = false;
  Clock::time_point created;
  Clock::time_point last_rx;
  Clock::time_point last_ping;
  Clock::time_point close_deadline;

  bool has_output() const { return current || !reliable.empty() || !streamed.empty() || latest; }
};

WsServer::WsServer(Options opt, Handlers handlers) : opt_(std::move(opt)), handlers_(std::move(handlers)) {}

Result<std::unique_ptr<WsServer>> WsServer::start(Options opt, Handlers handlers) {
  if (opt.port < 0 || opt.port > 65535) return error("WebSocket port must lie in 0..65535, got " + std::to_string(opt.port));
  std::unique_ptr<WsServer> s(new WsServer(std::move(opt), std::move(handlers)));

  sockaddr_storage addr{};
  socklen_t addr_len = 0;
  int family = AF_INET;
  {
    auto* a4 = reinterpret_cast<sockaddr_in*>(&addr);
    auto* a6 = reinterpret_cast<sockaddr_in6*>(&addr);
    if (inet_pton(AF_INET, s->opt_.bind_address.c_str(), &a4->sin_addr) == 1) {
      a4->sin_family = AF_INET;
      a4->sin_port = htons(static_cast<std::uint16_t>(s->opt_.port));
      addr_len = sizeof(sockaddr_in);
    } else if (inet_pton(AF_INET6, s->opt_.bind_address.c_str(), &a6->sin6_addr) == 1) {
      family = AF_INET6;
      a6->sin6_family = AF_INET6;
      a6->sin6_port = htons(static_cast<std::uint16_t>(s->opt_.port));
      addr_len = sizeof(sockaddr_in6);
    } else {
      return error("WebSocket bind address is not a numeric IPv4/IPv6 address: " + s->opt_.bind_address);
    }
  }
  s->listen_fd_ = ::socket(family, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
  if (s->listen_fd_ < 0) return error(std::string("cannot create the WebSocket socket: ") + std::strerror(errno));
  const int one = 1;
  ::setsockopt(s->listen_fd_, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
  if (::bind(s->listen_fd_, reinterpret_cast<sockaddr*>(&addr), addr_len) != 0)
    return error("cannot bind the WebSocket server to " + s->opt_.bind_address + ":" + std::to_string(s->opt_.port) +
                 ": " + std::strerror(errno));
  if (::listen(s->listen_fd_, 16) != 0) return error(std::string("cannot listen: ") + std::strerror(errno));
  sockaddr_storage bound{};
  socklen_t bound_len = sizeof bound;
  ::getsockname(s->listen_fd_, reinterpret_cast<sockaddr*>(&bound), &bound_len);
  s->port_ = family == AF_INET ? ntohs(reinterpret_cast<sockaddr_in*>(&bound)->sin_port)
                               : ntohs(reinterpret_cast<sockaddr_in6*>(&bound)->sin6_port);
  s->wake_fd_ = ::eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
  if (s->wake_fd_ < 0) return error(std::string("cannot create an eventfd: ") + std::strerror(errno));
  s->thread_ = std::thread([p = s.get()] { p->run(); });
  return s;
}

WsServer::~WsServer() {
  stop_ = true;
  if (wake_fd_ >= 0) {
    const std::uint64_t one = 1;
    [[maybe_unused]] auto n = ::write(wake_fd_, &one, sizeof one);
  }
  if (thread_.joinable()) thread_.join();
  for (auto& c : clients_)
    if (c->fd >= 0) ::close(c->fd);
  if (listen_fd_ >= 0) ::close(listen_fd_);
  if (wake_fd_ >= 0) ::close(wake_fd_);
}

void WsServer::post(Op op) {
  {
    std::lock_guard<std::mutex> lock(ops_mutex_);
    ops_.push_back(std::move(op));
  }
  const std::uint64_t one = 1;
  [[maybe_unused]] auto n = ::write(wake_fd_, &one, sizeof one);
}

void WsServer::send(ClientId id, std::string text) {
  post(Op{Op::Kind::kSend, id, 0, shared(ws::encode_frame(ws::Opcode::kText, text))});
}
void WsServer::broadcast(std::string text) {
  post(Op{Op::Kind::kBroadcast, 0, 0, shared(ws::encode_frame(ws::Opcode::kText, text))});
}
void WsServer::publish_latest(std::string text) {
  post(Op{Op::Kind::kLatest, 0, 0, shared(ws::encode_frame(ws::Opcode::kText, text))});
}
void WsServer::stream(ClientId id, std::uint64_t tag, std::string binary) {
  post(Op{Op::Kind::kStream, id, tag, shared(ws::encode_frame(ws::Opcode::kBinary, binary))});
}
void WsServer::drop_stream(ClientId id, std::uint64_t tag) { post(Op{Op::Kind::kDropStream, id, tag, nullptr}); }

WsServer::Stats WsServer::stats() const {
  std::lock_guard<std::mutex> lock(stats_mutex_);
  return stats_;
}

WsServer::ClientStats WsServer::client_stats(ClientId id) const {
  std::lock_guard<std::mutex> lock(stats_mutex_);
  auto it = client_stats_.find(id);
  return it == client_stats_.end() ? ClientStats{} : it->second;
}

void WsServer::run() {
  std::vector<pollfd> fds;
  while (!stop_) {
    fds.clear();
    fds.push_back({listen_fd_, POLLIN, 0});
    fds.push_back({wake_fd_, POLLIN, 0});
    for (auto& c : clients_) {
      short ev = POLLIN;
      if (c->has_output() && c->state != Client::State::kHandshake) ev = static_cast<short>(ev | POLLOUT);
      if (c->state == Client::State::kHandshake && c->current) ev = static_cast<short>(ev | POLLOUT);
      fds.push_back({c->fd, ev, 0});
    }
    // 50 ms: timers (handshake, ping, close deadlines) need no finer grain.
    const int n = ::poll(fds.data(), static_cast<nfds_t>(fds.size()), 50);
    if (n < 0 && errno != EINTR) break;
    if (fds[1].revents & POLLIN) {
      std::uint64_t v = 0;
      [[maybe_unused]] auto r = ::read(wake_fd_, &v, sizeof v);
    }
    apply_ops();
    const std::size_t polled = fds.size() - 2;
    for (std::size_t i = 0; i < polled && i < clients_.size(); ++i) {
      Client& c = *clients_[i];
      const short re = fds[i + 2].revents;
      if (c.fd < 0 || re == 0) continue;
      if (re & (POLLIN | POLLHUP | POLLERR)) read_client(c);
    }
    if (fds[0].revents & POLLIN) accept_clients();
    // Write what is pending now rather than a poll turn later: frames go out
    // as soon as they are published.
    for (auto& c : clients_)
      if (c->fd >= 0 && c->has_output()) write_client(*c);

    const auto now = Clock::now();
    for (auto& c : clients_) {
      if (c->fd < 0) continue;
      if (c->state == Client::State::kHandshake && now - c->created > opt_.handshake_timeout) {
        drop_client(*c);
      } else if (c->state == Client::State::kClosing && now > c->close_deadline) {
        drop_client(*c);
      } else if (c->state == Client::State::kOpen) {
        if (now - c->last_rx > 3 * opt_.ping_interval) {
          close_client(*c, static_cast<std::uint16_t>(ws::CloseCode::kGoingAway), "no answer to pings");
        } else if (now - c->last_ping > opt_.ping_interval) {
          c->last_ping = now;
          auto ping = shared(ws::encode_frame(ws::Opcode::kPing, "rehab"));
          c->reliable_bytes += ping->size();
          c->reliable.push_back(std::move(ping));
          write_client(*c);
        }
      }
    }
    clients_.erase(std::remove_if(clients_.begin(), clients_.end(), [](const auto& c) { return c->fd < 0; }),
                   clients_.end());
  }
  // Going away: tell open clients (best effort, non-blocking).
  for (auto& c : clients_) {
    if (c->fd >= 0 && c->state == Client::State::kOpen) {
      const auto bye = ws::encode_close(ws::CloseCode::kGoingAway, "display bridge stopping");
      [[maybe_unused]] auto r = ::send(c->fd, bye.data(), bye.size(), MSG_NOSIGNAL | MSG_DONTWAIT);
    }
  }
}

void WsServer::accept_clients() {
  for (;;) {
    const int fd = ::accept4(listen_fd_, nullptr, nullptr, SOCK_NONBLOCK | SOCK_CLOEXEC);
    if (fd < 0) return;  // EAGAIN, or an error the next turn will see again
    // Connections that never finish their handshake (idle, or a flood of
    // them) are bounded, each costs a descriptor until handshake_timeout:
    // over the bound the oldest goes, so that a new client still gets in.
    Client* oldest = nullptr;
    std::size_t pending = 0;
    for (auto& k : clients_) {
      if (k->fd < 0 || k->state != Client::State::kHandshake) continue;
      ++pending;
      if (!oldest || k->created < oldest->created) oldest = k.get();
    }
    if (oldest && pending >= opt_.max_handshakes) {
      drop_client(*oldest);
      std::lock_guard<std::mutex> lock(stats_mutex_);
      ++stats_.refused;
    }
    const int one = 1;
    // Small frames must leave at once (Nagle would hold them for the ACK).
    ::setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
    if (opt_.socket_send_buffer_bytes > 0)
      ::setsockopt(fd, SOL_SOCKET, SO_SNDBUF, &opt_.socket_send_buffer_bytes, sizeof opt_.socket_send_buffer_bytes);
    auto c = std::make_unique<Client>();
    c->id = next_id_++;
    c->fd = fd;
    c->parser = ws::FrameParser(ws::FrameParser::Options{true, opt_.max_message_bytes});
    c->created = c->last_rx = c->last_ping = Clock::now();
    clients_.push_back(std::move(c));
  }
}

void WsServer::read_client(Client& c) {
  char buf[16384];
  for (;;) {
    const ssize_t n = ::recv(c.fd, buf, sizeof buf, MSG_DONTWAIT);
    if (n > 0) {
      c.last_rx = Clock::now();
      const std::string_view bytes(buf, static_cast<std::size_t>(n));
      if (c.state == Client::State::kHandshake) {
        c.head.append(bytes);
        handle_head(c);
      } else {
        c.parser.feed(bytes);
      }
      if (c.fd < 0) return;
      if (c.state != Client::State::kHandshake) handle_frames(c);
      if (c.fd < 0) return;
      continue;
    }
    if (n == 0) {
      drop_client(c);  // peer closed the TCP connection
      return;
    }
    if (errno == EAGAIN || errno == EWOULDBLOCK) return;
    if (errno == EINTR) continue;
    drop_client(c);
    return;
  }
}

void WsServer::handle_head(Client& c) {
  if (c.current) return;  // a refusal is on its way out
  const auto end = ws::find_head_end(c.head);
  auto refuse = [&](int status, std::string reason) {
    {
      std::lock_guard<std::mutex> lock(stats_mutex_);
      ++stats_.refused;
    }
    c.current = shared(ws::handshake_refusal({status, std::move(reason)}));
    c.offset = 0;
    c.current_kind = Client::Kind::kReliable;
    c.close_after_flush = true;
    c.close_deadline = Clock::now() + std::chrono::seconds(1);
    write_client(c);
  };
  if (end == std::string_view::npos) {
    if (c.head.size() > kMaxHeadBytes) refuse(400, "request head too large");
    return;
  }
  auto req = ws::parse_upgrade_request(std::string_view(c.head).substr(0, end));
  if (!req) return refuse(req.error().status, req.error().reason);
  if (req->path != opt_.path) return refuse(404, "no WebSocket endpoint at " + req->path);
  if (opt_.admit) {
    if (auto why = opt_.admit(req->host, req->origin, port_); !why.empty()) return refuse(403, why);
  }
  if (!opt_.subprotocol.empty() &&
      std::find(req->protocols.begin(), req->protocols.end(), opt_.subprotocol) == req->protocols.end())
    return refuse(400, "subprotocol " + opt_.subprotocol + " required (Sec-WebSocket-Protocol)");
  if (open_clients_.load() >= opt_.max_clients) return refuse(403, "too many clients");

  const std::string rest = c.head.substr(end);
  c.head.clear();
  c.head.shrink_to_fit();
  c.current = shared(ws::handshake_response(*req, opt_.subprotocol));
  c.offset = 0;
  c.current_kind = Client::Kind::kReliable;
  c.state = Client::State::kOpen;
  ++open_clients_;
  {
    std::lock_guard<std::mutex> lock(stats_mutex_);
    ++stats_.accepted;
    client_stats_[c.id] = {};
  }
  if (!rest.empty()) c.parser.feed(rest);
  write_client(c);
  if (c.fd >= 0 && handlers_.on_open && !guarded("open", [&] { handlers_.on_open(c.id); })) {
    count_handler_error();
    close_client(c, static_cast<std::uint16_t>(ws::CloseCode::kInternalError), "internal error");
  }
}

void WsServer::handle_frames(Client& c) {
  while (c.fd >= 0 && c.state != Client::State::kHandshake) {
    auto m = c.parser.next();
    if (!m) {
      {
        std::lock_guard<std::mutex> lock(stats_mutex_);
        ++stats_.protocol_errors;
      }
      close_client(c, static_cast<std::uint16_t>(m.error().code), m.error().reason);
      return;
    }
    if (!m->has_value()) return;
    ws::Message& msg = **m;
    switch (msg.opcode) {
      case ws::Opcode::kText:
        if (c.state == Client::State::kOpen && handlers_.on_text &&
            !guarded("text", [&] { handlers_.on_text(c.id, msg.payload); })) {
          count_handler_error();
          close_client(c, static_cast<std::uint16_t>(ws::CloseCode::kInternalError), "internal error");
          return;
        }
        break;
      case ws::Opcode::kBinary:
        close_client(c, static_cast<std::uint16_t>(ws::CloseCode::kUnsupportedData), "binary messages are not used");
        return;
      case ws::Opcode::kPing: {
        auto pong = shared(ws::encode_frame(ws::Opcode::kPong, msg.payload));
        c.reliable_bytes += pong->size();
        c.reliable.push_back(std::move(pong));
        break;
      }
      case ws::Opcode::kPong:
        break;
      case ws::Opcode::kClose:
        if (c.state == Client::State::kOpen) {
          // Echo the code (RFC 6455 5.5.1); 1005 means none was given.
          const auto code = msg.close_code == 1005 ? static_cast<std::uint16_t>(ws::CloseCode::kNormal) : msg.close_code;
          close_client(c, code, {});
        } else {
          drop_client(c);  // the answer to our close
        }
        return;
      case ws::Opcode::kContinuation:
        break;
    }
  }
}

void WsServer::close_client(Client& c, std::uint16_t code, std::string_view reason) {
  if (c.fd < 0 || c.state == Client::State::kClosing) return;
  const bool was_open = c.state == Client::State::kOpen;
  c.state = Client::State::kClosing;
  c.latest.reset();
  c.streamed.clear();
  c.streamed_bytes = 0;
  auto frame = shared(ws::encode_close(static_cast<ws::CloseCode>(code), reason));
  c.reliable_bytes += frame->size();
  c.reliable.push_back(std::move(frame));
  c.close_after_flush = true;
  c.close_deadline = Clock::now() + std::chrono::seconds(1);
  if (was_open) {
    --open_clients_;
    {
      std::lock_guard<std::mutex> lock(stats_mutex_);
      client_stats_.erase(c.id);
    }
    if (handlers_.on_close && !guarded("close", [&] { handlers_.on_close(c.id); })) count_handler_error();
  }
  write_client(c);
}

void WsServer::count_handler_error() {
  std::lock_guard<std::mutex> lock(stats_mutex_);
  ++stats_.handler_errors;
}

void WsServer::drop_client(Client& c) {
  if (c.fd < 0) return;
  ::close(c.fd);
  c.fd = -1;
  if (c.state == Client::State::kOpen) {
    --open_clients_;
    {
      std::lock_guard<std::mutex> lock(stats_mutex_);
      client_stats_.erase(c.id);
    }
    if (handlers_.on_close && !guarded("close", [&] { handlers_.on_close(c.id); })) count_handler_error();
  }
  c.state = Client::State::kClosing;
}

void WsServer::write_client(Client& c) {
  while (c.fd >= 0) {
    if (!c.current) {
      if (!c.reliable.empty()) {
        c.current = std::move(c.reliable.front());
        c.reliable.pop_front();
        c.reliable_bytes -= c.current->size();
        c.current_kind = Client::Kind::kReliable;
      } else if (!c.streamed.empty()) {
        c.current = std::move(c.streamed.front().frame);
        c.streamed.pop_front();
        c.streamed_bytes -= c.current->size();
        c.current_kind = Client::Kind::kStream;
      } else if (c.latest) {
        c.current = std::move(c.latest);
        c.latest.reset();
        c.current_kind = Client::Kind::kFrame;
      } else {
        break;
      }
      c.offset = 0;
    }
    const ssize_t n = ::send(c.fd, c.current->data() + c.offset, c.current->size() - c.offset,
                             MSG_NOSIGNAL | MSG_DONTWAIT);
    if (n < 0) {
      if (errno == EAGAIN || errno == EWOULDBLOCK) return;
      if (errno == EINTR) continue;
      drop_client(c);
      return;
    }
    c.offset += static_cast<std::size_t>(n);
    if (c.offset < c.current->size()) return;  // the socket is full; POLLOUT resumes
    {
      std::lock_guard<std::mutex> lock(stats_mutex_);
      switch (c.current_kind) {
        case Client::Kind::kFrame: ++stats_.frames_sent; break;
        case Client::Kind::kReliable: ++stats_.reliable_sent; break;
        case Client::Kind::kStream:
          ++stats_.stream_sent;
          if (auto it = client_stats_.find(c.id); it != client_stats_.end()) ++it->second.stream_sent;
          break;
      }
    }
    c.current.reset();
  }
  if (c.fd >= 0 && c.close_after_flush && !c.has_output()) {
    ::shutdown(c.fd, SHUT_WR);
    // Wait (until close_deadline) for the peer's close; a refused handshake just ends.
    if (c.state == Client::State::kHandshake) drop_client(c);
  }
}

void WsServer::apply_ops() {
  std::vector<Op> ops;
  {
    std::lock_guard<std::mutex> lock(ops_mutex_);
    ops.swap(ops_);
  }
  for (auto& op : ops) {
    for (auto& c : clients_) {
      if (c->fd < 0 || c->state != Client::State::kOpen) continue;
      if ((op.kind == Op::Kind::kSend || op.kind == Op::Kind::kStream || op.kind == Op::Kind::kDropStream) &&
          c->id != op.id)
        continue;
      if (op.kind == Op::Kind::kStream) {
        c->streamed_bytes += op.frame->size();
        c->streamed.push_back({op.tag, op.frame});
        std::uint64_t dropped = 0;
        while (c->streamed.size() > 1 && (c->streamed.size() > opt_.max_stream_messages ||
                                          c->streamed_bytes > opt_.max_stream_bytes)) {
          c->streamed_bytes -= c->streamed.front().frame->size();
          c->streamed.pop_front();
          ++dropped;
        }
        if (dropped > 0) {
          std::lock_guard<std::mutex> lock(stats_mutex_);
          stats_.stream_dropped += dropped;
          if (auto it = client_stats_.find(c->id); it != client_stats_.end()) it->second.stream_dropped += dropped;
        }
        continue;
      }
      if (op.kind == Op::Kind::kDropStream) {
        for (auto it = c->streamed.begin(); it != c->streamed.end();) {
          if (it->tag == op.tag) {
            c->streamed_bytes -= it->frame->size();
            it = c->streamed.erase(it);
          } else {
            ++it;
          }
        }
        continue;
      }
      if (op.kind == Op::Kind::kLatest) {
        if (c->latest) {
          std::lock_guard<std::mutex> lock(stats_mutex_);
          ++stats_.frames_replaced;
        }
        c->latest = op.frame;
        continue;
      }
      c->reliable_bytes += op.frame->size();
      c->reliable.push_back(op.frame);
      if (c->reliable_bytes > opt_.max_queued_bytes) {
        {
          std::lock_guard<std::mutex> lock(stats_mutex_);
          ++stats_.dropped_slow;
        }
        drop_client(*c);
      }
    }
  }
}

}  // namespace rehab::display
