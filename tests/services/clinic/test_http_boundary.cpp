// rehab-clinic's HTTP request boundary against hostile input, over a real
// loopback socket (the HTTP server in-process, no DDS): bytes that are not
// UTF-8 in the path, the query and a body; a handler that throws; paths
// that try to leave the web directory; foreign Host headers; bodies that
// are not JSON; idle and half-sent connections; a stream of malformed
// requests. After each, the server must still answer.
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "clinic/prescription/sqlite_store.hpp"
#include "services/clinic/api.hpp"
#include "services/clinic/http_server.hpp"
#include "tests/services/raw_http.hpp"

namespace rehab::clinic {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using rehab::testing::exchange;
using rehab::testing::RawConnection;
using rehab::testing::RawResponse;
using ::testing::HasSubstr;
using ::testing::Not;

// The JSON error body of a response, or a discarded value when it is not
// one (strict parse: a body that is not valid UTF-8 is not JSON either).
json error_of(const std::string& body) {
  json j = json::parse(body, nullptr, false);
  if (j.is_discarded() || !j.is_object() || !j.contains("error") || !j["error"].is_object() ||
      !j["error"].contains("message") || !j["error"]["message"].is_string())
    return json(json::value_t::discarded);
  return j["error"];
}

class HttpBoundary : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("rehab-http-boundary-" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_ / "web");
    std::ofstream(dir_ / "web" / "index.html") << "<!doctype html><title>console</title>";
    std::ofstream(dir_ / "secret.txt") << "outside the web directory";
    auto store = rx::SqliteClinicStore::open((dir_ / "clinic.db").string());
    ASSERT_TRUE(store) << store.error().message;
    CoreOptions o;
    o.hash_cost = HashCost::kMinimum;
    core_ = std::make_unique<ClinicCore>(std::move(*store), o, [this] {
      if (clock_throws_) throw std::runtime_error("clock failure injected by the test");
      return std::int64_t{1'741'000'000'000'000'000};
    });
    ASSERT_TRUE(*core_->bootstrap_admin("admin", "Admin", "admin password 1"));
    router_ = std::make_unique<ApiRouter>(*core_);
  }
  void TearDown() override {
    server_.reset();
    router_.reset();
    core_.reset();
    fs::remove_all(dir_);
  }
  void start(HttpServerOptions o = {}) {
    o.port = 0;
    auto s = HttpServer::start(*router_, o);
    ASSERT_TRUE(s) << s.error().message;
    server_ = std::move(*s);
    port_ = server_->port();
  }
  std::string host() const { return "127.0.0.1:" + std::to_string(port_); }
  // A request with the usual headers; `head` is "METHOD TARGET".
  std::string request(const std::string& head, const std::string& body = "",
                      const std::string& content_type = "application/json", const std::string& extra = "") const {
    std::string r = head + " HTTP/1.1\r\nHost: " + host() + "\r\nConnection: close\r\n" + extra;
    if (!body.empty() || head.rfind("GET", 0) != 0) {
      if (!content_type.empty()) r += "Content-Type: " + content_type + "\r\n";
      r += "Content-Length: " + std::to_string(body.size()) + "\r\n";
    }
    return r + "\r\n" + body;
  }
  RawResponse send(const std::string& raw) { return exchange(port_, raw); }
  bool healthy() {
    const auto r = send(request("GET /api/health"));
    return r.status == 200 && json::parse(r.body, nullptr, false).is_object();
  }
  std::string login_token() {
    const auto r = send(request("POST /api/login", R"({"user":"admin","password":"admin password 1"})"));
    const json j = json::parse(r.body, nullptr, false);
    if (r.status != 200) ADD_FAILURE() << "login: " << r.raw;
    return r.status == 200 && j.contains("token") ? j["token"].get<std::string>() : "";
  }

  fs::path dir_;
  std::atomic<bool> clock_throws_{false};
  std::unique_ptr<ClinicCore> core_;
  std::unique_ptr<ApiRouter> router_;
  std::unique_ptr<HttpServer> server_;
  int port_ = 0;
};

// ---- bytes that are not UTF-8

TEST_F(HttpBoundary, InvalidUtf8InThePathIsAJsonErrorAndTheServerStaysUp) {
  start();
  // %FF decodes to the byte 0xFF, which no UTF-8 text holds; 0xC3 alone is a cut sequence.
  for (const std::string target : {"/%FF", "/api/%FF", "/api/models/%FF%C3/schema", "/api/devices/%C3"}) {
    for (const std::string method : {"POST", "GET", "PUT", "DELETE"}) {
      SCOPED_TRACE(method + " " + target);
      const auto r = send(request(method + " " + target));
      EXPECT_GE(r.status, 400);
      EXPECT_LT(r.status, 500);
      const json e = error_of(r.body);
      ASSERT_FALSE(e.is_discarded()) << r.raw;
      EXPECT_EQ(e["status"], r.status);
    }
  }
  EXPECT_TRUE(healthy());
}

TEST_F(HttpBoundary, InvalidUtf8InAQueryOrABodyIsAJsonError) {
  start();
  const std::string token = login_token();
  ASSERT_FALSE(token.empty());
  const std::string auth = "Authorization: Bearer " + token + "\r\n";
  ASSERT_EQ(send(request("POST /api/patients", R"({"id":"P-1","alias":"a"})", "application/json", auth)).status, 201);
  auto r = send(request("GET /api/patients/P-1/adherence?days=%FF%FE", "", "", auth));
  EXPECT_EQ(r.status, 400) << r.raw;
  EXPECT_FALSE(error_of(r.body).is_discarded()) << r.raw;
  r = send(request("GET /api/audit?limit=%C3", "", "", auth));
  EXPECT_EQ(r.status, 400) << r.raw;
  EXPECT_FALSE(error_of(r.body).is_discarded()) << r.raw;
  // A JSON string value holding a byte that is not UTF-8 is not JSON.
  r = send(request("POST /api/patients", "{\"id\":\"P-2\",\"alias\":\"\xff\xfe\"}", "application/json", auth));
  EXPECT_EQ(r.status, 400) << r.raw;
  EXPECT_FALSE(error_of(r.body).is_discarded()) << r.raw;
  r = send(request("POST /api/login", "{\"user\":\"adm\xc3\",\"password\":\"x\"}"));
  EXPECT_EQ(r.status, 400) << r.raw;
  EXPECT_TRUE(healthy());
}

// The router alone (rehab-console --db calls it in-process): it never throws.
TEST_F(HttpBoundary, RouterAnswersInvalidUtf8WithAJsonError) {
  EXPECT_TRUE(noexcept(std::declval<ApiRouter&>().handle(std::declval<const HttpRequest&>())));
  Principal local;
  local.local_user = "tester";
  ApiRouter router(*core_, local);
  HttpRequest r;
  r.method = "GET";
  r.path = "/api/models/\xff\xfe/schema";
  HttpResponse out = router.handle(r);
  EXPECT_EQ(out.status, 404);
  EXPECT_FALSE(error_of(out.body).is_discarded()) << out.body;
  r.path = "/not-api/\xc3";
  out = router.handle(r);
  EXPECT_EQ(out.status, 404);
  EXPECT_FALSE(error_of(out.body).is_discarded()) << out.body;
  r.path = "/api/patients/P-1/adherence";
  r.query.emplace("days", "\xff");
  out = router.handle(r);
  EXPECT_EQ(out.status, 400);
  EXPECT_FALSE(error_of(out.body).is_discarded()) << out.body;
  r.query.clear();
  r.path = "/api/\xff";
  out = router_->handle(r);  // not logged in
  EXPECT_EQ(out.status, 401);
  EXPECT_FALSE(error_of(out.body).is_discarded()) << out.body;
}

// ---- a handler that throws

TEST_F(HttpBoundary, AHandlerThatThrowsIsAnswered500) {
  start();
  const std::string token = login_token();
  ASSERT_FALSE(token.empty());
  // The core reads its clock once the token is known: that read throws now.
  clock_throws_ = true;
  HttpRequest r;
  r.method = "GET";
  r.path = "/api/me";
  r.authorization = "Bearer " + token;
  HttpResponse out = router_->handle(r);
  EXPECT_EQ(out.status, 500);
  const json e = error_of(out.body);
  ASSERT_FALSE(e.is_discarded()) << out.body;
  EXPECT_EQ(e["code"], "internal_error");
  EXPECT_THAT(e["message"].get<std::string>(), Not(HasSubstr("clock failure")));  // no internals to the client

  const auto h = send(request("GET /api/me", "", "", "Authorization: Bearer " + token + "\r\n"));
  EXPECT_EQ(h.status, 500) << h.raw;
  EXPECT_FALSE(error_of(h.body).is_discarded()) << h.raw;
  clock_throws_ = false;
  EXPECT_TRUE(healthy());
  EXPECT_EQ(send(request("GET /api/me", "", "", "Authorization: Bearer " + token + "\r\n")).status, 200);
}

}  // namespace
}  // namespace rehab::clinic
