// Routes: the service's health, and a therapist's session (login, logout, me).
#include "clinic/api/route_helpers.hpp"
#include "clinic/api/routes.hpp"
#include "clinic/prescription/json_codec.hpp"
#include "clinic/prescription/timefmt.hpp"

namespace rehab::clinic {

using namespace api;

namespace {

HttpResponse health(const RouteCall& c) {
  json h = c.core.fleet().health();
  h["schema_version"] = c.core.schema_version();
  return ok(h);
}

HttpResponse login(const RouteCall& c) {
  if (c.local) return bad_request("a local console needs no login");
  Body b(c.body);
  b.only({"user", "password"});
  auto user = b.str("user", true);
  auto password = b.str("password", true);
  if (!b.ok()) return bad_request(b.message());
  auto r = c.core.auth().login(*user, *password, c.req.remote);
  if (!r) return from_error(r.error());
  return ok({{"token", r->token},
             {"expires_utc_ns", r->expires_utc_ns},
             {"expires_utc", rx::format_utc(r->expires_utc_ns)},
             {"idle_timeout_s", c.core.options().session_idle.count()},
             {"therapist", rx::to_json(r->therapist)}});
}

HttpResponse logout(const RouteCall& c) {
  if (c.local) return ok({{"logged_out", false}});
  if (auto s = c.core.auth().logout(c.token, c.who); !s) return from_error(s.error());
  return ok({{"logged_out", true}});
}

HttpResponse me(const RouteCall& c) {
  if (c.who.is_local()) return ok({{"id", c.who.actor()}, {"role", "admin"}, {"local", true}});
  auto t = c.core.directory().therapist(c.who, c.who.therapist_id);
  if (!t) return from_error(t.error());
  json j = rx::to_json(*t);
  j["local"] = false;
  return ok(j);
}

}  // namespace

std::vector<Route> routes::session() {
  using enum RouteAuth;
  return {
      {"GET", {"api", "health"}, kOpen, health},
      {"POST", {"api", "login"}, kOpen, login},
      {"POST", {"api", "logout"}, kTherapist, logout},
      {"GET", {"api", "me"}, kTherapist, me},
  };
}

}  // namespace rehab::clinic
