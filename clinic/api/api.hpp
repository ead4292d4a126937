#pragma once
// The clinic's HTTP JSON API as a plain function from request to response,
// independent of the HTTP library: rehab-clinic serves it over HTTP
// (http_server.hpp) and rehab-console --db calls it in-process, so the web
// console, the CLI and the local mode share one implementation.
//
// Every response body is JSON. Errors have one shape:
//   {"error": {"status": 422, "code": "validation_failed", "message": "...",
//              "fields": [{"path": "blocks[2].speed_mm_s", "message": "...", "allowed": "..."}]}}
// Status codes: 400 malformed request, 401 not logged in / session expired,
// 403 not allowed, 404 unknown entity or route, 405 method not allowed,
// 409 conflict (optimistic version, assignment), 413 body too large,
// 415 body not JSON, 422 prescription validation failed, 429 too many failed
// logins, 500 storage failure or internal error, 503 dependency down.
// Endpoints: docs/ in deploy/clinic/README.md ("HTTP API").
//
// Thread safety: handle() is thread-safe (ClinicCore is).
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "clinic/service/core.hpp"

namespace rehab::clinic {

struct HttpRequest {
  std::string method;  // "GET", "POST", ...
  std::string path;    // "/api/patients/P-1"
  std::multimap<std::string, std::string> query;
  std::string body;
  std::string content_type;
  std::string authorization;  // the Authorization header
  std::string remote;         // peer address, for the audit log
};

struct HttpResponse {
  int status = 200;
  std::string content_type = "application/json";
  std::string body;
  std::vector<std::pair<std::string, std::string>> headers;
};

// Largest request body accepted.
inline constexpr std::size_t kMaxRequestBytes = 1024 * 1024;

int http_status(rx::Errc e) noexcept;
const char* error_code_name(rx::Errc e) noexcept;
// {"error": {...}} for an error (and its field errors). Every error body of
// the API and of the HTTP server is made here: the message may hold any
// bytes (those that are not UTF-8 become U+FFFD), it never throws for them.
HttpResponse error_response(rx::Errc e, const std::string& message, const rx::FieldErrors& fields = {});
// The same with an HTTP status and code of its own (405, 413, 415, 421, ...).
HttpResponse error_response(int status, const std::string& code, const std::string& message,
                            const rx::FieldErrors& fields = {});

// The API's routes are a table (clinic/api/routes.hpp); handle() parses and
// bounds the body, finds the route, checks the session and the method.
class ApiRouter {
 public:
  // local: every request acts as this principal without a token (a local
  // console with file access to the database).
  explicit ApiRouter(ClinicCore& core, std::optional<Principal> local = std::nullopt);
  // Never throws: an exception from a handler, the store or the JSON library
  // is answered 500 {"error": {"code": "internal_error"}} and logged on stderr.
  HttpResponse handle(const HttpRequest& request) noexcept;

 private:
  HttpResponse route(const HttpRequest& request);
  // The route table (routes.hpp): authentication, method, handler.
  HttpResponse dispatch(const HttpRequest& request, const std::vector<std::string>& seg, const nlohmann::json& body);

  ClinicCore& core_;
  std::optional<Principal> local_;
};

}  // namespace rehab::clinic
