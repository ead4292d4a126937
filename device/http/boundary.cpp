#include "device/http/boundary.hpp"

#include "device/core/utf8.hpp"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <system_error>

namespace rehab::http {

namespace {

std::string lower(std::string_view s) {
  std::string out(s);
  for (auto& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  return s;
}

bool is_loopback_address(std::string_view a) {
  return a == "localhost" || a == "::1" || a.rfind("127.", 0) == 0;
}

bool is_wildcard_address(std::string_view a) { return a == "0.0.0.0" || a == "::" || a.empty(); }

// Splits "host", "host:port", "[v6]" or "[v6]:port"; port -1 when absent.
// False for anything else (a bare IPv6 address, a bad port, an empty host).
bool split_host(std::string_view s, std::string& host, int& port) {
  port = -1;
  std::string_view h = s;
  std::string_view p;
  if (!s.empty() && s.front() == '[') {
    const auto close = s.find(']');
    if (close == std::string_view::npos) return false;
    h = s.substr(1, close - 1);
    const std::string_view rest = s.substr(close + 1);
    if (!rest.empty()) {
      if (rest.front() != ':') return false;
      p = rest.substr(1);
      if (p.empty()) return false;
    }
  } else {
    const auto colon = s.find(':');
    if (colon != std::string_view::npos) {
      if (s.find(':', colon + 1) != std::string_view::npos) return false;  // IPv6 needs brackets
      h = s.substr(0, colon);
      p = s.substr(colon + 1);
      if (p.empty()) return false;
    }
  }
  if (h.empty()) return false;
  for (const char c : h) {
    const auto u = static_cast<unsigned char>(c);
    if (!(std::isalnum(u) || c == '.' || c == '-' || c == '_' || c == ':')) return false;
  }
  if (!p.empty()) {
    int v = 0;
    const auto [end, ec] = std::from_chars(p.data(), p.data() + p.size(), v);
    if (ec != std::errc() || end != p.data() + p.size() || v < 0 || v > 65535) return false;
    port = v;
  }
  host = lower(h);
  return true;
}

std::string with_port(const std::string& host, int port) {
  const std::string h = host.find(':') != std::string::npos ? "[" + host + "]" : host;
  return port < 0 ? h : h + ":" + std::to_string(port);
}

}  // namespace

namespace {

using nlohmann::json;

// Whether every string and key of j is UTF-8 (the common case: dump as is).
// Recursion as deep as dump()'s own.
bool all_utf8(const json& j) {
  if (j.is_string()) return utf8::valid(j.get_ref<const std::string&>());
  if (j.is_object()) {
    for (auto it = j.begin(); it != j.end(); ++it)
      if (!utf8::valid(it.key()) || !all_utf8(it.value())) return false;
  } else if (j.is_array()) {
    for (const auto& e : j)
      if (!all_utf8(e)) return false;
  }
  return true;
}

// j with every string and key sanitised (U+FFFD for each ill-formed subpart).
json sanitized(const json& j) {
  if (j.is_string()) return utf8::sanitize(j.get_ref<const std::string&>(), utf8::kReplacementCharacter);
  if (j.is_object()) {
    json o = json::object();
    for (auto it = j.begin(); it != j.end(); ++it)
      o[utf8::sanitize(it.key(), utf8::kReplacementCharacter)] = sanitized(it.value());
    return o;
  }
  if (j.is_array()) {
    json a = json::array();
    for (const auto& e : j) a.push_back(sanitized(e));
    return a;
  }
  return j;
}

}  // namespace

std::string json_text(const nlohmann::json& j) {
  if (all_utf8(j)) return j.dump();
  return sanitized(j).dump();
}

bool is_json_media_type(std::string_view content_type) {
  std::string_view rest = content_type;
  const auto semi = rest.find(';');
  const std::string type = lower(trim(rest.substr(0, semi)));
  if (type != "application/json") return false;
  if (semi == std::string_view::npos) return true;
  rest = rest.substr(semi + 1);
  if (rest.find(';') != std::string_view::npos) return false;  // one parameter at most
  const auto eq = rest.find('=');
  if (eq == std::string_view::npos) return false;
  if (lower(trim(rest.substr(0, eq))) != "charset") return false;
  std::string_view value = trim(rest.substr(eq + 1));
  if (value.size() >= 2 && value.front() == '"' && value.back() == '"') value = value.substr(1, value.size() - 2);
  return lower(value) == "utf-8";
}

std::string check_host_name(std::string_view name) {
  std::string host;
  int port = -1;
  if (!split_host(name, host, port))
    return "\"" + std::string(name) + "\" is not a host name, an IP address or [IPv6], with an optional :port";
  return {};
}

HostAllowList::HostAllowList(const std::string& listen_address, int port, std::vector<std::string> names) {
  if (!is_wildcard_address(listen_address)) entries_.push_back({lower(listen_address), port});
  // A wildcard address listens on loopback too; those names are no one else's.
  if (is_loopback_address(listen_address) || is_wildcard_address(listen_address))
    for (const char* h : {"localhost", "127.0.0.1", "::1"})
      if (lower(listen_address) != h) entries_.push_back({h, port});
  for (const auto& n : names) {
    Entry e;
    if (split_host(n, e.host, e.port)) entries_.push_back(std::move(e));
  }
}

bool HostAllowList::allows(std::string_view host_header) const {
  std::string host;
  int port = -1;
  if (!split_host(trim(host_header), host, port)) return false;
  const int effective = port < 0 ? 80 : port;
  return std::any_of(entries_.begin(), entries_.end(),
                     [&](const Entry& e) { return e.host == host && (e.port < 0 || e.port == effective); });
}

std::string HostAllowList::describe() const {
  std::string out;
  for (const auto& e : entries_) out += (out.empty() ? "" : ", ") + with_port(e.host, e.port);
  return out.empty() ? "(none)" : out;
}

StaticFile resolve_static_file(const std::filesystem::path& root, std::string_view target, std::string_view path) {
  StaticFile out;
  auto refuse = [&](const char* why) {
    out.status = 400;
    out.reason = why;
    return out;
  };
  const std::string raw = lower(target.substr(0, target.find('?')));
  for (const char* enc : {"%2f", "%5c", "%00"})
    if (raw.find(enc) != std::string::npos) return refuse("encoded separators or NUL in the path");
  if (raw.find('\\') != std::string::npos) return refuse("backslash in the path");
  if (path.empty() || path.front() != '/') return refuse("the path must start with /");
  for (const char c : path)
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f || c == '\\') return refuse("control character or backslash in the path");
  std::string_view rel = path.substr(1);
  if (rel.empty()) rel = "index.html";
  std::size_t i = 0;
  while (i <= rel.size()) {
    const std::size_t j = std::min(rel.find('/', i), rel.size());
    const std::string_view seg = rel.substr(i, j - i);
    if (seg.empty() || seg == "." || seg == "..") return refuse("empty, . or .. segment in the path");
    i = j + 1;
  }
  std::error_code ec;
  const std::filesystem::path file = std::filesystem::canonical(root / std::filesystem::path(rel), ec);
  out.reason = "no such file";
  if (ec) return out;
  // Strictly under root, component by component (a prefix of the string is not enough: /web-old).
  const auto [r, f] = std::mismatch(root.begin(), root.end(), file.begin(), file.end());
  if (r != root.end() || f == file.end()) return out;
  if (!std::filesystem::is_regular_file(file, ec)) return out;
  out.status = 200;
  out.file = file;
  out.reason.clear();
  return out;
}

std::string session_cookie(std::string_view set_cookie, bool tls) {
  std::string out(trim(set_cookie));
  // The attribute names present, compared without case ("; secure", "; SameSite=Lax").
  std::vector<std::string> names;
  for (std::size_t i = out.find(';'); i != std::string::npos; i = out.find(';', i + 1)) {
    const std::size_t end = std::min(out.find(';', i + 1), out.size());
    const std::string_view attr = trim(std::string_view(out).substr(i + 1, end - i - 1));
    names.push_back(lower(trim(attr.substr(0, attr.find('=')))));
  }
  auto has = [&](const char* n) { return std::find(names.begin(), names.end(), std::string(n)) != names.end(); };
  if (tls && !has("secure")) out += "; Secure";
  if (!has("httponly")) out += "; HttpOnly";
  if (!has("samesite")) out += "; SameSite=Strict";
  return out;
}

}  // namespace rehab::http
