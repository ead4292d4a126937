#include "clinic/api/route_helpers.hpp"

#include <charconv>

#include "clinic/prescription/json_codec.hpp"
#include "clinic/prescription/timefmt.hpp"
#include "idl/names.hpp"
#include "device/http/boundary.hpp"

namespace rehab::clinic::api {

using rx::Errc;

HttpResponse ok(const json& j, int status) {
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

namespace {
// Names of idl/common.idl enumerations: the platform's one table (idl/names.hpp).
std::string safety_name(std::int32_t v) { return std::string(msg::name(static_cast<msg::SafetyStatus>(v))); }
std::string fault_name(std::int32_t v) { return std::string(msg::name(static_cast<msg::FaultCode>(v))); }
}  // namespace

json version_brief(const rx::PrescriptionVersion& v) {
  json j = {{"id", v.id}, {"version", v.version}, {"active", v.active}, {"delivery", std::string(rx::to_string(v.delivery))},
            {"delivery_reason", v.delivery_reason}, {"patient_id", v.patient_id}};
  j["acked_utc"] = rx::format_utc(v.acked_utc_ns);
  j["issued_utc"] = rx::format_utc(v.issued_utc_ns);
  return j;
}

json status_json(const DeviceStatus& s, const TimeZone& zone) {
  json j = rx::to_json(s.device);
  // A device belongs to no patient and moves between them: its link times
  // are the clinic's, in one zone for every row of the fleet.
  j["last_seen_local"] = zone.format_local(s.device.last_seen_utc_ns, true);
  j["time_zone"] = zone.name();
  j["online"] = s.online;
  j["link"] = s.online ? "online" : s.silent ? "silent" : "offline";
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

}  // namespace rehab::clinic::api
