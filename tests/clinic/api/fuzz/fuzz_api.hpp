#pragma once
// Fuzz entry point of the clinic's HTTP API router (built with REHAB_FUZZ as
// fuzz_clinic_api, replayed by test_clinic_api_corpus in every build): raw
// HTTP request bytes, split by a small harness the way the HTTP server
// hands them over, into ApiRouter::handle() over a ClinicCore on a SQLite
// file in a temporary directory (no sockets, no DDS).
//
// Input: "METHOD TARGET[ HTTP/1.1]\r\n", header lines up to a blank line,
// then the body. The target's path and query are percent-decoded (as
// cpp-httplib does). Headers used: Content-Type, Authorization ("$TOKEN" in
// it becomes an admin session's token); a request without Authorization
// goes to a local-console router (acts as admin without a token) so every
// endpoint is reachable. The store starts with an admin, patient P-1 and
// devices ulrr-1 and spindle-1, and keeps what requests add.
//
// Invariants: handle() returns (never throws), the status is in 100..599,
// the body is valid JSON.
#include <unistd.h>

#include <cctype>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <memory>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

#include "clinic/prescription/sqlite_store.hpp"
#include "clinic/api/api.hpp"
#include "tests/support/fuzz_check.hpp"

namespace rehab::clinic::fuzz {

class Fixture {
 public:
  Fixture() {
    dir_ = std::filesystem::temp_directory_path() / ("rehab-fuzz-api-" + std::to_string(::getpid()));
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
    auto store = rx::SqliteClinicStore::open((dir_ / "clinic.db").string());
    REHAB_FUZZ_CHECK(store.has_value(), "cannot open the fuzz store");
    CoreOptions o;
    o.hash_cost = HashCost::kMinimum;
    core_ = std::make_unique<ClinicCore>(std::move(*store), o);
    Principal local;
    local.local_user = "fuzz";
    local_ = std::make_unique<ApiRouter>(*core_, local);
    remote_ = std::make_unique<ApiRouter>(*core_);
    REHAB_FUZZ_CHECK(core_->auth().bootstrap_admin("admin", "Admin", "fuzz admin password").has_value(), "no admin");
    relogin();
    post("/api/patients", R"({"id": "P-1", "alias": "fuzz"})");
    post("/api/devices", R"({"id": "ulrr-1", "model": "ulrr"})");
    post("/api/devices", R"({"id": "spindle-1", "model": "spindle"})");
  }
  ~Fixture() {
    local_.reset();
    remote_.reset();
    core_.reset();
    std::error_code ec;
    std::filesystem::remove_all(dir_, ec);
  }
  Fixture(const Fixture&) = delete;
  Fixture& operator=(const Fixture&) = delete;

  // A request may log the admin out or change the password: log in again if
  // the token no longer works (and keep the old one when that fails).
  void relogin() {
    if (!token_.empty() && core_->auth().authenticate(token_)) return;
    if (auto r = core_->auth().login("admin", "fuzz admin password", "fuzz")) token_ = r->token;
  }
  ApiRouter& router(bool remote) { return remote ? *remote_ : *local_; }
  const std::string& token() const { return token_; }

 private:
  void post(const std::string& path, const std::string& body) {
    HttpRequest r;
    r.method = "POST";
    r.path = path;
    r.body = body;
    r.content_type = "application/json";
    r.remote = "fuzz";
    REHAB_FUZZ_CHECK(local_->handle(r).status / 100 == 2, "fixture request failed");
  }

  std::filesystem::path dir_;
  std::unique_ptr<ClinicCore> core_;
  std::unique_ptr<ApiRouter> local_, remote_;
  std::string token_;
};

inline Fixture& fixture() {
  static Fixture f;
  return f;
}

// %XX escapes; in a query also "+" for a space (as cpp-httplib decodes).
inline std::string percent_decode(std::string_view s, bool query = false) {
  auto hex = [](char c) -> int {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
  };
  std::string out;
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (s[i] == '%' && i + 2 < s.size() && hex(s[i + 1]) >= 0 && hex(s[i + 2]) >= 0) {
      out.push_back(static_cast<char>(hex(s[i + 1]) * 16 + hex(s[i + 2])));
      i += 2;
    } else {
      out.push_back(query && s[i] == '+' ? ' ' : s[i]);
    }
  }
  return out;
}

// Splits raw request bytes; false when there is no request line.
inline bool split_request(std::string_view raw, HttpRequest& r, bool& has_authorization) {
  auto next_line = [&raw]() -> std::string_view {
    const auto e = raw.find('\n');
    std::string_view line = raw.substr(0, e);
    raw.remove_prefix(e == std::string_view::npos ? raw.size() : e + 1);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    return line;
  };
  const std::string_view first = next_line();
  const auto sp = first.find(' ');
  if (sp == std::string_view::npos || sp == 0) return false;
  r.method = std::string(first.substr(0, sp));
  std::string_view target = first.substr(sp + 1);
  if (const auto v = target.rfind(" HTTP/"); v != std::string_view::npos) target = target.substr(0, v);
  const auto q = target.find('?');
  r.path = percent_decode(target.substr(0, q));
  if (q != std::string_view::npos) {
    std::string_view query = target.substr(q + 1);
    while (!query.empty()) {
      const auto amp = query.find('&');
      const std::string_view kv = query.substr(0, amp);
      const auto eq = kv.find('=');
      r.query.emplace(percent_decode(kv.substr(0, eq), true),
                      eq == std::string_view::npos ? std::string() : percent_decode(kv.substr(eq + 1), true));
      query.remove_prefix(amp == std::string_view::npos ? query.size() : amp + 1);
    }
  }
  has_authorization = false;
  while (!raw.empty()) {
    const std::string_view h = next_line();
    if (h.empty()) break;
    const auto colon = h.find(':');
    if (colon == std::string_view::npos) continue;
    std::string name(h.substr(0, colon));
    for (auto& c : name) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    std::string_view value = h.substr(colon + 1);
    while (!value.empty() && value.front() == ' ') value.remove_prefix(1);
    if (name == "content-type") r.content_type = std::string(value);
    if (name == "authorization") {
      has_authorization = true;
      r.authorization = std::string(value);
    }
  }
  r.body = std::string(raw);
  r.remote = "fuzz";
  return true;
}

inline void fuzz_api(const std::uint8_t* data, std::size_t size) {
  Fixture& f = fixture();
  HttpRequest req;
  bool remote = false;
  if (!split_request(std::string_view(reinterpret_cast<const char*>(data), size), req, remote)) return;
  if (const auto t = req.authorization.find("$TOKEN"); t != std::string::npos) req.authorization.replace(t, 6, f.token());
  HttpResponse resp;
  try {
    resp = f.router(remote).handle(req);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "ApiRouter::handle threw: %s\n", e.what());
    REHAB_FUZZ_CHECK(false, "ApiRouter::handle threw");
  }
  REHAB_FUZZ_CHECK(resp.status >= 100 && resp.status <= 599, "a status outside 100..599");
  if (!nlohmann::json::accept(resp.body)) {
    std::fprintf(stderr, "status %d, body: %.300s\n", resp.status, resp.body.c_str());
    REHAB_FUZZ_CHECK(false, "a response body that is not JSON");
  }
  if (remote) f.relogin();
}

}  // namespace rehab::clinic::fuzz
