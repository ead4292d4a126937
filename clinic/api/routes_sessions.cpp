// Routes: recorded sessions and their results from the site database
// (ClinicCore::sessions(), clinic/service/sessions.hpp): a patient's
// sessions, one session, its HTML report, a patient's trend and its report.
#include <set>

#include "clinic/api/route_helpers.hpp"
#include "clinic/api/routes.hpp"
#include "clinic/review/review.hpp"

namespace rehab::clinic {

using namespace api;
using rx::Errc;

namespace {

// A refused query value: 400 naming the parameter.
HttpResponse bad_field(const std::string& field, const std::string& problem, const std::string& allowed = "") {
  return error_response(Errc::kInvalid, "invalid query parameter " + field + ": " + problem,
                        {{field, problem, allowed}});
}

// Every query parameter is one of `known`, given once.
std::optional<HttpResponse> only(const HttpRequest& r, std::initializer_list<const char*> known) {
  const std::set<std::string> names(known.begin(), known.end());
  std::string list;
  for (const char* k : known) list += (list.empty() ? "" : ", ") + std::string(k);
  for (const auto& [k, v] : r.query) {
    if (names.count(k) == 0u) return bad_field(k, "unknown query parameter", list);
    if (r.query.count(k) > 1) return bad_field(k, "given more than once");
  }
  return std::nullopt;
}

constexpr const char* kDateForm = "YYYY-MM-DD (the patient's local day) or YYYY-MM-DDTHH:MM:SSZ (UTC)";

// from/to as rehab-review reads them (review::parse_date: a plain `to` date
// includes that whole day); to must lie after from. A plain date is marked
// so the service makes it the patient's local day.
std::optional<HttpResponse> dates(const HttpRequest& r, std::optional<std::int64_t>& from,
                                  std::optional<std::int64_t>& to, bool& from_is_date, bool& to_is_date) {
  if (auto v = query(r, "from")) {
    auto t = review::parse_date(*v, false);
    if (!t) return bad_field("from", t.error().message, kDateForm);
    from = *t;
    from_is_date = v->size() == 10;
  }
  if (auto v = query(r, "to")) {
    auto t = review::parse_date(*v, true);
    if (!t) return bad_field("to", t.error().message, kDateForm);
    to = *t;
    to_is_date = v->size() == 10;
  }
  if (from && to && *to <= *from) return bad_field("to", "must lie after from", "a date after from");
  return std::nullopt;
}

std::optional<HttpResponse> count(const HttpRequest& r, const char* key, std::size_t lo, std::size_t hi,
                                  std::size_t& out) {
  auto v = query(r, key);
  if (!v) return std::nullopt;
  auto n = to_int(*v);
  const std::string range = std::to_string(lo) + ".." + std::to_string(hi);
  if (!n || *n < static_cast<std::int64_t>(lo) || *n > static_cast<std::int64_t>(hi))
    return bad_field(key, "must be a whole number in " + range + ", got '" + *v + "'", range);
  out = static_cast<std::size_t>(*n);
  return std::nullopt;
}

// A report: the review library's self-contained HTML, with a policy that
// lets its inline styles apply and nothing else load or run.
HttpResponse html(const std::string& body, const std::string& name) {
  HttpResponse r;
  r.content_type = "text/html; charset=utf-8";
  r.body = body;
  r.headers.emplace_back("Content-Security-Policy",
                         "default-src 'none'; style-src 'unsafe-inline'; img-src data:; frame-ancestors 'none'; "
                         "base-uri 'none'; form-action 'none'");
  std::string file;
  for (char ch : name) {
    const bool safe = (ch >= 'a' && ch <= 'z') || (ch >= 'A' && ch <= 'Z') || (ch >= '0' && ch <= '9') || ch == '-' ||
                      ch == '_' || ch == '.';
    file += safe ? ch : '_';
  }
  r.headers.emplace_back("Content-Disposition", "inline; filename=\"" + file + ".html\"");
  return r;
}

HttpResponse list_sessions(const RouteCall& c) {
  if (auto e = only(c.req, {"patient", "device", "from", "to", "offset", "limit"})) return *e;
  SessionQuery q;
  auto patient = query(c.req, "patient");
  if (!patient) return bad_field("patient", "required: the patient whose sessions to list");
  q.patient_id = *patient;
  q.device_id = query(c.req, "device");
  if (auto e = dates(c.req, q.from_utc_ns, q.to_utc_ns, q.from_is_date, q.to_is_date)) return *e;
  if (auto e = count(c.req, "offset", 0, 1'000'000, q.offset)) return *e;
  if (auto e = count(c.req, "limit", 1, kMaxSessionPage, q.limit)) return *e;
  auto j = c.core.sessions().list(c.who, q);
  if (!j) return from_error(j.error());
  return ok(*j);
}

HttpResponse show_session(const RouteCall& c) {
  if (auto e = only(c.req, {})) return *e;
  auto j = c.core.sessions().show(c.who, c.seg[2], c.seg[3]);
  if (!j) return from_error(j.error());
  return ok(*j);
}

HttpResponse session_report(const RouteCall& c) {
  if (auto e = only(c.req, {})) return *e;
  auto r = c.core.sessions().report(c.who, c.seg[2], c.seg[3]);
  if (!r) return from_error(r.error());
  return html(*r, "session-" + c.seg[2] + "-" + c.seg[3]);
}

std::optional<HttpResponse> trend_query(const HttpRequest& r, TrendQuery& q) {
  if (auto e = only(r, {"from", "to", "limit"})) return e;
  if (auto e = dates(r, q.from_utc_ns, q.to_utc_ns, q.from_is_date, q.to_is_date)) return e;
  return count(r, "limit", 1, kMaxTrendSessions, q.limit);
}

HttpResponse trend(const RouteCall& c) {
  TrendQuery q;
  if (auto e = trend_query(c.req, q)) return *e;
  auto j = c.core.sessions().trend(c.who, c.seg[2], q);
  if (!j) return from_error(j.error());
  return ok(*j);
}

HttpResponse trend_report(const RouteCall& c) {
  TrendQuery q;
  if (auto e = trend_query(c.req, q)) return *e;
  auto r = c.core.sessions().trend_report(c.who, c.seg[2], q);
  if (!r) return from_error(r.error());
  return html(*r, "patient-" + c.seg[2]);
}

}  // namespace

std::vector<Route> routes::sessions() {
  using enum RouteAuth;
  return {
      {"GET", {"api", "sessions"}, kTherapist, list_sessions},
      {"GET", {"api", "sessions", "*", "*"}, kTherapist, show_session},
      {"GET", {"api", "sessions", "*", "*", "report"}, kTherapist, session_report},
      {"GET", {"api", "patients", "*", "trend"}, kTherapist, trend},
      {"GET", {"api", "patients", "*", "trend", "report"}, kTherapist, trend_report},
  };
}

}  // namespace rehab::clinic
