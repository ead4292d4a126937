#include "clinic/web/http_server.hpp"

#include <algorithm>
#include <cctype>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>
#include <string_view>
#include <thread>

#include <httplib.h>

#include "clinic/web/assets.hpp"
#include "device/http/boundary.hpp"
#include "device/http/bounded_server.hpp"

namespace rehab::clinic {

namespace {

constexpr const char* kCsp =
    "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' data:; connect-src 'self'; "
    "frame-ancestors 'none'; base-uri 'none'; form-action 'self'";

void common_headers(httplib::Response& res) {
  res.set_header("X-Content-Type-Options", "nosniff");
  res.set_header("Referrer-Policy", "no-referrer");
  res.set_header("X-Frame-Options", "DENY");
}

std::string content_type_of(const std::string& path) {
  auto ends = [&](const char* s) {
    const std::string suffix(s);
    return path.size() >= suffix.size() && path.compare(path.size() - suffix.size(), suffix.size(), suffix) == 0;
  };
  if (ends(".html")) return "text/html; charset=utf-8";
  if (ends(".js")) return "text/javascript; charset=utf-8";
  if (ends(".css")) return "text/css; charset=utf-8";
  if (ends(".svg")) return "image/svg+xml";
  return "application/octet-stream";
}

const char* error_code_for(int status) {
  switch (status) {
    case 404: return "not_found";
    case 405: return "method_not_allowed";
    case 408: return "request_timeout";
    case 413: return "payload_too_large";
    case 414: return "uri_too_long";
    case 415: return "unsupported_media_type";
    case 421: return "misdirected_request";
    case 503: return "unavailable";
    default: return status >= 500 ? "internal_error" : "bad_request";
  }
}

// Answers with the API's JSON error body; never throws (the last resort is
// the status alone, with no body).
void set_error(httplib::Response& res, int status, const std::string& message) noexcept {
  try {
    const HttpResponse e = error_response(status, error_code_for(status), message);
    res.status = status;
    res.set_content(e.body, e.content_type);
  } catch (...) {
    res.status = status;
    res.body.clear();
  }
}

bool is_set_cookie(const std::string& name) {
  static constexpr std::string_view kName = "set-cookie";
  return name.size() == kName.size() && std::equal(name.begin(), name.end(), kName.begin(), [](char a, char b) {
           return std::tolower(static_cast<unsigned char>(a)) == b;
         });
}

}  // namespace

bool is_loopback(const std::string& host) {
  return host == "localhost" || host == "::1" || host.rfind("127.", 0) == 0;
}

std::string check_listen_policy(const HttpServerOptions& o) {
  if (is_loopback(o.host)) return {};
  if (!o.allow_remote)
    return "refusing to listen on " + o.host + " without --allow-remote (the default, 127.0.0.1, is reachable from this "
           "machine only)";
  const bool tls = !o.tls_cert_file.empty() || !o.tls_key_file.empty();
  if (!tls && !o.insecure_http)
    return "refusing --allow-remote on " + o.host + " without TLS: patient data would cross the network in plain "
           "HTTP; give --tls-cert FILE and --tls-key FILE (HTTPS), or --insecure-http if a TLS proxy in front or "
           "a trusted network protects it";
  return {};
}

struct HttpServer::Impl {
  explicit Impl(const http::ServerLimits& limits) : server(limits) {}
  http::BoundedServer server;
  std::optional<http::HostAllowList> hosts;  // set once the port is bound, before the first request
  std::thread thread;
};

Result<std::unique_ptr<HttpServer>> HttpServer::start(ApiRouter& router, const HttpServerOptions& o) {
  if (o.port < 0 || o.port > 65535) return error("HTTP port must lie in 0..65535, got " + std::to_string(o.port));
  if (auto why = check_listen_policy(o); !why.empty()) return error(why);
  std::shared_ptr<http::TlsContext> tls;
  if (!o.tls_cert_file.empty() || !o.tls_key_file.empty()) {
    auto t = http::TlsContext::load(o.tls_cert_file, o.tls_key_file);
    if (!t) return tl::unexpected(t.error());
    tls = std::move(*t);
  }
  if (o.threads < 1 || o.threads > 1024) return error("HTTP connections (threads) must lie in 1..1024");
  for (const auto& h : o.allowed_hosts)
    if (auto why = http::check_host_name(h); !why.empty()) return error("allowed host " + why);
  std::string web_dir;
  if (!o.web_dir.empty()) {
    std::error_code ec;
    if (!std::filesystem::is_regular_file(std::filesystem::path(o.web_dir) / "index.html", ec))
      return error("web directory " + o.web_dir + " has no index.html");
    web_dir = std::filesystem::canonical(o.web_dir, ec).string();
    if (ec) return error("web directory " + o.web_dir + ": " + ec.message());
  }
  http::ServerLimits limits;
  limits.max_connections = static_cast<std::size_t>(o.threads);
  limits.max_request_bytes = kMaxRequestBytes + 64 * 1024;  // the body and a generous head
  std::unique_ptr<HttpServer> s(new HttpServer());
  s->impl_ = std::make_unique<Impl>(limits);
  Impl& impl = *s->impl_;
  http::BoundedServer& svr = impl.server;
  svr.set_payload_max_length(kMaxRequestBytes + 1);
  s->tls_ = tls != nullptr;
  if (tls) {
    svr.set_tls(tls);  // with HSTS on every response
  }
  {
    const HttpResponse busy = error_response(503, "unavailable", "the server is busy (too many connections): try again");
    svr.set_busy_response(busy.content_type, busy.body);
  }

  // Every request, page or API: a Host of ours (DNS rebinding), else 421.
  svr.set_pre_routing_handler([&impl](const httplib::Request& req, httplib::Response& res) {
    if (!req.has_header("Host")) {
      set_error(res, 400, "the request has no Host header");
      return httplib::Server::HandlerResponse::Handled;
    }
    const std::string host = req.get_header_value("Host");
    if (!impl.hosts || !impl.hosts->allows(host)) {
      // The allowed names are not told: the page asking may be the attacker's.
      set_error(res, 421,
                "this server does not answer for Host \"" + host + "\" (the names it answers are set with --allowed-host)");
      return httplib::Server::HandlerResponse::Handled;
    }
    return httplib::Server::HandlerResponse::Unhandled;
  });
  auto api = [&router, on_tls = s->tls_](const httplib::Request& req, httplib::Response& res) {
    HttpRequest r;
    r.method = req.method;
    r.path = req.path;
    for (const auto& [k, v] : req.params) r.query.emplace(k, v);
    r.body = req.body;
    r.content_type = req.get_header_value("Content-Type");
    r.authorization = req.get_header_value("Authorization");
    r.remote = req.remote_addr;
    HttpResponse out = router.handle(r);
    res.status = out.status;
    for (const auto& [k, v] : out.headers)
      res.set_header(k, is_set_cookie(k) ? http::session_cookie(v, on_tls) : v);
    common_headers(res);
    res.set_header("Cache-Control", "no-store");
    res.set_content(out.body, out.content_type);
  };
  auto page = [web_dir](const httplib::Request& req, httplib::Response& res) {
    common_headers(res);
    if (!web_dir.empty()) {
      const http::StaticFile f = http::resolve_static_file(web_dir, req.target, req.path);
      if (f.status == 200) {
        std::ifstream in(f.file, std::ios::binary);
        if (in.is_open()) {
          std::stringstream ss;
          ss << in.rdbuf();
          res.set_header("Content-Security-Policy", kCsp);
          res.set_header("Cache-Control", "no-cache");
          res.set_content(ss.str(), content_type_of(f.file.string()));
          return;
        }
      } else if (f.status == 400) {
        set_error(res, 400, "refused page path: " + f.reason);
        return;
      }
    } else if (const auto* a = clinic_web::find_asset(req.path == "/" ? "/index.html" : req.path)) {
      res.set_header("Content-Security-Policy", kCsp);
      res.set_header("Cache-Control", "no-cache");
      res.set_content(std::string(a->data), std::string(a->content_type));
      return;
    }
    set_error(res, 404, "no such page: " + req.path);
  };
  svr.Get(R"(/api/.*)", api);
  svr.Post(R"(/api/.*)", api);
  svr.Put(R"(/api/.*)", api);
  svr.Patch(R"(/api/.*)", api);
  svr.Delete(R"(/api/.*)", api);
  svr.Get(R"(/.*)", page);
  // Both handlers run outside the router's catch: they must not throw
  // (an exception there ends the process), whatever bytes the request held.
  svr.set_exception_handler([](const httplib::Request&, httplib::Response& res, std::exception_ptr) {
    set_error(res, 500, "internal error while handling the request");
  });
  svr.set_error_handler([](const httplib::Request& req, httplib::Response& res) {
    if (!res.body.empty()) return;
    const int status = res.status;
    std::string message = "the request was refused (HTTP " + std::to_string(status) + ")";
    if (status == 404) {
      message = "no such page: " + req.method + " " + req.path;
    } else if (status == 413) {
      message = "request body larger than " + std::to_string(kMaxRequestBytes) + " bytes";
    }
    set_error(res, status, message);
  });

  s->port_ = svr.bind(o.host, o.port);
  if (s->port_ <= 0)
    return error("cannot listen on " + o.host + ":" + (o.port == 0 ? std::string("(any port)") : std::to_string(o.port)) +
                 " (in use, or no permission)");
  s->host_ = o.host;
  impl.hosts.emplace(o.host, s->port_, o.allowed_hosts);
  s->impl_->thread = std::thread([&svr] { svr.listen_after_bind(); });
  // stop() is a no-op until the listen loop runs: wait for it, so that a
  // stop request right after start (a signal during start-up) cannot be lost.
  for (int i = 0; i < 500 && !svr.is_running(); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  if (!svr.is_running()) return error("the HTTP server did not start listening on " + o.host + ":" + std::to_string(s->port_));
  return s;
}

std::string HttpServer::allowed_hosts() const {
  return impl_ && impl_->hosts ? impl_->hosts->describe() : std::string();
}

HttpServer::~HttpServer() {
  if (!impl_) return;
  impl_->server.stop();
  if (impl_->thread.joinable()) impl_->thread.join();
}

}  // namespace rehab::clinic
