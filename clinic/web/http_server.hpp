#pragma once
// rehab-clinic's HTTP server (cpp-httplib): the JSON API under /api/ (ApiRouter)
// and the web console's page (plain HTML/JS/CSS embedded into the binary at
// build time, or read from a directory such as clinic/web/ for development).
// Nothing is fetched from the network: the page's Content-Security-Policy
// allows only this origin.
//
// Binds to 127.0.0.1 by default; another address must be asked for
// explicitly (allow_remote), and then needs TLS (tls_cert_file and
// tls_key_file: HTTPS, http::TlsContext) unless insecure_http says plain
// HTTP is wanted there (a trusted network, or a TLS proxy in front). With
// TLS every response carries Strict-Transport-Security, and a cookie a
// route sets is Secure, HttpOnly, SameSite=Strict (http::session_cookie).
//
// Hostile input: a request whose Host is not allowed is answered 421 (DNS
// rebinding), one without Host 400; page paths stay inside web_dir
// (resolve_static_file); connections are bounded (http::BoundedServer:
// 5 s idle, 3 s without a byte, 10 s for a whole request, `threads`
// connections at once, more answered 503); every error body is JSON.
//
// Thread safety: start() and the destructor from one thread; each
// connection is served by a thread of its own (at most `threads`).
#include <memory>
#include <string>
#include <vector>

#include "clinic/api/api.hpp"

namespace rehab::clinic {

struct HttpServerOptions {
  std::string host = "127.0.0.1";
  int port = 8470;  // 0: any free port (tests)
  bool allow_remote = false;
  std::string web_dir;  // empty: the embedded page
  // Host header values answered besides the listen address (and the loopback
  // names when it is loopback or a wildcard): "name" (any port) or "name:port".
  std::vector<std::string> allowed_hosts;
  int threads = 64;  // connections served at once, one thread each (1..1024)
  // HTTPS: the certificate (chain, PEM) and its key (PEM, mode 0600).
  std::string tls_cert_file;
  std::string tls_key_file;
  bool insecure_http = false;  // allow_remote without TLS
};

// Why `o` may not listen where it asks (empty: it may): a non-loopback
// address without allow_remote, or without TLS and insecure_http. The
// messages name the options of rehab-clinic.
std::string check_listen_policy(const HttpServerOptions& o);

class HttpServer {
 public:
  static Result<std::unique_ptr<HttpServer>> start(ApiRouter& router, const HttpServerOptions& options);
  ~HttpServer();
  HttpServer(const HttpServer&) = delete;
  HttpServer& operator=(const HttpServer&) = delete;
  int port() const { return port_; }
  const std::string& host() const { return host_; }
  bool tls() const { return tls_; }
  // The Host header values answered, e.g. "127.0.0.1:8470, localhost:8470, ...".
  std::string allowed_hosts() const;

 private:
  struct Impl;
  HttpServer() = default;
  std::unique_ptr<Impl> impl_;
  int port_ = 0;
  std::string host_;
  bool tls_ = false;
};

// True for 127.0.0.0/8, ::1 and "localhost".
bool is_loopback(const std::string& host);

}  // namespace rehab::clinic
