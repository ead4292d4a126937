// Routes: prescriptions (validate, issue, read, versions, revoke), plan
// files, and the audit log.
#include "clinic/api/route_helpers.hpp"
#include "clinic/api/routes.hpp"
#include "clinic/prescription/json_codec.hpp"

namespace rehab::clinic {

using namespace api;
using rx::Errc;

namespace {

// Reads a prescription request; empty string on success, else the problem.
std::string prescribe_request(const json& body, PrescribeRequest& r) {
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
}

HttpResponse validate(const RouteCall& c) {
  PrescribeRequest r;
  if (auto problem = prescribe_request(c.body, r); !problem.empty()) return bad_request(problem);
  auto v = c.core.prescriptions().validate(c.who, r);
  if (!v) return from_failure(v.error());
  return ok({{"valid", true}, {"plan", rx::plan_to_document(v->plan)}, {"limits_source", v->caps.source}});
}

HttpResponse list_prescriptions(const RouteCall& c) {
  rx::PrescriptionFilter f{query(c.req, "patient_id"), query(c.req, "device_id")};
  auto vs = c.core.prescriptions().prescriptions(c.who, f);
  if (!vs) return from_error(vs.error());
  json a = json::array();
  for (const auto& v : *vs) a.push_back(rx::to_json(v, false));
  return ok({{"prescriptions", a}});
}

HttpResponse prescribe(const RouteCall& c) {
  PrescribeRequest r;
  if (auto problem = prescribe_request(c.body, r); !problem.empty()) return bad_request(problem);
  auto v = c.core.prescriptions().prescribe(c.who, r);
  if (!v) return from_failure(v.error());
  return ok({{"prescription", rx::to_json(*v, true)}}, 201);
}

HttpResponse get_prescription(const RouteCall& c) {
  auto v = c.core.prescriptions().prescription(c.who, c.seg[2], std::nullopt);
  if (!v) return from_error(v.error());
  return ok(rx::to_json(*v, true));
}

HttpResponse versions(const RouteCall& c) {
  auto h = c.core.prescriptions().history(c.who, c.seg[2]);
  if (!h) return from_error(h.error());
  json a = json::array();
  for (const auto& v : *h) a.push_back(rx::to_json(v, true));
  return ok({{"id", c.seg[2]}, {"versions", a}});
}

HttpResponse get_version(const RouteCall& c) {
  auto num = to_int(c.seg[4]);
  if (!num || *num < 1 || *num > 0xFFFFFFFFLL) return bad_request("version must be a whole number >= 1");
  auto v = c.core.prescriptions().prescription(c.who, c.seg[2], static_cast<std::uint32_t>(*num));
  if (!v) return from_error(v.error());
  return ok(rx::to_json(*v, true));
}

HttpResponse revoke(const RouteCall& c) {
  Body b(c.body);
  b.only({"base_version", "reason"});
  auto base = b.integer("base_version");
  auto reason = b.str("reason", true);
  if (!b.ok()) return bad_request(b.message());
  if (base && (*base < 1 || *base > 0xFFFFFFFFLL)) return bad_request("base_version must be 1 or more");
  std::optional<std::uint32_t> bv;
  if (base) bv = static_cast<std::uint32_t>(*base);
  auto v = c.core.prescriptions().revoke(c.who, c.seg[2], bv, *reason);
  if (!v) return from_error(v.error());
  return ok({{"prescription", rx::to_json(*v, false)}});
}

HttpResponse parse_plan(const RouteCall& c) {
  Body b(c.body);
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

HttpResponse audit(const RouteCall& c) {
  rx::AuditFilter f;
  f.entity_type = query(c.req, "entity_type");
  f.entity_id = query(c.req, "entity_id");
  f.actor = query(c.req, "actor");
  if (auto l = query(c.req, "limit")) {
    auto v = to_int(*l);
    if (!v || *v < 1 || *v > 10000) return bad_request("limit must be a whole number in 1..10000");
    f.limit = static_cast<std::size_t>(*v);
  }
  if (auto a = query(c.req, "after_seq")) {
    auto v = to_int(*a);
    if (!v || *v < 0) return bad_request("after_seq must be a whole number >= 0");
    f.after_seq = *v;
  }
  auto entries = c.core.directory().audit(c.who, f);
  if (!entries) return from_error(entries.error());
  json a = json::array();
  for (const auto& e : *entries) a.push_back(rx::to_json(e));
  return ok({{"entries", a}});
}

}  // namespace

std::vector<Route> routes::prescriptions() {
  using enum RouteAuth;
  // "validate" before "*": the first matching pattern is taken.
  return {
      {"POST", {"api", "prescriptions", "validate"}, kTherapist, validate},
      {"GET", {"api", "prescriptions"}, kTherapist, list_prescriptions},
      {"POST", {"api", "prescriptions"}, kTherapist, prescribe},
      {"GET", {"api", "prescriptions", "*"}, kTherapist, get_prescription},
      {"GET", {"api", "prescriptions", "*", "versions"}, kTherapist, versions},
      {"GET", {"api", "prescriptions", "*", "versions", "*"}, kTherapist, get_version},
      {"POST", {"api", "prescriptions", "*", "revoke"}, kTherapist, revoke},
      {"POST", {"api", "plans", "parse"}, kTherapist, parse_plan},
      {"GET", {"api", "audit"}, kTherapist, audit},
  };
}

}  // namespace rehab::clinic
