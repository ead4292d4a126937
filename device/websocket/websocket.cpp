#include "device/websocket/websocket.hpp"

#include "device/core/utf8.hpp"

#include <algorithm>
#include <array>
#include <cctype>
#include <cstring>

#include <openssl/evp.h>
#include <openssl/sha.h>

namespace rehab::display::ws {

namespace {

constexpr std::string_view kGuid = "258EAFA5-E914-47DA-95CA-C5AB0DC85B11";

std::string lower(std::string_view s) {
  std::string out(s);
  std::transform(out.begin(), out.end(), out.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return out;
}

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  return s;
}

bool has_token(std::string_view list, std::string_view token) {
  while (!list.empty()) {
    const auto comma = list.find(',');
    const auto item = trim(list.substr(0, comma));
    if (lower(item) == token) return true;
    if (comma == std::string_view::npos) break;
    list.remove_prefix(comma + 1);
  }
  return false;
}

bool is_base64_char(char c) {
  return std::isalnum(static_cast<unsigned char>(c)) != 0 || c == '+' || c == '/';
}

tl::unexpected<HandshakeError> refuse(int status, std::string reason) {
  return tl::unexpected<HandshakeError>(HandshakeError{status, std::move(reason)});
}

const char* status_text(int status) {
  switch (status) {
    case 400: return "Bad Request";
    case 403: return "Forbidden";
    case 404: return "Not Found";
    case 405: return "Method Not Allowed";
    case 426: return "Upgrade Required";
    default: return "Error";
  }
}

void put_header(std::string& out, Opcode op, std::size_t n, bool masked) {
  out.push_back(static_cast<char>(0x80U | static_cast<unsigned>(op)));
  const unsigned mask_bit = masked ? 0x80U : 0U;
  if (n < 126) {
    out.push_back(static_cast<char>(mask_bit | static_cast<unsigned>(n)));
  } else if (n <= 0xFFFF) {
    out.push_back(static_cast<char>(mask_bit | 126U));
    out.push_back(static_cast<char>((n >> 8) & 0xFFU));
    out.push_back(static_cast<char>(n & 0xFFU));
  } else {
    out.push_back(static_cast<char>(mask_bit | 127U));
    const auto n64 = static_cast<std::uint64_t>(n);
    for (int shift = 56; shift >= 0; shift -= 8) out.push_back(static_cast<char>((n64 >> shift) & 0xFFU));
  }
}

}  // namespace

std::string accept_key(std::string_view client_key) {
  std::string input(client_key);
  input.append(kGuid);
  std::array<unsigned char, SHA_DIGEST_LENGTH> digest{};
  unsigned int len = 0;
  EVP_Digest(input.data(), input.size(), digest.data(), &len, EVP_sha1(), nullptr);
  std::array<unsigned char, 4 * ((SHA_DIGEST_LENGTH + 2) / 3) + 1> b64{};
  const int n = EVP_EncodeBlock(b64.data(), digest.data(), static_cast<int>(len));
  return std::string(reinterpret_cast<const char*>(b64.data()), static_cast<std::size_t>(n));
}

std::size_t find_head_end(std::string_view buf) {
  const auto p = buf.find("\r\n\r\n");
  return p == std::string_view::npos ? p : p + 4;
}

Expected<UpgradeRequest, HandshakeError> parse_upgrade_request(std::string_view head) {
  const auto line_end = head.find("\r\n");
  if (line_end == std::string_view::npos) return refuse(400, "request line is not terminated");
  const std::string_view line = head.substr(0, line_end);
  const auto sp1 = line.find(' ');
  const auto sp2 = line.rfind(' ');
  if (sp1 == std::string_view::npos || sp2 == sp1) return refuse(400, "malformed request line");
  const auto method = line.substr(0, sp1);
  const auto target = line.substr(sp1 + 1, sp2 - sp1 - 1);
  const auto version = line.substr(sp2 + 1);
  if (method != "GET") return refuse(405, "method must be GET, got " + std::string(method));
  if (version != "HTTP/1.1") return refuse(400, "HTTP/1.1 required, got " + std::string(version));
  if (target.empty() || target.front() != '/') return refuse(400, "request target must be a path");

  UpgradeRequest req;
  req.path = std::string(target.substr(0, target.find('?')));
  std::string upgrade, connection, ws_version;
  bool have_key = false;
  std::string_view rest = head.substr(line_end + 2);
  while (!rest.empty()) {
    const auto e = rest.find("\r\n");
    const auto h = rest.substr(0, e);
    if (e == std::string_view::npos) break;
    rest.remove_prefix(e + 2);
    if (h.empty()) break;
    const auto colon = h.find(':');
    if (colon == std::string_view::npos || colon == 0) return refuse(400, "malformed header line");
    const auto name = lower(h.substr(0, colon));
    const auto value = trim(h.substr(colon + 1));
    if (name == "host") req.host = std::string(value);
    else if (name == "origin") req.origin = std::string(value);
    else if (name == "upgrade") upgrade = lower(value);
    else if (name == "connection") connection = std::string(value);
    else if (name == "sec-websocket-version") ws_version = std::string(value);
    else if (name == "sec-websocket-protocol") {
      // A comma-separated list; the header may also be repeated.
      std::string_view list = value;
      while (!list.empty()) {
        const auto comma = list.find(',');
        const auto item = trim(list.substr(0, comma));
        if (!item.empty() && req.protocols.size() < 16) req.protocols.emplace_back(item);
        if (comma == std::string_view::npos) break;
        list.remove_prefix(comma + 1);
      }
    }
    else if (name == "sec-websocket-key") {
      req.key = std::string(value);
      have_key = true;
    }
  }
  if (req.host.empty()) return refuse(400, "Host header missing");
  if (upgrade != "websocket") return refuse(426, "Upgrade: websocket required");
  if (!has_token(connection, "upgrade")) return refuse(400, "Connection: Upgrade required");
  if (ws_version != "13") return refuse(426, "Sec-WebSocket-Version 13 required");
  // The key is base64 of 16 random bytes: 22 characters and "==".
  if (!have_key || req.key.size() != 24 || req.key.compare(22, 2, "==") != 0 ||
      !std::all_of(req.key.begin(), req.key.begin() + 22, is_base64_char))
    return refuse(400, "Sec-WebSocket-Key must be base64 of 16 bytes");
  return req;
}

std::string handshake_response(const UpgradeRequest& req, std::string_view protocol) {
  std::string out =
      "HTTP/1.1 101 Switching Protocols\r\n"
      "Upgrade: websocket\r\n"
      "Connection: Upgrade\r\n"
      "Sec-WebSocket-Accept: ";
  out += accept_key(req.key);
  out += "\r\n";
  if (!protocol.empty()) {
    out += "Sec-WebSocket-Protocol: ";
    out += protocol;
    out += "\r\n";
  }
  out += "\r\n";
  return out;
}

std::string handshake_refusal(const HandshakeError& e) {
  std::string body = e.reason + "\n";
  std::string out = "HTTP/1.1 " + std::to_string(e.status) + " " + status_text(e.status) + "\r\n";
  if (e.status == 426) out += "Sec-WebSocket-Version: 13\r\n";
  out += "Content-Type: text/plain; charset=utf-8\r\nConnection: close\r\nContent-Length: " +
         std::to_string(body.size()) + "\r\n\r\n" + body;
  return out;
}

std::string encode_frame(Opcode op, std::string_view payload, std::optional<std::uint32_t> mask) {
  std::string out;
  out.reserve(payload.size() + 14);
  put_header(out, op, payload.size(), mask.has_value());
  if (!mask) {
    out.append(payload);
    return out;
  }
  std::array<unsigned char, 4> key{};
  for (std::size_t i = 0; i < 4; ++i) key[i] = static_cast<unsigned char>((*mask >> (24 - 8 * i)) & 0xFFU);
  for (unsigned char k : key) out.push_back(static_cast<char>(k));
  for (std::size_t i = 0; i < payload.size(); ++i)
    out.push_back(static_cast<char>(static_cast<unsigned char>(payload[i]) ^ key[i % 4]));
  return out;
}

std::string encode_close(CloseCode code, std::string_view reason, std::optional<std::uint32_t> mask) {
  std::string payload;
  const auto c = static_cast<std::uint16_t>(code);
  payload.push_back(static_cast<char>(c >> 8));
  payload.push_back(static_cast<char>(c & 0xFFU));
  // Cut at a character boundary: a control payload is at most 125 bytes.
  std::size_t n = std::min<std::size_t>(reason.size(), 123);
  while (n > 0 && n < reason.size() && (static_cast<unsigned char>(reason[n]) & 0xC0U) == 0x80U) --n;
  payload.append(reason.substr(0, n));
  return encode_frame(Opcode::kClose, payload, mask);
}

bool valid_utf8(std::string_view s) { return utf8::valid(s); }

Expected<std::optional<Message>, ProtocolError> FrameParser::next() {
  auto fail_with = [this](CloseCode code, std::string reason) {
    failed_ = ProtocolError{code, std::move(reason)};
    return tl::unexpected<ProtocolError>(*failed_);
  };
  if (failed_) return tl::unexpected<ProtocolError>(*failed_);
  for (;;) {
    const std::size_t avail = buf_.size() - pos_;
    if (avail < 2) break;
    const auto* p = reinterpret_cast<const unsigned char*>(buf_.data() + pos_);
    const bool fin = (p[0] & 0x80U) != 0;
    if ((p[0] & 0x70U) != 0) return fail_with(CloseCode::kProtocolError, "reserved bits set (no extension was negotiated)");
    const auto op_raw = static_cast<unsigned>(p[0] & 0x0FU);
    const bool masked = (p[1] & 0x80U) != 0;
    std::uint64_t len = p[1] & 0x7FU;
    std::size_t header = 2;
    if (len == 126) {
      if (avail < 4) break;
      len = (static_cast<std::uint64_t>(p[2]) << 8) | p[3];
      header = 4;
    } else if (len == 127) {
      if (avail < 10) break;
      len = 0;
      for (int i = 0; i < 8; ++i) len = (len << 8) | p[2 + i];
      if ((len >> 63) != 0) return fail_with(CloseCode::kProtocolError, "payload length has the top bit set");
      header = 10;
    }
    const bool control = (op_raw & 0x8U) != 0;
    if (op_raw != 0x0 && op_raw != 0x1 && op_raw != 0x2 && op_raw != 0x8 && op_raw != 0x9 && op_raw != 0xA)
      return fail_with(CloseCode::kProtocolError, "unknown opcode " + std::to_string(op_raw));
    if (control && (!fin || len > 125))
      return fail_with(CloseCode::kProtocolError, "control frame fragmented or longer than 125 bytes");
    if (opt_.require_mask && !masked) return fail_with(CloseCode::kProtocolError, "client frame not masked");
    const std::size_t so_far = in_message_ && !control ? message_.size() : 0;
    if (len > opt_.max_message_bytes || so_far + len > opt_.max_message_bytes)
      return fail_with(CloseCode::kMessageTooBig,
                       "message longer than " + std::to_string(opt_.max_message_bytes) + " bytes");
    if (masked) header += 4;
    if (avail < header + len) break;

    std::array<unsigned char, 4> key{};
    if (masked) std::memcpy(key.data(), p + header - 4, 4);
    std::string payload(reinterpret_cast<const char*>(p + header), static_cast<std::size_t>(len));
    if (masked)
      for (std::size_t i = 0; i < payload.size(); ++i)
        payload[i] = static_cast<char>(static_cast<unsigned char>(payload[i]) ^ key[i % 4]);
    pos_ += header + static_cast<std::size_t>(len);
    // Compact once the consumed prefix dominates the buffer.
    if (pos_ > 4096 && pos_ * 2 > buf_.size()) {
      buf_.erase(0, pos_);
      pos_ = 0;
    }

    const auto op = static_cast<Opcode>(op_raw);
    if (control) {
      Message m;
      m.opcode = op;
      if (op == Opcode::kClose) {
        if (payload.size() == 1) return fail_with(CloseCode::kProtocolError, "close payload of 1 byte");
        if (payload.size() >= 2) {
          m.close_code = static_cast<std::uint16_t>((static_cast<unsigned char>(payload[0]) << 8) |
                                                    static_cast<unsigned char>(payload[1]));
          m.payload = payload.substr(2);
          if (!valid_utf8(m.payload)) return fail_with(CloseCode::kInvalidPayload, "close reason is not UTF-8");
        } else {
          m.close_code = 1005;
        }
      } else {
        m.payload = std::move(payload);
      }
      return std::optional<Message>(std::move(m));
    }
    if (op == Opcode::kContinuation) {
      if (!in_message_) return fail_with(CloseCode::kProtocolError, "continuation frame outside a message");
      message_ += payload;
    } else {
      if (in_message_) return fail_with(CloseCode::kProtocolError, "new data frame inside a fragmented message");
      in_message_ = true;
      message_op_ = op;
      message_ = std::move(payload);
    }
    if (!fin) continue;
    in_message_ = false;
    Message m;
    m.opcode = message_op_;
    m.payload = std::move(message_);
    message_.clear();
    if (m.opcode == Opcode::kText && !valid_utf8(m.payload))
      return fail_with(CloseCode::kInvalidPayload, "text message is not valid UTF-8");
    return std::optional<Message>(std::move(m));
  }
  return std::optional<Message>();
}

}  // namespace rehab::display::ws
