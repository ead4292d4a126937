#include "clinic/api/api.hpp"

#include <algorithm>
#include <charconv>
#include <cstdio>
#include <exception>
#include <new>
#include <set>

#include "clinic/api/route_helpers.hpp"
#include "clinic/api/routes.hpp"
#include "clinic/prescription/json_codec.hpp"
#include "device/core/document_limits.hpp"
#include "device/core/log.hpp"
#include "device/http/boundary.hpp"

namespace rehab::clinic {

using nlohmann::json;
using rx::Errc;
using api::bad_request;
using api::from_error;
using api::method_not_allowed;
using api::segments;

int http_status(Errc e) noexcept {
  switch (e) {
    case Errc::kOk: return 200;
    case Errc::kInvalid: return 400;
    case Errc::kValidation: return 422;
    case Errc::kNotFound: return 404;
    case Errc::kConflict: return 409;
    case Errc::kUnauthorized: return 401;
    case Errc::kForbidden: return 403;
    case Errc::kThrottled: return 429;
    case Errc::kStorage: return 500;
    case Errc::kUnavailable: return 503;
  }
  return 500;
}

const char* error_code_name(Errc e) noexcept {
  switch (e) {
    case Errc::kOk: return "ok";
    case Errc::kInvalid: return "bad_request";
    case Errc::kValidation: return "validation_failed";
    case Errc::kNotFound: return "not_found";
    case Errc::kConflict: return "conflict";
    case Errc::kUnauthorized: return "unauthorized";
    case Errc::kForbidden: return "forbidden";
    case Errc::kThrottled: return "too_many_attempts";
    case Errc::kStorage: return "storage_error";
    case Errc::kUnavailable: return "unavailable";
  }
  return "internal_error";
}

HttpResponse error_response(int status, const std::string& code, const std::string& message,
                            const rx::FieldErrors& fields) {
  json err = {{"status", status}, {"code", code}, {"message", message}};
  if (!fields.empty()) err["fields"] = rx::to_json(fields);
  HttpResponse r;
  r.status = status;
  // Messages quote paths, queries and ids of the request: any bytes.
  r.body = http::json_text(json({{"error", err}}));
  return r;
}

HttpResponse error_response(Errc e, const std::string& message, const rx::FieldErrors& fields) {
  HttpResponse r = error_response(http_status(e), error_code_name(e), message, fields);
  if (e == Errc::kUnauthorized) r.headers.emplace_back("WWW-Authenticate", "Bearer realm=\"rehab-clinic\"");
  return r;
}

namespace {

// One line on stderr for an exception that reached the boundary; the
// request's bytes are shown printable only (no control characters or
// escape sequences into a terminal or journal).
void log_internal_error(const HttpRequest& req, const char* what) noexcept {
  try {
    std::string where = req.method + " " + req.path;
    if (where.size() > 200) where.resize(200);
    for (auto& ch : where)
      if (static_cast<unsigned char>(ch) < 0x20 || static_cast<unsigned char>(ch) >= 0x7f) ch = '?';
    log::error("internal error while handling %s: %s", where.c_str(), what);
  } catch (...) {
    // Formatting failed (no memory): the bare message, still one line.
    try {
      log::error("internal error while handling a request: %s", what);
    } catch (...) {
    }
  }
}

}  // namespace

ApiRouter::ApiRouter(ClinicCore& core, std::optional<Principal> local) : core_(core), local_(std::move(local)) {}

HttpResponse ApiRouter::handle(const HttpRequest& req) noexcept {
  // Nothing escapes a request: whatever a handler, the JSON library or the
  // store throws is answered 500 (the client gets no internals) and logged.
  try {
    return route(req);
  } catch (const std::bad_alloc&) {
    log_internal_error(req, "out of memory");
  } catch (const std::exception& e) {
    log_internal_error(req, e.what());
  } catch (...) {
    log_internal_error(req, "unknown exception");
  }
  try {
    return error_response(500, "internal_error", "internal error while handling the request");
  } catch (...) {
    HttpResponse r;  // no memory even for the message: an empty 500
    r.status = 500;
    return r;
  }
}

HttpResponse ApiRouter::route(const HttpRequest& req) {
  const auto seg = segments(req.path);
  if (seg.empty() || seg[0] != "api") return error_response(Errc::kNotFound, "no such page: " + req.path);
  const std::string& m = req.method;
  const bool has_body = m == "POST" || m == "PUT" || m == "PATCH";
  json body = json::object();
  if (has_body) {
    if (req.body.size() > kMaxRequestBytes)
      return error_response(413, "payload_too_large",
                            "request body larger than " + std::to_string(kMaxRequestBytes) + " bytes");
    // JSON only, and said so: a form or multipart body (a cross-site page
    // can send those without asking) is refused even when it parses as
    // nothing at all; a body-less request may name no type.
    if ((!req.body.empty() || !req.content_type.empty()) && !http::is_json_media_type(req.content_type))
      return error_response(415, "unsupported_media_type",
                            "the request body must be JSON (Content-Type: application/json or application/json; "
                            "charset=utf-8), got " +
                                (req.content_type.empty() ? std::string("none") : "\"" + req.content_type + "\""));
    if (!req.body.empty()) {
      // Limits before the tree is built: nesting that the parser accepts
      // would overflow the stack in any recursive copy or walk after it.
      if (auto lim = doc::check_json(req.body, doc::kRequestBody); !lim)
        return bad_request("the request body is refused: " + lim.error().describe());
      body = json::parse(req.body, nullptr, false);
      if (body.is_discarded()) return bad_request("the request body is not valid JSON");
      if (!body.is_object()) return bad_request("the request body must be a JSON object");
    }
  }
  return dispatch(req, seg, body);
}

HttpResponse ApiRouter::dispatch(const HttpRequest& req, const std::vector<std::string>& seg, const json& body) {
  // The first pattern that matches the path decides who may call it.
  const Route* found = nullptr;
  for (const Route& r : api_routes())
    if (matches(r.pattern, seg)) {
      found = &r;
      break;
    }
  Principal who;
  std::string token;
  if (found == nullptr || found->auth != RouteAuth::kOpen) {
    // Everything but the open routes needs a therapist, an unknown path too
    // (no 404 that tells a caller without a session which paths exist).
    if (local_) {
      who = *local_;
    } else {
      if (req.authorization.rfind("Bearer ", 0) == 0) token = req.authorization.substr(7);
      auto p = core_.auth().authenticate(token);
      if (!p) return from_error(p.error());
      who = *p;
    }
  }
  if (found == nullptr) return error_response(Errc::kNotFound, "no such API endpoint: " + req.method + " " + req.path);
  const RouteCall call{req, seg, body, who, token, core_, local_};
  std::string allow;
  for (const Route& r : api_routes()) {
    if (r.pattern != found->pattern) continue;
    if (r.method == req.method) return r.handler(call);
    allow += (allow.empty() ? "" : ", ") + std::string(r.method);
  }
  return method_not_allowed(allow);
}

bool matches(const std::vector<std::string_view>& pattern, const std::vector<std::string>& seg) {
  if (pattern.size() != seg.size()) return false;
  for (std::size_t i = 0; i < seg.size(); ++i)
    if (pattern[i] != "*" && pattern[i] != seg[i]) return false;
  return true;
}

const std::vector<Route>& api_routes() {
  static const std::vector<Route> table = [] {
    std::vector<Route> all;
    for (auto part : {routes::session, routes::directory, routes::devices, routes::prescriptions, routes::sessions,
                      routes::calibration, routes::attention})
      for (Route& r : part()) all.push_back(std::move(r));
    return all;
  }();
  return table;
}

}  // namespace rehab::clinic
