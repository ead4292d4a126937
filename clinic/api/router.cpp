#include "clinic/api/api.hpp"

#include <algorithm>
#include <charconv>
#include <cstdio>
#include <exception>
#include <new>
#include <set>

#include "clinic/prescription/json_codec.hpp"
#include "clinic/prescription/sqlite_store.hpp"
#include "clinic/prescription/timefmt.hpp"
#include "device/core/document_limits.hpp"
#include "idl/names.hpp"
#include "services/http/boundary.hpp"

namespace rehab::clinic {

using nlohmann::json;
using rx::Errc;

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

HttpResponse ok(const json& j, int status = 200) {
  HttpResponse r;
  r.status = status;
  r.body = http::json_text(j);  // stored text came in as UTF-8, but never trust that at the edge
  return r;
}
HttpResponse from_error(const Error& e) { return error_response(rx::kind(e), e.message); }
HttpResponse from_failure(const Failure& f) { return error_response(rx::kind(f.error), f.error.message, f.fields); }
HttpResponse bad_request(const std::string& m) { return error_response(Errc::kInvalid, m); }

std::vector<std::string> segments(const std::string& path) {
  std::vector<std::string> out;
  std::size_t i = 0;
  while (i < path.size()) {
    const std::size_t j = path.find('/', i);
    const std::string s = path.substr(i, j == std::string::npos ? std::string::npos : j - i);
    if (!s.empty()) out.push_back(s);
    if (j == std::string::npos) break;
    i = j + 1;
  }
  return out;
}

std::optional<std::string> query(const HttpRequest& r, const std::string& key) {
  auto it = r.query.find(key);
  if (it == r.query.end() || it->second.empty()) return std::nullopt;
  return it->second;
}

std::optional<std::int64_t> to_int(const std::string& s) {
  std::int64_t v = 0;
  auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || p != s.data() + s.size()) return std::nullopt;
  return v;
}

// Typed access to a JSON request body; collects every problem.
class Body {
 public:
  explicit Body(const json& j) : j_(j) {}
  std::optional<std::string> str(const std::string& key, bool required = false) {
    auto it = j_.find(key);
    if (it == j_.end() || it->is_null()) {
      if (required) problems_.push_back(key + ": required");
      return std::nullopt;
    }
    if (!it->is_string()) {
      problems_.push_back(key + ": must be a string");
      return std::nullopt;
    }
    return it->get<std::string>();
  }
  std::optional<std::int64_t> integer(const std::string& key, bool required = false) {
    auto it = j_.find(key);
    if (it == j_.end() || it->is_null()) {
      if (required) problems_.push_back(key + ": required");
      return std::nullopt;
    }
    if (!it->is_number_integer() && !it->is_number_unsigned()) {
      problems_.push_back(key + ": must be a whole number");
      return std::nullopt;
    }
    return it->get<std::int64_t>();
  }
  std::optional<bool> boolean(const std::string& key) {
    auto it = j_.find(key);
    if (it == j_.end() || it->is_null()) return std::nullopt;
    if (!it->is_boolean()) {
      problems_.push_back(key + ": must be true or false");
      return std::nullopt;
    }
    return it->get<bool>();
  }
  const json* object(const std::string& key) {
    auto it = j_.find(key);
    if (it == j_.end() || it->is_null()) return nullptr;
    if (!it->is_object()) {
      problems_.push_back(key + ": must be an object");
      return nullptr;
    }
    return &*it;
  }
  // Unknown keys are mistakes of the caller: name them.
  void only(std::initializer_list<const char*> keys) {
    std::set<std::string> known(keys.begin(), keys.end());
    for (auto it = j_.begin(); it != j_.end(); ++it)
      if (known.count(it.key()) == 0u) problems_.push_back(it.key() + ": unknown field");
  }
  bool ok() const { return problems_.empty(); }
  std::string message() const {
    std::string m = "invalid request: ";
    for (std::size_t i = 0; i < problems_.size(); ++i) m += (i ? "; " : "") + problems_[i];
    return m;
  }

 private:
  const json& j_;
  std::vector<std::string> problems_;
};

// Names of idl/common.idl enumerations: the platform's one table (idl/names.hpp).
std::string safety_name(std::int32_t v) { return std::string(msg::name(static_cast<msg::SafetyStatus>(v))); }
std::string fault_name(std::int32_t v) { return std::string(msg::name(static_cast<msg::FaultCode>(v))); }

json version_brief(const rx::PrescriptionVersion& v) {
  json j = {{"id", v.id}, {"version", v.version}, {"active", v.active}, {"delivery", std::string(rx::to_string(v.delivery))},
            {"delivery_reason", v.delivery_reason}, {"patient_id", v.patient_id}};
  j["acked_utc"] = rx::format_utc(v.acked_utc_ns);
  j["issued_utc"] = rx::format_utc(v.issued_utc_ns);
  return j;
}

json status_json(const DeviceStatus& s) {
  json j = rx::to_json(s.device);
  j["online"] = s.online;
  if (s.live && s.live->sequence > 0) {
    j["live"] = {{"mode", std::string(rx::to_string(static_cast<rx::Mode>(s.live->mode)))},
                 {"safety", safety_name(s.live->safety)},
                 {"fault", fault_name(s.live->fault)},
                 {"session_id", s.live->session_id},
                 {"block_index", s.live->block_index},
                 {"repetition", s.live->repetition},
                 {"sequence", s.live->sequence},
                 {"received_utc", rx::format_utc(s.live->received_utc_ns)}};
  } else {
    j["live"] = nullptr;
  }
  j["prescription"] = s.target ? version_brief(*s.target) : json(nullptr);
  j["in_force"] = s.in_force ? version_brief(*s.in_force) : json(nullptr);
  // "recorded" / "not_recorded" / "pending" / "idle" / "offline": whether
  // the running session reaches the site database (the recorder's reports).
  json rec = {{"state", std::string(to_string(s.recording_state))}};
  if (s.recording) {
    rec["recorder_id"] = s.recording->recorder_id;
    rec["last_sequence"] = s.recording->last_sequence;
    rec["last_sample_utc"] = rx::format_utc(s.recording->last_sample_utc_ns);
    rec["stored_utc"] = rx::format_utc(s.recording->stored_utc_ns);
    rec["advanced_utc"] = rx::format_utc(s.recording->advanced_utc_ns);
  }
  j["recording"] = std::move(rec);
  return j;
}

json identity_from(const json& j, rx::PatientIdentity& out, std::vector<std::string>& problems) {
  for (auto it = j.begin(); it != j.end(); ++it) {
    if (!it->is_string()) {
      problems.push_back("identity." + it.key() + ": must be a string");
      continue;
    }
    const std::string v = it->get<std::string>();
    if (it.key() == "full_name") {
      out.full_name = v;
    } else if (it.key() == "birth_date") {
      out.birth_date = v;
    } else if (it.key() == "record_number") {
      out.record_number = v;
    } else if (it.key() == "contact") {
      out.contact = v;
    } else {
      problems.push_back("identity." + it.key() + ": unknown field (full_name, birth_date, record_number, contact)");
    }
  }
  return j;
}

HttpResponse method_not_allowed(const std::string& allow) {
  HttpResponse r = error_response(405, "method_not_allowed", "method not allowed here; allowed: " + allow);
  r.headers.emplace_back("Allow", allow);
  return r;
}

// One line on stderr for an exception that reached the boundary; the
// request's bytes are shown printable only (no control characters or
// escape sequences into a terminal or journal).
void log_internal_error(const HttpRequest& req, const char* what) noexcept {
  try {
    std::string where = req.method + " " + req.path;
    if (where.size() > 200) where.resize(200);
    for (auto& ch : where)
      if (static_cast<unsigned char>(ch) < 0x20 || static_cast<unsigned char>(ch) >= 0x7f) ch = '?';
    std::fprintf(stderr, "rehab-clinic: internal error while handling %s: %s\n", where.c_str(), what);
  } catch (...) {
    std::fprintf(stderr, "rehab-clinic: internal error while handling a request: %s\n", what);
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
  const std::size_t n = seg.size();
  auto is = [&](std::initializer_list<const char*> parts) {
    if (parts.size() != n) return false;
    std::size_t i = 0;
    for (const char* p : parts) {
      if (std::string(p) != "*" && seg[i] != p) return false;
      ++i;
    }
    return true;
  };

  // ---- open endpoints
  if (is({"api", "health"})) {
    if (m != "GET") return method_not_allowed("GET");
    json h = core_.fleet().health();
    h["schema_version"] = core_.schema_version();
    return ok(h);
  }
  if (is({"api", "login"})) {
    if (m != "POST") return method_not_allowed("POST");
    if (local_) return bad_request("a local console needs no login");
    Body b(body);
    b.only({"user", "password"});
    auto user = b.str("user", true);
    auto password = b.str("password", true);
    if (!b.ok()) return bad_request(b.message());
    auto r = core_.auth().login(*user, *password, req.remote);
    if (!r) return from_error(r.error());
    return ok({{"token", r->token},
               {"expires_utc_ns", r->expires_utc_ns},
               {"expires_utc", rx::format_utc(r->expires_utc_ns)},
               {"idle_timeout_s", core_.options().session_idle.count()},
               {"therapist", rx::to_json(r->therapist)}});
  }

  // ---- everything else needs a therapist
  Principal who;
  std::string token;
  if (local_) {
    who = *local_;
  } else {
    if (req.authorization.rfind("Bearer ", 0) == 0) token = req.authorization.substr(7);
    auto p = core_.auth().authenticate(token);
    if (!p) return from_error(p.error());
    who = *p;
  }

  if (is({"api", "logout"})) {
    if (m != "POST") return method_not_allowed("POST");
    if (local_) return ok({{"logged_out", false}});
    if (auto s = core_.auth().logout(token, who); !s) return from_error(s.error());
    return ok({{"logged_out", true}});
  }
  if (is({"api", "me"})) {
    if (m != "GET") return method_not_allowed("GET");
    if (who.is_local()) return ok({{"id", who.actor()}, {"role", "admin"}, {"local", true}});
    auto t = core_.directory().therapist(who, who.therapist_id);
    if (!t) return from_error(t.error());
    json j = rx::to_json(*t);
    j["local"] = false;
    return ok(j);
  }

  // ---- therapists
  if (is({"api", "therapists"})) {
    if (m == "GET") {
      auto ts = core_.directory().therapists(who);
      if (!ts) return from_error(ts.error());
      json a = json::array();
      for (const auto& t : *ts) a.push_back(rx::to_json(t));
      return ok({{"therapists", a}});
    }
    if (m == "POST") {
      Body b(body);
      b.only({"id", "name", "role", "password"});
      auto id = b.str("id", true);
      auto name = b.str("name");
      auto role_s = b.str("role");
      auto password = b.str("password", true);
      if (!b.ok()) return bad_request(b.message());
      auto role = rx::parse_role(role_s.value_or("therapist"));
      if (!role) return bad_request("role must be \"therapist\" or \"admin\", got \"" + *role_s + "\"");
      auto t = core_.directory().add_therapist(who, *id, name.value_or(""), *role, *password);
      if (!t) return from_error(t.error());
      return ok(rx::to_json(*t), 201);
    }
    return method_not_allowed("GET, POST");
  }
  if (is({"api", "therapists", "*"})) {
    if (m == "GET") {
      auto t = core_.directory().therapist(who, seg[2]);
      if (!t) return from_error(t.error());
      return ok(rx::to_json(*t));
    }
    if (m == "PATCH") {
      Body b(body);
      b.only({"revision", "name", "role", "active"});
      auto rev = b.integer("revision", true);
      rx::TherapistUpdate u;
      u.id = seg[2];
      u.name = b.str("name");
      auto role_s = b.str("role");
      u.active = b.boolean("active");
      if (!b.ok()) return bad_request(b.message());
      if (role_s) {
        u.role = rx::parse_role(*role_s);
        if (!u.role) return bad_request("role must be \"therapist\" or \"admin\", got \"" + *role_s + "\"");
      }
      auto t = core_.directory().update_therapist(who, u, *rev);
      if (!t) return from_error(t.error());
      return ok(rx::to_json(*t));
    }
    return method_not_allowed("GET, PATCH");
  }
  if (is({"api", "therapists", "*", "password"})) {
    if (m != "POST") return method_not_allowed("POST");
    Body b(body);
    b.only({"password", "current_password"});
    auto pw = b.str("password", true);
    auto cur = b.str("current_password");
    if (!b.ok()) return bad_request(b.message());
    auto t = core_.auth().set_password(who, seg[2], cur.value_or(""), *pw, req.remote);
    if (!t) return from_error(t.error());
    return ok(rx::to_json(*t));
  }

  // ---- patients
  if (is({"api", "patients"})) {
    if (m == "GET") {
      auto ps = core_.directory().patients(who);
      if (!ps) return from_error(ps.error());
      json a = json::array();
      for (const auto& p : *ps) a.push_back(rx::to_json(p));
      return ok({{"patients", a}});
    }
    if (m == "POST") {
      Body b(body);
      b.only({"id", "alias", "therapist_id", "identity"});
      NewPatientRequest r;
      r.id = b.str("id").value_or("");
      r.alias = b.str("alias").value_or("");
      r.therapist_id = b.str("therapist_id").value_or(who.is_local() ? "" : who.therapist_id);
      const json* ident = b.object("identity");
      if (!b.ok()) return bad_request(b.message());
      if (ident) {
        std::vector<std::string> problems;
        rx::PatientIdentity i;
        identity_from(*ident, i, problems);
        if (!problems.empty()) return bad_request("invalid request: " + problems.front());
        r.identity = i;
      }
      auto p = core_.directory().add_patient(who, r);
      if (!p) return from_error(p.error());
      return ok(rx::to_json(*p), 201);
    }
    return method_not_allowed("GET, POST");
  }
  if (is({"api", "patients", "*"})) {
    const std::string& id = seg[2];
    if (m == "GET") {
      auto p = core_.directory().patient(who, id);
      if (!p) return from_error(p.error());
      json j = rx::to_json(*p);
      auto rxs = core_.prescriptions().prescriptions(who, {id, std::nullopt});
      if (!rxs) return from_error(rxs.error());
      json a = json::array();
      for (const auto& v : *rxs) a.push_back(rx::to_json(v, false));
      j["prescriptions"] = a;
      auto ds = core_.fleet().devices(who);
      if (!ds) return from_error(ds.error());
      json devs = json::array();
      for (const auto& d : *ds)
        if (d.device.assigned_patient_id == id) devs.push_back(d.device.id);
      j["devices"] = devs;
      return ok(j);
    }
    if (m == "PATCH") {
      Body b(body);
      b.only({"revision", "alias", "therapist_id", "care_team"});
      auto rev = b.integer("revision", true);
      rx::PatientUpdate u;
      u.id = id;
      u.alias = b.str("alias");
      u.therapist_id = b.str("therapist_id");
      if (!b.ok()) return bad_request(b.message());
      if (auto team = body.find("care_team"); team != body.end() && !team->is_null()) {
        if (!team->is_array()) return bad_request("invalid request: care_team: must be an array of therapist ids");
        u.care_team.emplace();
        for (const auto& t : *team) {
          if (!t.is_string()) return bad_request("invalid request: care_team: must be an array of therapist ids");
          u.care_team->push_back(t.get<std::string>());
        }
      }
      auto p = core_.directory().update_patient(who, u, *rev);
      if (!p) return from_error(p.error());
      return ok(rx::to_json(*p));
    }
    return method_not_allowed("GET, PATCH");
  }
  if (is({"api", "patients", "*", "identity"})) {
    if (m == "GET") {
      auto i = core_.directory().identity(who, seg[2]);
      if (!i) return from_error(i.error());
      return ok({{"patient_id", seg[2]}, {"identity", *i ? rx::to_json(**i) : json(nullptr)}});
    }
    if (m == "PUT") {
      std::vector<std::string> problems;
      rx::PatientIdentity i;
      identity_from(body, i, problems);
      if (!problems.empty()) return bad_request("invalid request: " + problems.front());
      if (auto s = core_.directory().set_identity(who, seg[2], i); !s) return from_error(s.error());
      return ok({{"patient_id", seg[2]}, {"updated", true}});
    }
    return method_not_allowed("GET, PUT");
  }
  if (is({"api", "patients", "*", "adherence"})) {
    if (m != "GET") return method_not_allowed("GET");
    int days = 7;
    if (auto d = query(req, "days")) {
      auto v = to_int(*d);
      if (!v || *v < 1 || *v > 366) return bad_request("days must be a whole number in 1..366, got '" + *d + "'");
      days = static_cast<int>(*v);
    }
    auto a = core_.prescriptions().adherence(who, seg[2], days);
    if (!a) return from_error(a.error());
    return ok(*a);
  }

  // ---- devices
  if (is({"api", "devices"})) {
    if (m == "GET") {
      auto ds = core_.fleet().devices(who);
      if (!ds) return from_error(ds.error());
      json a = json::array();
      for (const auto& d : *ds) a.push_back(status_json(d));
      return ok({{"devices", a}});
    }
    if (m == "POST") {
      Body b(body);
      b.only({"id", "model", "serial"});
      auto id = b.str("id", true);
      auto model_s = b.str("model", true);
      auto serial = b.str("serial");
      if (!b.ok()) return bad_request(b.message());
      auto model = rx::parse_device_model(*model_s);
      if (!model) return bad_request("model must be \"spindle\" or \"ulrr\", got \"" + *model_s + "\"");
      auto d = core_.directory().register_device(who, *id, *model, serial.value_or(""));
      if (!d) return from_error(d.error());
      return ok(rx::to_json(*d), 201);
    }
    return method_not_allowed("GET, POST");
  }
  if (is({"api", "devices", "*"})) {
    if (m != "GET") return method_not_allowed("GET");
    auto d = core_.fleet().device(who, seg[2]);
    if (!d) return from_error(d.error());
    return ok(status_json(*d));
  }
  if (is({"api", "devices", "*", "assign"})) {
    if (m != "POST") return method_not_allowed("POST");
    Body b(body);
    b.only({"patient_id", "revision"});
    auto patient = b.str("patient_id", true);
    auto rev = b.integer("revision");
    if (!b.ok()) return bad_request(b.message());
    auto d = core_.directory().assign_device(who, seg[2], *patient, rev);
    if (!d) return from_error(d.error());
    return ok(rx::to_json(*d));
  }
  if (is({"api", "devices", "*", "schema"})) {
    if (m != "GET") return method_not_allowed("GET");
    auto caps = core_.directory().device_caps(who, seg[2]);
    if (!caps) return from_error(caps.error());
    return ok(rx::plan_schema(*caps));
  }
  if (is({"api", "models", "*", "schema"})) {
    if (m != "GET") return method_not_allowed("GET");
    auto model = rx::parse_device_model(seg[2]);
    if (!model) return error_response(Errc::kNotFound, "unknown device model '" + seg[2] + "' (spindle, ulrr)");
    return ok(rx::plan_schema(rx::default_caps(*model)));
  }

  // ---- prescriptions
  // Reads a prescription request; empty string on success, else the problem.
  auto prescribe_request = [&](PrescribeRequest& r) -> std::string {
    Body b(body);
    b.only({"patient_id", "device_id", "prescription_id", "base_version", "plan", "plan_text", "plan_format"});
    r.patient_id = b.str("patient_id", true).value_or("");
    r.device_id = b.str("device_id", true).value_or("");
    r.prescription_id = b.str("prescription_id").value_or("");
    auto base = b.integer("base_version");
    if (const json* p = b.object("plan")) r.plan = *p;
    r.plan_text = b.str("plan_text").value_or("");
    r.plan_format = b.str("plan_format").value_or("");
    if (!b.ok()) return b.message();
    if (base) {
      if (*base < 1 || *base > 0xFFFFFFFFLL) return "invalid request: base_version must be 1 or more";
      r.base_version = static_cast<std::uint32_t>(*base);
    }
    return {};
  };
  if (is({"api", "prescriptions", "validate"})) {
    if (m != "POST") return method_not_allowed("POST");
    PrescribeRequest r;
    if (auto problem = prescribe_request(r); !problem.empty()) return bad_request(problem);
    auto v = core_.prescriptions().validate(who, r);
    if (!v) return from_failure(v.error());
    return ok({{"valid", true}, {"plan", rx::plan_to_document(v->plan)}, {"limits_source", v->caps.source}});
  }
  if (is({"api", "prescriptions"})) {
    if (m == "GET") {
      rx::PrescriptionFilter f{query(req, "patient_id"), query(req, "device_id")};
      auto vs = core_.prescriptions().prescriptions(who, f);
      if (!vs) return from_error(vs.error());
      json a = json::array();
      for (const auto& v : *vs) a.push_back(rx::to_json(v, false));
      return ok({{"prescriptions", a}});
    }
    if (m == "POST") {
      PrescribeRequest r;
      if (auto problem = prescribe_request(r); !problem.empty()) return bad_request(problem);
      auto v = core_.prescriptions().prescribe(who, r);
      if (!v) return from_failure(v.error());
      return ok({{"prescription", rx::to_json(*v, true)}}, 201);
    }
    return method_not_allowed("GET, POST");
  }
  if (is({"api", "prescriptions", "*"})) {
    if (m != "GET") return method_not_allowed("GET");
    auto v = core_.prescriptions().prescription(who, seg[2], std::nullopt);
    if (!v) return from_error(v.error());
    return ok(rx::to_json(*v, true));
  }
  if (is({"api", "prescriptions", "*", "versions"})) {
    if (m != "GET") return method_not_allowed("GET");
    auto h = core_.prescriptions().history(who, seg[2]);
    if (!h) return from_error(h.error());
    json a = json::array();
    for (const auto& v : *h) a.push_back(rx::to_json(v, true));
    return ok({{"id", seg[2]}, {"versions", a}});
  }
  if (is({"api", "prescriptions", "*", "versions", "*"})) {
    if (m != "GET") return method_not_allowed("GET");
    auto num = to_int(seg[4]);
    if (!num || *num < 1 || *num > 0xFFFFFFFFLL) return bad_request("version must be a whole number >= 1");
    auto v = core_.prescriptions().prescription(who, seg[2], static_cast<std::uint32_t>(*num));
    if (!v) return from_error(v.error());
    return ok(rx::to_json(*v, true));
  }
  if (is({"api", "prescriptions", "*", "revoke"})) {
    if (m != "POST") return method_not_allowed("POST");
    Body b(body);
    b.only({"base_version", "reason"});
    auto base = b.integer("base_version");
    auto reason = b.str("reason", true);
    if (!b.ok()) return bad_request(b.message());
    if (base && (*base < 1 || *base > 0xFFFFFFFFLL)) return bad_request("base_version must be 1 or more");
    std::optional<std::uint32_t> bv;
    if (base) bv = static_cast<std::uint32_t>(*base);
    auto v = core_.prescriptions().revoke(who, seg[2], bv, *reason);
    if (!v) return from_error(v.error());
    return ok({{"prescription", rx::to_json(*v, false)}});
  }
  if (is({"api", "plans", "parse"})) {
    if (m != "POST") return method_not_allowed("POST");
    Body b(body);
    b.only({"plan_text", "plan_format"});
    auto text = b.str("plan_text", true);
    auto fmt_s = b.str("plan_format", true);
    if (!b.ok()) return bad_request(b.message());
    auto fmt = rx::parse_plan_format(*fmt_s);
    if (!fmt) return bad_request("plan_format must be \"toml\" or \"json\"");
    auto d = rx::read_plan_document(*text, *fmt);
    if (!d) return error_response(Errc::kValidation, "the plan file is malformed: " + d.error().front().message, d.error());
    return ok({{"plan", *d}});
  }

  // ---- audit
  if (is({"api", "audit"})) {
    if (m != "GET") return method_not_allowed("GET");
    rx::AuditFilter f;
    f.entity_type = query(req, "entity_type");
    f.entity_id = query(req, "entity_id");
    f.actor = query(req, "actor");
    if (auto l = query(req, "limit")) {
      auto v = to_int(*l);
      if (!v || *v < 1 || *v > 10000) return bad_request("limit must be a whole number in 1..10000");
      f.limit = static_cast<std::size_t>(*v);
    }
    if (auto a = query(req, "after_seq")) {
      auto v = to_int(*a);
      if (!v || *v < 0) return bad_request("after_seq must be a whole number >= 0");
      f.after_seq = *v;
    }
    auto entries = core_.directory().audit(who, f);
    if (!entries) return from_error(entries.error());
    json a = json::array();
    for (const auto& e : *entries) a.push_back(rx::to_json(e));
    return ok({{"entries", a}});
  }
  return error_response(Errc::kNotFound, "no such API endpoint: " + m + " " + req.path);
}

}  // namespace rehab::clinic
