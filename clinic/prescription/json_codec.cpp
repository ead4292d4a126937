#include "clinic/prescription/json_codec.hpp"

#include "clinic/prescription/plan.hpp"
#include "clinic/prescription/timefmt.hpp"

namespace rehab::prescription {

using nlohmann::json;

namespace {
void stamp(json& j, const char* name, std::int64_t t) {
  j[std::string(name) + "_utc_ns"] = t;
  j[std::string(name) + "_utc"] = format_utc(t);
}
}  // namespace

json to_json(const Therapist& t) {
  json j = {{"id", t.id}, {"name", t.name}, {"role", std::string(to_string(t.role))}, {"active", t.active},
            {"revision", t.revision}};
  stamp(j, "created", t.created_utc_ns);
  stamp(j, "updated", t.updated_utc_ns);
  return j;
}

json to_json(const Patient& p) {
  json j = {{"id", p.id},
            {"alias", p.alias},
            {"therapist_id", p.therapist_id},
            {"care_team", p.care_team},
            {"time_zone", p.time_zone},
            {"language", p.language},
            {"revision", p.revision}};
  stamp(j, "created", p.created_utc_ns);
  stamp(j, "updated", p.updated_utc_ns);
  return j;
}

json to_json(const PatientIdentity& i) {
  json j = {{"full_name", i.full_name}, {"birth_date", i.birth_date}, {"record_number", i.record_number},
            {"contact", i.contact}};
  stamp(j, "updated", i.updated_utc_ns);
  return j;
}

json to_json(const DeviceReport& r) {
  json limits = json::array();
  for (const auto& l : r.joint_limits)
    limits.push_back({{"lower_si", l.position_si.lower_si},
                      {"upper_si", l.position_si.upper_si},
                      {"max_velocity_si", l.max_velocity_si},
                      {"max_effort_si", l.max_effort_si}});
  return {{"software_version", r.software_version},
          {"hardware_backend", r.hardware_backend},
          {"spindle_geometry_rad", r.spindle_geometry_rad},
          {"ulrr_geometry_m", r.ulrr_geometry_m},
          {"joint_limits", limits},
          {"max_handle_force_N", r.max_handle_force_N},
          {"max_handle_torque_Nm", r.max_handle_torque_Nm},
          {"control_rate_hz", r.control_rate_hz},
          {"state_rate_hz", r.state_rate_hz},
          {"calibration_version", r.calibration_version},
          {"started_utc_ns", r.started_utc_ns}};
}

Result<DeviceReport> device_report_from_json(const json& j) {
  try {
    DeviceReport r;
    r.software_version = j.at("software_version").get<std::string>();
    r.hardware_backend = j.at("hardware_backend").get<std::string>();
    r.spindle_geometry_rad = j.at("spindle_geometry_rad").get<std::array<double, 4>>();
    r.ulrr_geometry_m = j.at("ulrr_geometry_m").get<std::array<double, 6>>();
    const json& limits = j.at("joint_limits");
    if (!limits.is_array() || limits.size() != 3) return error("device report: joint_limits must hold 3 joints");
    for (std::size_t i = 0; i < 3; ++i) {
      r.joint_limits[i].position_si = {limits[i].at("lower_si").get<double>(), limits[i].at("upper_si").get<double>()};
      r.joint_limits[i].max_velocity_si = limits[i].at("max_velocity_si").get<double>();
      r.joint_limits[i].max_effort_si = limits[i].at("max_effort_si").get<double>();
    }
    r.max_handle_force_N = j.at("max_handle_force_N").get<double>();
    r.max_handle_torque_Nm = j.at("max_handle_torque_Nm").get<double>();
    r.control_rate_hz = j.at("control_rate_hz").get<double>();
    r.state_rate_hz = j.at("state_rate_hz").get<double>();
    r.calibration_version = j.at("calibration_version").get<std::uint32_t>();
    r.started_utc_ns = j.at("started_utc_ns").get<std::int64_t>();
    return r;
  } catch (const json::exception& e) {
    return error(std::string("device report is damaged: ") + e.what());
  }
}

json to_json(const Device& d) {
  json j = {{"id", d.id},
            {"model", std::string(to_string(d.model))},
            {"serial", d.serial},
            {"assigned_patient_id", d.assigned_patient_id},
            {"revision", d.revision},
            {"reported", d.report.has_value()}};
  if (d.report) {
    j["report"] = to_json(*d.report);
    j["calibration_version"] = d.report->calibration_version;
    j["software_version"] = d.report->software_version;
  }
  stamp(j, "report", d.report_utc_ns);
  stamp(j, "last_seen", d.last_seen_utc_ns);
  stamp(j, "created", d.created_utc_ns);
  stamp(j, "updated", d.updated_utc_ns);
  return j;
}

json to_json(const PrescriptionVersion& v, bool with_plan) {
  json j = {{"id", v.id},
            {"version", v.version},
            {"issue_seq", v.issue_seq},
            {"patient_id", v.patient_id},
            {"device_id", v.device_id},
            {"therapist_id", v.therapist_id},
            {"active", v.active},
            {"revoke_reason", v.revoke_reason},
            {"model", std::string(to_string(v.plan.model))},
            {"blocks", v.plan.blocks.size()},
            {"sessions_per_week", v.plan.schedule.sessions_per_week},
            {"delivery", std::string(to_string(v.delivery))},
            {"delivery_reason", v.delivery_reason}};
  stamp(j, "issued", v.issued_utc_ns);
  stamp(j, "published", v.published_utc_ns);
  stamp(j, "acked", v.acked_utc_ns);
  if (with_plan) {
    j["plan"] = plan_to_document(v.plan);
    j["source_format"] = v.source_format;
    j["source_text"] = v.source_text;
  }
  return j;
}

json to_json(const SessionReport& s) {
  json j = {{"device_id", s.session.device_id},
            {"session_id", s.session.session_id},
            {"patient_id", s.patient_id},
            {"prescription_id", s.prescription_id},
            {"prescription_version", s.prescription_version},
            {"completed", s.completed},
            {"blocks_completed", s.blocks_completed},
            {"blocks_prescribed", s.blocks_prescribed}};
  stamp(j, "started", s.started_utc_ns);
  stamp(j, "ended", s.ended_utc_ns);
  return j;
}

json to_json(const AuditEntry& e) {
  json detail = json::parse(e.detail, nullptr, /*allow_exceptions=*/false);
  if (detail.is_discarded()) detail = e.detail;
  json j = {{"seq", e.seq},           {"actor", e.actor},         {"action", e.action},
            {"entity_type", e.entity_type}, {"entity_id", e.entity_id}, {"detail", detail}};
  stamp(j, "t", e.t_utc_ns);
  return j;
}

}  // namespace rehab::prescription
