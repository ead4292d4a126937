// Routes: devices (registration, status, assignment, plan schema) and the
// plan schema of a device model.
#include "clinic/api/route_helpers.hpp"
#include "clinic/api/routes.hpp"
#include "clinic/prescription/json_codec.hpp"

namespace rehab::clinic {

using namespace api;
using rx::Errc;

namespace {

HttpResponse list_devices(const RouteCall& c) {
  auto ds = c.core.fleet().devices(c.who);
  if (!ds) return from_error(ds.error());
  json a = json::array();
  for (const auto& d : *ds) a.push_back(status_json(d, c.core.options().time_zone));
  return ok({{"devices", a}});
}

HttpResponse register_device(const RouteCall& c) {
  Body b(c.body);
  b.only({"id", "model", "serial"});
  auto id = b.str("id", true);
  auto model_s = b.str("model", true);
  auto serial = b.str("serial");
  if (!b.ok()) return bad_request(b.message());
  auto model = rx::parse_device_model(*model_s);
  if (!model) return bad_request("model must be \"spindle\" or \"ulrr\", got \"" + *model_s + "\"");
  auto d = c.core.directory().register_device(c.who, *id, *model, serial.value_or(""));
  if (!d) return from_error(d.error());
  return ok(rx::to_json(*d), 201);
}

HttpResponse get_device(const RouteCall& c) {
  auto d = c.core.fleet().device(c.who, c.seg[2]);
  if (!d) return from_error(d.error());
  return ok(status_json(*d, c.core.options().time_zone));
}

HttpResponse assign_device(const RouteCall& c) {
  Body b(c.body);
  b.only({"patient_id", "revision"});
  auto patient = b.str("patient_id", true);
  auto rev = b.integer("revision");
  if (!b.ok()) return bad_request(b.message());
  auto d = c.core.directory().assign_device(c.who, c.seg[2], *patient, rev);
  if (!d) return from_error(d.error());
  return ok(rx::to_json(*d));
}

HttpResponse device_schema(const RouteCall& c) {
  auto caps = c.core.directory().device_caps(c.who, c.seg[2]);
  if (!caps) return from_error(caps.error());
  return ok(rx::plan_schema(*caps));
}

HttpResponse model_schema(const RouteCall& c) {
  auto model = rx::parse_device_model(c.seg[2]);
  if (!model) return error_response(Errc::kNotFound, "unknown device model '" + c.seg[2] + "' (spindle, ulrr)");
  return ok(rx::plan_schema(rx::default_caps(*model)));
}

}  // namespace

std::vector<Route> routes::devices() {
  using enum RouteAuth;
  return {
      {"GET", {"api", "devices"}, kTherapist, list_devices},
      {"POST", {"api", "devices"}, kTherapist, register_device},
      {"GET", {"api", "devices", "*"}, kTherapist, get_device},
      {"POST", {"api", "devices", "*", "assign"}, kTherapist, assign_device},
      {"GET", {"api", "devices", "*", "schema"}, kTherapist, device_schema},
      {"GET", {"api", "models", "*", "schema"}, kTherapist, model_schema},
  };
}

}  // namespace rehab::clinic
