// Route: GET /api/attention[?days=N], the console's home screen in one call
// (clinic/service/attention.hpp): each patient the caller treats with their
// devices' live status, last recorded session and adherence.
#include "clinic/api/route_helpers.hpp"
#include "clinic/api/routes.hpp"
#include "clinic/prescription/json_codec.hpp"
#include "clinic/service/attention.hpp"

namespace rehab::clinic {

using namespace api;

namespace {

HttpResponse attention_overview(const RouteCall& c) {
  for (const auto& [k, v] : c.req.query) {
    if (k != "days") return bad_request("unknown query parameter " + k + " (allowed: days)");
  }
  int days = 7;
  if (auto d = query(c.req, "days")) {
    auto v = to_int(*d);
    if (!v || *v < 1 || *v > 366) return bad_request("days must be a whole number in 1..366, got '" + *d + "'");
    days = static_cast<int>(*v);
  }
  auto rows = attention(c.core, c.who, days);
  if (!rows) return from_error(rows.error());
  json a = json::array();
  for (const PatientAttention& r : *rows) {
    json devices = json::array();
    for (const DeviceStatus& d : r.devices) devices.push_back(status_json(d, c.core.options().time_zone));
    json rxs = json::array();
    for (const rx::PrescriptionVersion& v : r.prescriptions) rxs.push_back(version_brief(v));
    a.push_back({{"patient", rx::to_json(r.patient)},
                 {"devices", devices},
                 {"prescriptions", rxs},
                 {"last_session", r.last_session ? *r.last_session : json(nullptr)},
                 {"sessions_error", r.sessions_error},
                 {"adherence", r.adherence ? *r.adherence : json(nullptr)},
                 {"adherence_error", r.adherence_error}});
  }
  return ok({{"days", days}, {"patients", a}});
}

}  // namespace

std::vector<Route> routes::attention() {
  using enum RouteAuth;
  return {{"GET", {"api", "attention"}, kTherapist, attention_overview}};
}

}  // namespace rehab::clinic
