// Routes: therapists and patients (identity, care team, adherence).
#include "clinic/api/route_helpers.hpp"
#include "clinic/api/routes.hpp"
#include "clinic/prescription/json_codec.hpp"

namespace rehab::clinic {

using namespace api;

namespace {

// ---- therapists

HttpResponse list_therapists(const RouteCall& c) {
  auto ts = c.core.directory().therapists(c.who);
  if (!ts) return from_error(ts.error());
  json a = json::array();
  for (const auto& t : *ts) a.push_back(rx::to_json(t));
  return ok({{"therapists", a}});
}

HttpResponse add_therapist(const RouteCall& c) {
  Body b(c.body);
  b.only({"id", "name", "role", "password"});
  auto id = b.str("id", true);
  auto name = b.str("name");
  auto role_s = b.str("role");
  auto password = b.str("password", true);
  if (!b.ok()) return bad_request(b.message());
  auto role = rx::parse_role(role_s.value_or("therapist"));
  if (!role) return bad_request("role must be \"therapist\" or \"admin\", got \"" + *role_s + "\"");
  auto t = c.core.directory().add_therapist(c.who, *id, name.value_or(""), *role, *password);
  if (!t) return from_error(t.error());
  return ok(rx::to_json(*t), 201);
}

HttpResponse get_therapist(const RouteCall& c) {
  auto t = c.core.directory().therapist(c.who, c.seg[2]);
  if (!t) return from_error(t.error());
  return ok(rx::to_json(*t));
}

HttpResponse update_therapist(const RouteCall& c) {
  Body b(c.body);
  b.only({"revision", "name", "role", "active"});
  auto rev = b.integer("revision", true);
  rx::TherapistUpdate u;
  u.id = c.seg[2];
  u.name = b.str("name");
  auto role_s = b.str("role");
  u.active = b.boolean("active");
  if (!b.ok()) return bad_request(b.message());
  if (role_s) {
    u.role = rx::parse_role(*role_s);
    if (!u.role) return bad_request("role must be \"therapist\" or \"admin\", got \"" + *role_s + "\"");
  }
  auto t = c.core.directory().update_therapist(c.who, u, *rev);
  if (!t) return from_error(t.error());
  return ok(rx::to_json(*t));
}

HttpResponse set_password(const RouteCall& c) {
  Body b(c.body);
  b.only({"password", "current_password"});
  auto pw = b.str("password", true);
  auto cur = b.str("current_password");
  if (!b.ok()) return bad_request(b.message());
  auto t = c.core.auth().set_password(c.who, c.seg[2], cur.value_or(""), *pw, c.req.remote);
  if (!t) return from_error(t.error());
  return ok(rx::to_json(*t));
}

// ---- patients

HttpResponse list_patients(const RouteCall& c) {
  auto ps = c.core.directory().patients(c.who);
  if (!ps) return from_error(ps.error());
  json a = json::array();
  for (const auto& p : *ps) a.push_back(rx::to_json(p));
  return ok({{"patients", a}});
}

HttpResponse add_patient(const RouteCall& c) {
  Body b(c.body);
  b.only({"id", "alias", "therapist_id", "identity", "time_zone", "language"});
  NewPatientRequest r;
  r.id = b.str("id").value_or("");
  r.alias = b.str("alias").value_or("");
  r.time_zone = b.str("time_zone").value_or("");
  r.language = b.str("language").value_or("");
  r.therapist_id = b.str("therapist_id").value_or(c.who.is_local() ? "" : c.who.therapist_id);
  const json* ident = b.object("identity");
  if (!b.ok()) return bad_request(b.message());
  if (ident) {
    std::vector<std::string> problems;
    rx::PatientIdentity i;
    identity_from(*ident, i, problems);
    if (!problems.empty()) return bad_request("invalid request: " + problems.front());
    r.identity = i;
  }
  auto p = c.core.directory().add_patient(c.who, r);
  if (!p) return from_error(p.error());
  return ok(rx::to_json(*p), 201);
}

HttpResponse get_patient(const RouteCall& c) {
  const std::string& id = c.seg[2];
  auto p = c.core.directory().patient(c.who, id);
  if (!p) return from_error(p.error());
  json j = rx::to_json(*p);
  // The zone the patient's days are counted in: their own, else the clinic's.
  j["time_zone_in_effect"] = p->time_zone.empty() ? c.core.options().time_zone.name() : p->time_zone;
  auto rxs = c.core.prescriptions().prescriptions(c.who, {id, std::nullopt});
  if (!rxs) return from_error(rxs.error());
  json a = json::array();
  for (const auto& v : *rxs) a.push_back(rx::to_json(v, false));
  j["prescriptions"] = a;
  auto ds = c.core.fleet().devices(c.who);
  if (!ds) return from_error(ds.error());
  json devs = json::array();
  for (const auto& d : *ds)
    if (d.device.assigned_patient_id == id) devs.push_back(d.device.id);
  j["devices"] = devs;
  return ok(j);
}

HttpResponse update_patient(const RouteCall& c) {
  Body b(c.body);
  b.only({"revision", "alias", "therapist_id", "care_team", "time_zone", "language"});
  auto rev = b.integer("revision", true);
  rx::PatientUpdate u;
  u.id = c.seg[2];
  u.alias = b.str("alias");
  u.therapist_id = b.str("therapist_id");
  u.time_zone = b.str("time_zone");
  u.language = b.str("language");
  if (!b.ok()) return bad_request(b.message());
  if (auto team = c.body.find("care_team"); team != c.body.end() && !team->is_null()) {
    if (!team->is_array()) return bad_request("invalid request: care_team: must be an array of therapist ids");
    u.care_team.emplace();
    for (const auto& t : *team) {
      if (!t.is_string()) return bad_request("invalid request: care_team: must be an array of therapist ids");
      u.care_team->push_back(t.get<std::string>());
    }
  }
  auto p = c.core.directory().update_patient(c.who, u, *rev);
  if (!p) return from_error(p.error());
  return ok(rx::to_json(*p));
}

HttpResponse get_identity(const RouteCall& c) {
  auto i = c.core.directory().identity(c.who, c.seg[2]);
  if (!i) return from_error(i.error());
  return ok({{"patient_id", c.seg[2]}, {"identity", *i ? rx::to_json(**i) : json(nullptr)}});
}

HttpResponse set_identity(const RouteCall& c) {
  std::vector<std::string> problems;
  rx::PatientIdentity i;
  identity_from(c.body, i, problems);
  if (!problems.empty()) return bad_request("invalid request: " + problems.front());
  if (auto s = c.core.directory().set_identity(c.who, c.seg[2], i); !s) return from_error(s.error());
  return ok({{"patient_id", c.seg[2]}, {"updated", true}});
}

HttpResponse adherence(const RouteCall& c) {
  int days = 7;
  if (auto d = query(c.req, "days")) {
    auto v = to_int(*d);
    if (!v || *v < 1 || *v > 366) return bad_request("days must be a whole number in 1..366, got '" + *d + "'");
    days = static_cast<int>(*v);
  }
  auto a = c.core.prescriptions().adherence(c.who, c.seg[2], days);
  if (!a) return from_error(a.error());
  return ok(*a);
}

}  // namespace

std::vector<Route> routes::directory() {
  using enum RouteAuth;
  return {
      {"GET", {"api", "therapists"}, kTherapist, list_therapists},
      {"POST", {"api", "therapists"}, kTherapist, add_therapist},
      {"GET", {"api", "therapists", "*"}, kTherapist, get_therapist},
      {"PATCH", {"api", "therapists", "*"}, kTherapist, update_therapist},
      {"POST", {"api", "therapists", "*", "password"}, kTherapist, set_password},
      {"GET", {"api", "patients"}, kTherapist, list_patients},
      {"POST", {"api", "patients"}, kTherapist, add_patient},
      {"GET", {"api", "patients", "*"}, kTherapist, get_patient},
      {"PATCH", {"api", "patients", "*"}, kTherapist, update_patient},
      {"GET", {"api", "patients", "*", "identity"}, kTherapist, get_identity},
      {"PUT", {"api", "patients", "*", "identity"}, kTherapist, set_identity},
      {"GET", {"api", "patients", "*", "adherence"}, kTherapist, adherence},
  };
}

}  // namespace rehab::clinic
