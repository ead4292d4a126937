#pragma once
// The clinic API's route table: each route is a method, a path pattern, who
// may call it and its handler. ApiRouter (api.hpp) takes the first pattern
// that matches a request's path:
//  - no pattern matches: 401 without a valid session, else 404;
//  - the pattern is open (kOpen: health, login): its method is checked and
//    the handler runs without a session;
//  - otherwise the session is checked first (401), then the method (405
//    with Allow listing the pattern's methods in table order);
// so which error a request gets does not depend on the order its checks are
// written in. A request body (POST, PUT, PATCH) is parsed and bounded
// before any of this (413, 415, 400).
//
// Thread safety: the table is built once and read-only; handlers are
// thread-safe (ClinicCore is).
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "clinic/api/api.hpp"

namespace rehab::clinic {

enum class RouteAuth {
  kOpen,       // no session needed
  kTherapist,  // a logged-in therapist (or a local console)
};

// What a handler gets: the request, its path segments and parsed body, and
// the principal it acts for (default for an open route).
struct RouteCall {
  const HttpRequest& req;
  const std::vector<std::string>& seg;  // {"api", ...}
  const nlohmann::json& body;           // an object; empty without a body
  const Principal& who;
  const std::string& token;  // the session token (empty for a local console)
  ClinicCore& core;
  const std::optional<Principal>& local;  // set when the router acts as a local console
};
using RouteHandler = HttpResponse (*)(const RouteCall&);

struct Route {
  std::string_view method;                // "GET", "POST", ...
  std::vector<std::string_view> pattern;  // path segments; "*" matches any one segment
  RouteAuth auth;
  RouteHandler handler;
};

// Whether a pattern matches path segments (same count, literals equal).
bool matches(const std::vector<std::string_view>& pattern, const std::vector<std::string>& seg);

// The table, in match order (deploy/clinic/README.md, "HTTP API").
const std::vector<Route>& api_routes();

// Its parts, one per file of clinic/api.
namespace routes {
std::vector<Route> session();        // health, login, logout, me (routes_session.cpp)
std::vector<Route> directory();      // therapists, patients (routes_directory.cpp)
std::vector<Route> devices();        // devices, device models (routes_devices.cpp)
std::vector<Route> prescriptions();  // prescriptions, plan files, audit (routes_prescriptions.cpp)
std::vector<Route> sessions();       // recorded sessions, reports, trends (routes_sessions.cpp)
std::vector<Route> calibration();    // a device's calibration: start, progress, accept, reject (routes_calibration.cpp)
std::vector<Route> attention();      // the home screen's overview (routes_attention.cpp)
}  // namespace routes

}  // namespace rehab::clinic
