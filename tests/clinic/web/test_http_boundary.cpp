// rehab-clinic's HTTP request boundary against hostile input, over a real
// loopback socket (the HTTP server in-process, no DDS): bytes that are not
// UTF-8 in the path, the query and a body; a handler that throws; paths
// that try to leave the web directory; foreign Host headers; bodies that
// are not JSON; idle and half-sent connections; a stream of malformed
// requests. After each, the server must still answer. Every test of the
// HttpBoundary fixture runs twice: over plain HTTP and over TLS (HTTPS,
// the same BoundedServer); the Https tests are about TLS itself.
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <random>
#include <stdexcept>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "clinic/prescription/sqlite_store.hpp"
#include "clinic/api/api.hpp"
#include "clinic/web/http_server.hpp"
#include "device/http/boundary.hpp"
#include "device/http/bounded_server.hpp"
#include "tests/services/raw_http.hpp"
#include "tests/services/raw_tls.hpp"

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

class HttpBoundaryBase : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("rehab-http-boundary-" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_ / "web");
    if (tls_) {
      ASSERT_TRUE(rehab::testing::make_test_pki(dir_.string()));
      client_ = rehab::testing::client_tls((dir_ / "ca.pem").string());
      ASSERT_TRUE(client_);
    }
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
    ASSERT_TRUE(*core_->auth().bootstrap_admin("admin", "Admin", "admin password 1"));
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
    if (tls_) {
      o.tls_cert_file = (dir_ / "cert.pem").string();
      o.tls_key_file = (dir_ / "key.pem").string();
    }
    server_.reset();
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
  RawResponse send(const std::string& raw) {
    return tls_ ? rehab::testing::exchange_tls(port_, client_.get(), raw) : exchange(port_, raw);
  }
  // A new connection to the server (handshaken with TLS).
  std::unique_ptr<RawConnection> connect() {
    if (tls_) return std::make_unique<rehab::testing::RawTlsConnection>(port_, client_.get());
    return std::make_unique<RawConnection>(port_);
  }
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

  bool tls_ = false;
  std::shared_ptr<SSL_CTX> client_;  // trusts the test CA
  fs::path dir_;
  std::atomic<bool> clock_throws_{false};
  std::unique_ptr<ClinicCore> core_;
  std::unique_ptr<ApiRouter> router_;
  std::unique_ptr<HttpServer> server_;
  int port_ = 0;
};

// The boundary tests, over HTTP and over HTTPS.
class HttpBoundary : public HttpBoundaryBase, public ::testing::WithParamInterface<bool> {
 protected:
  void SetUp() override {
    tls_ = GetParam();
    HttpBoundaryBase::SetUp();
  }
};
INSTANTIATE_TEST_SUITE_P(Transport, HttpBoundary, ::testing::Values(false, true),
                         [](const ::testing::TestParamInfo<bool>& i) { return i.param ? "Tls" : "Plain"; });

// ---- bytes that are not UTF-8

TEST_P(HttpBoundary, InvalidUtf8InThePathIsAJsonErrorAndTheServerStaysUp) {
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

TEST_P(HttpBoundary, InvalidUtf8InAQueryOrABodyIsAJsonError) {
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
TEST_P(HttpBoundary, RouterAnswersInvalidUtf8WithAJsonError) {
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

TEST_P(HttpBoundary, AHandlerThatThrowsIsAnswered500) {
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

// ---- static files (--web-dir)

TEST_P(HttpBoundary, PagePathsCannotLeaveTheWebDirectory) {
  fs::create_directory_symlink(dir_, dir_ / "web" / "link");  // a link out of the directory
  HttpServerOptions o;
  o.web_dir = (dir_ / "web").string();
  start(o);
  auto r = send(request("GET /"));
  EXPECT_EQ(r.status, 200);
  EXPECT_THAT(r.body, HasSubstr("console"));
  EXPECT_EQ(send(request("GET /index.html")).status, 200);
  for (const std::string target :
       {"//etc/passwd", "/%2fetc%2fpasswd", "/%2Fetc%2Fpasswd", "/..%2fsecret.txt", "/..%2f..%2f..%2fetc%2fpasswd",
        "/%2e%2e/secret.txt", "/../secret.txt", "/index.html%00.js", "/%00", "/..\\secret.txt", "/%5c..%5csecret.txt",
        "/link/secret.txt", "/link/../secret.txt", "/./index.html", "/index.html/", "/web//index.html"}) {
    SCOPED_TRACE(target);
    r = send(request("GET " + target));
    EXPECT_TRUE(r.status == 400 || r.status == 404) << r.raw;
    EXPECT_THAT(r.body, Not(HasSubstr("root:")));
    EXPECT_THAT(r.body, Not(HasSubstr("outside the web directory")));
    EXPECT_THAT(r.body, Not(HasSubstr("<title>console")));
    EXPECT_FALSE(error_of(r.body).is_discarded()) << r.raw;
  }
  EXPECT_TRUE(healthy());
}

TEST(StaticFiles, ResolveRefusesWhatCouldEscapeAndFindsWhatIsInside) {
  const fs::path root = fs::temp_directory_path() / ("rehab-static-" + std::to_string(::getpid()));
  fs::remove_all(root);
  fs::create_directories(root / "web" / "css");
  std::ofstream(root / "web" / "index.html") << "i";
  std::ofstream(root / "web" / "css" / "a.css") << "a";
  std::ofstream(root / "web-old.txt") << "o";
  const fs::path web = fs::canonical(root / "web");
  auto at = [&](std::string_view target, std::string_view path) { return http::resolve_static_file(web, target, path); };
  EXPECT_EQ(at("/", "/").status, 200);
  EXPECT_EQ(at("/", "/").file, web / "index.html");
  EXPECT_EQ(at("/css/a.css?v=1", "/css/a.css").status, 200);
  EXPECT_EQ(at("/nothing", "/nothing").status, 404);
  EXPECT_EQ(at("/css", "/css").status, 404);  // a directory is not a page
  EXPECT_EQ(at("/%2e%2e/web-old.txt", "/../web-old.txt").status, 400);
  EXPECT_EQ(at("/css%2fa.css", "/css/a.css").status, 400);
  EXPECT_EQ(at("/css%5Ca.css", "/css\\a.css").status, 400);
  EXPECT_EQ(at("//etc/passwd", "//etc/passwd").status, 400);
  EXPECT_EQ(at("/a%00", std::string_view("/a\0", 3)).status, 400);
  EXPECT_EQ(at("/etc/passwd", "etc/passwd").status, 400);
  fs::remove_all(root);
}

// ---- Host (DNS rebinding)

TEST_P(HttpBoundary, ForeignHostIsAnswered421) {
  HttpServerOptions o;
  o.allowed_hosts = {"clinic.example", "proxy.example:8443"};
  start(o);
  const std::string port = std::to_string(port_);
  auto with_host = [&](const std::string& target, const std::string& h) {
    return send("GET " + target + " HTTP/1.1\r\nHost: " + h + "\r\nConnection: close\r\n\r\n");
  };
  for (const std::string& h : std::vector<std::string>{"127.0.0.1:" + port, "localhost:" + port, "LOCALHOST:" + port, "[::1]:" + port,
                              "clinic.example", "clinic.example:443", "Clinic.Example", "proxy.example:8443"}) {
    SCOPED_TRACE(h);
    EXPECT_EQ(with_host("/api/health", h).status, 200);
  }
  for (const std::string& h : std::vector<std::string>{"evil.example", "evil.example:" + port, "127.0.0.1:1", "127.0.0.1", "proxy.example",
                              "clinic.example.evil.example", "127.0.0.1:" + port + ".evil", "::1", "[::1",
                              "localhost:" + port + ", evil.example", "clinic.example:99999"}) {
    SCOPED_TRACE(h);
    const auto r = with_host("/api/health", h);
    EXPECT_EQ(r.status, 421) << r.raw;
    const json e = error_of(r.body);
    ASSERT_FALSE(e.is_discarded()) << r.raw;
    EXPECT_EQ(e["code"], "misdirected_request");
  }
  EXPECT_EQ(with_host("/", "evil.example:" + port).status, 421);  // the page too
  // No Host at all (HTTP/1.0 allows it), or an empty one: 400.
  EXPECT_EQ(send("GET /api/health HTTP/1.0\r\n\r\n").status, 400);
  EXPECT_EQ(with_host("/api/health", "").status, 400);

  o.allowed_hosts = {"not a name!"};
  o.port = 0;
  auto bad = HttpServer::start(*router_, o);
  ASSERT_FALSE(bad);
  EXPECT_THAT(bad.error().message, HasSubstr("not a name!"));
}

TEST(HostAllowList, ListenAddressLoopbackNamesAndConfiguredNames) {
  const http::HostAllowList loop("127.0.0.1", 8470, {"clinic.example"});
  EXPECT_TRUE(loop.allows("127.0.0.1:8470"));
  EXPECT_TRUE(loop.allows("localhost:8470"));
  EXPECT_TRUE(loop.allows("[::1]:8470"));
  EXPECT_TRUE(loop.allows(" clinic.example "));
  EXPECT_FALSE(loop.allows("127.0.0.2:8470"));
  EXPECT_FALSE(loop.allows("localhost"));  // port 80
  EXPECT_FALSE(loop.allows("localhost.:8470"));
  const http::HostAllowList lan("192.0.2.10", 80);
  EXPECT_TRUE(lan.allows("192.0.2.10"));
  EXPECT_TRUE(lan.allows("192.0.2.10:80"));
  EXPECT_FALSE(lan.allows("localhost:80"));  // not listening on loopback
  const http::HostAllowList any("0.0.0.0", 8470, {"clinic.example:443"});
  EXPECT_TRUE(any.allows("localhost:8470"));
  EXPECT_TRUE(any.allows("clinic.example:443"));
  EXPECT_FALSE(any.allows("clinic.example"));
  EXPECT_FALSE(any.allows("0.0.0.0:8470"));
  EXPECT_NE(http::check_host_name("clinic example"), "");
  EXPECT_EQ(http::check_host_name("[fd00::1]:8470"), "");
}

// ---- bodies that are not JSON

TEST_P(HttpBoundary, OnlyJsonBodiesAreAccepted) {
  start();
  const std::string creds = R"({"user":"admin","password":"admin password 1"})";
  auto login_as = [&](const std::string& type, const std::string& body) {
    return send(request("POST /api/login", body, type));
  };
  const std::string multipart = "--XyZ\r\nContent-Disposition: form-data; name=\"user\"\r\n\r\nadmin\r\n"
                                "--XyZ\r\nContent-Disposition: form-data; name=\"password\"\r\n\r\nadmin password 1\r\n"
                                "--XyZ--\r\n";
  for (const auto& [type, body] : std::vector<std::pair<std::string, std::string>>{
           {"multipart/form-data; boundary=XyZ", multipart},
           {"application/json-patch+json", creds},
           {"application/jsonx", creds},
           {"application/x-www-form-urlencoded", "user=admin&password=admin+password+1"},
           {"text/plain", creds},
           {"application/json; charset=latin1", creds},
           {"application/json; charset=utf-8; boundary=x", creds},
           {"", creds}}) {
    SCOPED_TRACE(type);
    const auto r = login_as(type, body);
    EXPECT_EQ(r.status, 415) << r.raw;
    const json e = error_of(r.body);
    ASSERT_FALSE(e.is_discarded()) << r.raw;
    EXPECT_EQ(e["status"], 415);
  }
  for (const std::string type : {"application/json", "application/json; charset=utf-8", "Application/JSON;charset=UTF-8",
                                 "application/json; charset=\"utf-8\""}) {
    SCOPED_TRACE(type);
    EXPECT_EQ(login_as(type, creds).status, 200);
  }
  // A request without a body names no type (the web console's logout).
  const std::string token = login_token();
  EXPECT_EQ(send("POST /api/logout HTTP/1.1\r\nHost: " + host() + "\r\nAuthorization: Bearer " + token +
                 "\r\nContent-Length: 0\r\nConnection: close\r\n\r\n")
                .status,
            200);
  EXPECT_TRUE(http::is_json_media_type(" application/json ; charset = utf-8 "));
  EXPECT_FALSE(http::is_json_media_type("application/json;"));
  EXPECT_FALSE(http::is_json_media_type("application/json charset=utf-8"));
}

// ---- idle and slow connections

TEST_P(HttpBoundary, HealthAnswersWhileManyConnectionsAreIdleOrHalfSent) {
  start();
  const auto c0 = std::chrono::steady_clock::now();
  std::vector<std::unique_ptr<RawConnection>> idle;
  for (int i = 0; i < 24; ++i) {
    idle.push_back(connect());
    ASSERT_TRUE(idle.back()->ok());
  }
  std::vector<std::unique_ptr<RawConnection>> half;
  for (int i = 0; i < 8; ++i) {
    half.push_back(connect());
    // Half of them stop in the headers, half in the body.
    const std::string part = i % 2 == 0 ? "GET /api/health HTTP/1.1\r\nHost: " + host() + "\r\nX-Slow: "
                                        : request("POST /api/login", std::string(200, ' ')).substr(0, 120);
    ASSERT_TRUE(half.back()->send(part));
  }
  std::printf("connected in %.1f ms\n", std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - c0).count());
  std::this_thread::sleep_for(std::chrono::milliseconds(200));  // all of them accepted and waiting
  const auto t0 = std::chrono::steady_clock::now();
  auto c = connect();
  ASSERT_TRUE(c->send(request("GET /api/health")));
  const auto r = rehab::testing::parse_response(c->receive(std::chrono::milliseconds(3000)));
  const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  std::printf("health check with 24 idle and 8 half-sent connections open: HTTP %d after %.1f ms\n", r.status, ms);
  EXPECT_EQ(r.status, 200) << "no answer within 3 s";
}

TEST_P(HttpBoundary, ATricklingRequestIsCutOffAtItsDeadline) {
  start();
  auto c = connect();
  ASSERT_TRUE(c->send("GET /api/health HTTP/1.1\r\nHost: " + host() + "\r\n"));
  // One header byte a second: each read comes in time, the request never ends.
  const auto t0 = std::chrono::steady_clock::now();
  bool closed = false;
  while (std::chrono::steady_clock::now() - t0 < std::chrono::seconds(16)) {
    if (!c->send("X")) {
      closed = true;
      break;
    }
    const std::string got = c->receive(std::chrono::milliseconds(1000));
    if (!got.empty()) {
      closed = true;  // a refusal (408/400) is as good as a close
      break;
    }
  }
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("trickling request ended by the server after %.1f s\n", s);
  EXPECT_TRUE(closed) << "the server still waited for the request after 16 s";
}

TEST_P(HttpBoundary, ConnectionsOverTheCapAreAnswered503AtOnce) {
  HttpServerOptions o;
  o.threads = 4;
  start(o);
  std::vector<std::unique_ptr<RawConnection>> idle;
  for (int i = 0; i < 4; ++i) idle.push_back(connect());
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  auto c = connect();
  ASSERT_TRUE(c->send(request("GET /api/health")));
  const auto r = rehab::testing::parse_response(c->receive(std::chrono::milliseconds(3000)));
  EXPECT_EQ(r.status, 503) << r.raw;
  EXPECT_FALSE(error_of(r.body).is_discarded()) << r.raw;
  // Over TLS the raw refusal carries HSTS like every other answer.
  EXPECT_EQ(r.head.find("\r\nStrict-Transport-Security: max-age=31536000") != std::string::npos, tls_) << r.raw;
  idle.clear();  // the slots free up as those connections end
  bool served = false;
  for (int i = 0; i < 50 && !served; ++i) {
    served = healthy();
    if (!served) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  EXPECT_TRUE(served);
}

// cpp-httplib calls the exception handler and the error handler outside its
// own catch: even when they throw, only that connection ends.
TEST(BoundedServer, AnExceptionOutOfAnyHandlerEndsOnlyItsConnection) {
  http::BoundedServer svr;
  svr.Get("/throw", [](const httplib::Request&, httplib::Response&) { throw std::runtime_error("handler"); });
  svr.Get("/ok", [](const httplib::Request&, httplib::Response& res) { res.set_content("ok", "text/plain"); });
  svr.set_exception_handler(
      [](const httplib::Request&, httplib::Response&, std::exception_ptr) { throw std::logic_error("exception handler"); });
  svr.set_error_handler([](const httplib::Request& req, httplib::Response&) {
    if (req.path == "/err") throw std::logic_error("error handler");
  });
  const int port = svr.bind("127.0.0.1", 0);
  ASSERT_GT(port, 0);
  std::thread t([&] { svr.listen_after_bind(); });
  for (int i = 0; i < 200 && !svr.is_running(); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  const std::string tail = " HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n";
  EXPECT_EQ(rehab::testing::exchange(port, "GET /throw" + tail).status, 0);  // closed without an answer
  EXPECT_EQ(rehab::testing::exchange(port, "GET /err" + tail).status, 0);
  EXPECT_EQ(rehab::testing::exchange(port, "GET /ok" + tail).status, 200);
  svr.stop();
  t.join();
}

// ---- a stream of malformed requests

TEST_P(HttpBoundary, ThousandsOfMalformedRequestsLeaveTheServerUp) {
  start();
  const std::string token = login_token();
  ASSERT_FALSE(token.empty());
  std::mt19937 rng(20261223);  // fixed seed: the same stream every run
  auto pick = [&](std::size_t n) { return static_cast<std::size_t>(rng() % n); };
  const std::vector<std::string> templates = {
      request("GET /api/health"),
      request("POST /api/login", R"({"user":"admin","password":"wrong password"})"),
      request("GET /api/patients?limit=3", "", "", "Authorization: Bearer " + token + "\r\n"),
      request("POST /api/patients", R"({"id":"P-9","alias":"x","identity":{"full_name":"A"}})", "application/json",
              "Authorization: Bearer " + token + "\r\n"),
      request("PATCH /api/patients/P-9", R"({"revision":1,"alias":"y"})", "application/json",
              "Authorization: Bearer " + token + "\r\n"),
      request("GET /api/audit?limit=5&after_seq=1", "", "", "Authorization: Bearer " + token + "\r\n"),
      request("POST /api/plans/parse", R"({"plan_text":"[plan]\nname = 1","plan_format":"toml"})", "application/json",
              "Authorization: Bearer " + token + "\r\n"),
      request("GET /index.html", "", "", "Range: bytes=0-10\r\n"),
      "POST /api/login HTTP/1.1\r\nHost: " + host() +
          "\r\nTransfer-Encoding: chunked\r\nContent-Type: application/json\r\n\r\n5\r\n{\"a\":\r\n2\r\n1}\r\n0\r\n\r\n",
      "POST /api/login HTTP/1.1\r\nHost: " + host() + "\r\nExpect: 100-continue\r\nContent-Length: 2\r\n\r\n{}",
  };
  const std::vector<std::string> specials = {
      "%FF", "%00", "%2f", "%5c", "\xff", "\xc3", "\xed\xa0\x80", "\r\n", "\n", "\r\n\r\n", ":", " ", "..", "/",
      "?", "&", "=", "%", "\"", "\\u0000", "\\ud800", "{", "}", "[", std::string(9000, 'a'), "Content-Length: -1\r\n",
      "Content-Length: 99999999999999999999\r\n", "Transfer-Encoding: chunked\r\n", "Range: bytes=0-18446744073709551616\r\n",
      "Range: bytes=-1-2,3-\r\n", "Host: evil.example\r\n", "Content-Type: multipart/form-data; boundary=\r\n",
      std::string(1, '\0')};
  std::map<int, int> by_status;
  const int kRequests = 3000;
  for (int i = 0; i < kRequests; ++i) {
    std::string req;
    const std::size_t kind = pick(10);
    if (kind == 0) {
      req.resize(pick(600));
      for (auto& ch : req) ch = static_cast<char>(rng());
    } else {
      req = templates[pick(templates.size())];
      const std::size_t mutations = 1 + pick(6);
      for (std::size_t m = 0; m < mutations && !req.empty(); ++m) {
        const std::size_t at = pick(req.size());
        switch (pick(5)) {
          case 0: req[at] = static_cast<char>(rng()); break;
          case 1: req.insert(at, specials[pick(specials.size())]); break;
          case 2: req.erase(at, 1 + pick(20)); break;
          case 3: req.insert(at, req.substr(at, pick(40))); break;
          default: {
            // After the request line: another header.
            const auto eol = req.find("\r\n");
            if (eol != std::string::npos) req.insert(eol + 2, "X-F: " + specials[pick(specials.size())] + "\r\n");
          }
        }
      }
      if (pick(8) == 0) req += templates[0];  // a second (pipelined) request
    }
    const auto r = tls_ ? rehab::testing::exchange_tls(port_, client_.get(), req, std::chrono::milliseconds(3000), true)
                        : exchange(port_, req, std::chrono::milliseconds(3000), true);
    ++by_status[r.status];
  }
  std::printf("%d malformed requests, answers by HTTP status (0: none, connection closed):", kRequests);
  for (const auto& [status, n] : by_status) std::printf(" %d:%d", status, n);
  std::printf("\n");
  for (const auto& [status, n] : by_status) EXPECT_TRUE(status < 500 || status == 503) << n << " answers " << status;
  EXPECT_TRUE(healthy());
}

// ---- TLS itself

class Https : public HttpBoundaryBase {
 protected:
  void SetUp() override {
    tls_ = true;
    HttpBoundaryBase::SetUp();
  }
  // A client that trusts the test CA, limited to the given protocols and TLS 1.2 ciphers.
  std::shared_ptr<SSL_CTX> client(int min_version, int max_version, const char* tls12_ciphers = nullptr) {
    auto c = rehab::testing::client_tls((dir_ / "ca.pem").string());
    SSL_CTX_set_min_proto_version(c.get(), min_version);
    SSL_CTX_set_max_proto_version(c.get(), max_version);
    // OpenSSL 3 offers nothing older than TLS 1.2 at its default security level.
    if (tls12_ciphers != nullptr) SSL_CTX_set_cipher_list(c.get(), tls12_ciphers);
    return c;
  }
  static bool has_header(const RawResponse& r, const std::string& line) { return r.head.find("\r\n" + line) != std::string::npos; }
};

TEST_F(Https, HstsOnEveryTlsResponseAndNoneOverPlainHttp) {
  start();
  const std::string hsts = "Strict-Transport-Security: max-age=31536000";
  const std::string foreign = "GET /api/health HTTP/1.1\r\nHost: evil.example\r\nConnection: close\r\n\r\n";
  for (const auto& r : {send(request("GET /api/health")), send(request("GET /")), send(request("GET /api/nothing")),
                        send(foreign), send(request("POST /api/login", "{", "application/json"))}) {
    EXPECT_GT(r.status, 0) << r.raw;
    EXPECT_TRUE(has_header(r, hsts)) << r.raw;
  }
  // The same server without TLS (loopback): no HSTS (a browser ignores it over HTTP, and it would pin nothing).
  tls_ = false;
  start();
  const auto plain = send(request("GET /api/health"));
  EXPECT_EQ(plain.status, 200) << plain.raw;
  EXPECT_THAT(plain.head, Not(HasSubstr("Strict-Transport-Security")));
}

TEST_F(Https, LoginCarriesItsTokenInTheBodyAndSetsNoCookie) {
  start();
  const auto r = send(request("POST /api/login", R"({"user":"admin","password":"admin password 1"})"));
  ASSERT_EQ(r.status, 200) << r.raw;
  EXPECT_TRUE(json::parse(r.body, nullptr, false).contains("token"));
  for (auto& h : std::string(r.head)) h = static_cast<char>(std::tolower(static_cast<unsigned char>(h)));
  EXPECT_THAT(r.head, Not(HasSubstr("set-cookie"))) << "a cookie would be sent by any page that posts here (CSRF)";
}

TEST(SessionCookie, SecureOnlyWithTlsHttpOnlyAndSameSiteStrictAlways) {
  EXPECT_EQ(http::session_cookie("rehab=abc", true), "rehab=abc; Secure; HttpOnly; SameSite=Strict");
  EXPECT_EQ(http::session_cookie("rehab=abc; Path=/", false), "rehab=abc; Path=/; HttpOnly; SameSite=Strict");
  // Attributes already there (any case, spaces) are not repeated or changed.
  EXPECT_EQ(http::session_cookie("rehab=abc; secure; SameSite = Lax; httponly", true), "rehab=abc; secure; SameSite = Lax; httponly");
  EXPECT_EQ(http::session_cookie("a=b;Secure", true), "a=b;Secure; HttpOnly; SameSite=Strict");
}

TEST_F(Https, OnlyTls12AndNewerWithForwardSecretAeadCiphers) {
  start();
  const std::string get = request("GET /api/health");
  struct Case {
    const char* what;
    std::shared_ptr<SSL_CTX> ctx;
    bool accepted;
  };
  const std::vector<Case> cases = {
      {"TLS 1.0", client(TLS1_VERSION, TLS1_VERSION, "DEFAULT:@SECLEVEL=0"), false},
      {"TLS 1.1", client(TLS1_1_VERSION, TLS1_1_VERSION, "DEFAULT:@SECLEVEL=0"), false},
      {"TLS 1.2 RSA key exchange, CBC", client(TLS1_2_VERSION, TLS1_2_VERSION, "AES128-SHA:AES256-SHA256:@SECLEVEL=0"), false},
      {"TLS 1.2 ECDHE, CBC", client(TLS1_2_VERSION, TLS1_2_VERSION, "ECDHE-ECDSA-AES128-SHA:ECDHE-ECDSA-AES256-SHA384"), false},
      {"TLS 1.2 ECDHE, 3DES/RC4", client(TLS1_2_VERSION, TLS1_2_VERSION, "DES-CBC3-SHA:RC4-SHA:@SECLEVEL=0"), false},
      {"TLS 1.2 default", client(TLS1_2_VERSION, TLS1_2_VERSION), true},
      {"TLS 1.2 ChaCha20", client(TLS1_2_VERSION, TLS1_2_VERSION, "ECDHE-ECDSA-CHACHA20-POLY1305"), true},
      {"TLS 1.3", client(TLS1_3_VERSION, TLS1_3_VERSION), true},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.what);
    rehab::testing::RawTlsConnection conn(port_, c.ctx.get());
    EXPECT_EQ(conn.ok(), c.accepted) << conn.handshake_error();
    if (!conn.ok()) continue;
    EXPECT_THAT(conn.cipher(), ::testing::AnyOf(HasSubstr("GCM"), HasSubstr("CHACHA20"))) << conn.cipher();
    ASSERT_TRUE(conn.send(get));
    EXPECT_EQ(rehab::testing::parse_response(conn.receive(std::chrono::milliseconds(3000))).status, 200);
  }
}

TEST_F(Https, AClientThatDoesNotTrustTheCaIsRefusedAndPlainHttpGetsNoAnswer) {
  start();
  {
    auto untrusting = rehab::testing::client_tls("");  // verifies, with no CA
    rehab::testing::RawTlsConnection c(port_, untrusting.get());
    EXPECT_FALSE(c.ok());
    EXPECT_THAT(c.handshake_error(), HasSubstr("certificate verify failed"));
  }
  {
    // The certificate names localhost and 127.0.0.1, not another host.
    rehab::testing::RawTlsConnection c(port_, client_.get(), "clinic.example");
    EXPECT_FALSE(c.ok());
  }
  // Plain HTTP on the HTTPS port: no HTTP answer (a TLS alert at most), and the server goes on.
  const auto plain = exchange(port_, request("GET /api/health"), std::chrono::milliseconds(3000), true);
  EXPECT_EQ(plain.status, 0) << plain.raw;
  EXPECT_TRUE(healthy());
}

// A client that starts a handshake and never finishes it holds its connection no longer than an idle one.
TEST_F(Https, AStalledHandshakeIsCutOffAtTheIdleTimeout) {
  start();
  RawConnection c(port_);  // TCP only: the first bytes of a ClientHello, then nothing
  ASSERT_TRUE(c.send(std::string("\x16\x03\x01\x02\x00\x01", 6)));
  const auto t0 = std::chrono::steady_clock::now();
  bool closed = false;
  while (!closed && std::chrono::steady_clock::now() - t0 < std::chrono::seconds(15)) {
    pollfd p{c.fd(), POLLIN, 0};
    if (::poll(&p, 1, 200) > 0) {
      char b[512];
      closed = ::recv(c.fd(), b, sizeof b, 0) <= 0;  // the server's close (or reset)
    }
  }
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("stalled TLS handshake closed by the server after %.1f s\n", s);
  EXPECT_TRUE(closed) << "the server still waited for the handshake after 15 s (idle timeout: 5 s)";
  EXPECT_TRUE(healthy());
}

TEST(TlsContext, BadFilesAreRefusedNamingTheFileAndTheReason) {
  const fs::path dir = fs::temp_directory_path() / ("rehab-tls-files-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir / "other");
  ASSERT_TRUE(rehab::testing::make_test_pki(dir.string()));
  ASSERT_TRUE(rehab::testing::make_test_pki((dir / "other").string()));
  const std::string cert = (dir / "cert.pem").string(), key = (dir / "key.pem").string();
  ASSERT_TRUE(http::TlsContext::load(cert, key)) << http::TlsContext::load(cert, key).error().message;

  auto refused = [](const std::string& c, const std::string& k) {
    auto t = http::TlsContext::load(c, k);
    return t ? std::string("(accepted)") : t.error().message;
  };
  const std::string missing = (dir / "missing.pem").string();
  EXPECT_THAT(refused(missing, key), ::testing::AllOf(HasSubstr(missing), HasSubstr("No such file")));
  EXPECT_THAT(refused(cert, missing), ::testing::AllOf(HasSubstr(missing), HasSubstr("No such file")));
  const std::string garbage = (dir / "garbage.pem").string();
  std::ofstream(garbage) << "not a certificate\n";
  fs::permissions(garbage, fs::perms::owner_read | fs::perms::owner_write);
  EXPECT_THAT(refused(garbage, key), ::testing::AllOf(HasSubstr(garbage), HasSubstr("no start line")));
  EXPECT_THAT(refused(cert, garbage), ::testing::AllOf(HasSubstr("TLS key " + garbage), HasSubstr("PEM")));
  // Another certificate's key.
  const std::string other_key = (dir / "other" / "key.pem").string();
  EXPECT_THAT(refused(cert, other_key), ::testing::AllOf(HasSubstr(other_key), HasSubstr("does not belong to the certificate " + cert)));
  // A key its group or everybody may read.
  for (const fs::perms extra : {fs::perms::others_read, fs::perms::group_read}) {
    fs::permissions(key, fs::perms::owner_read | fs::perms::owner_write | extra);
    EXPECT_THAT(refused(cert, key), ::testing::AllOf(HasSubstr(key), HasSubstr("chmod 0600")));
  }
  fs::permissions(key, fs::perms::owner_read);
  EXPECT_TRUE(http::TlsContext::load(cert, key));  // 0400 is fine
  // An expired certificate.
  fs::create_directories(dir / "expired");
  ASSERT_TRUE(rehab::testing::make_test_pki((dir / "expired").string(), true));
  const std::string expired = (dir / "expired" / "cert.pem").string();
  EXPECT_THAT(refused(expired, (dir / "expired" / "key.pem").string()), ::testing::AllOf(HasSubstr(expired), HasSubstr("expired")));
  fs::remove_all(dir);
}

TEST(ListenPolicy, RemoteNeedsTlsOrInsecureHttp) {
  HttpServerOptions o;
  EXPECT_EQ(check_listen_policy(o), "");  // 127.0.0.1
  o.host = "0.0.0.0";
  EXPECT_THAT(check_listen_policy(o), HasSubstr("--allow-remote"));
  o.allow_remote = true;
  const std::string why = check_listen_policy(o);
  EXPECT_THAT(why, ::testing::AllOf(HasSubstr("--tls-cert"), HasSubstr("--tls-key"), HasSubstr("--insecure-http")));
  o.insecure_http = true;
  EXPECT_EQ(check_listen_policy(o), "");
  o.insecure_http = false;
  o.tls_cert_file = "cert.pem";
  o.tls_key_file = "key.pem";
  EXPECT_EQ(check_listen_policy(o), "");
}

}  // namespace
}  // namespace rehab::clinic
