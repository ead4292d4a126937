#pragma once
// JSON forms of the domain records, as the HTTP API returns them (and the
// SQLite store keeps a DeviceReport). Times appear twice: *_utc_ns and an
// ISO 8601 string *_utc for people. Identifying patient details have their
// own function and never appear in the other forms.
#include <nlohmann/json.hpp>

#include "clinic/prescription/domain.hpp"
#include "device/core/result.hpp"

namespace rehab::prescription {

nlohmann::json to_json(const Therapist& t);
nlohmann::json to_json(const Patient& p);
nlohmann::json to_json(const PatientIdentity& i);
nlohmann::json to_json(const DeviceReport& r);
Result<DeviceReport> device_report_from_json(const nlohmann::json& j);
nlohmann::json to_json(const Device& d);
// with_plan: include the plan document (human units) and the source text.
nlohmann::json to_json(const PrescriptionVersion& v, bool with_plan);
nlohmann::json to_json(const SessionReport& s);
nlohmann::json to_json(const AuditEntry& e);

}  // namespace rehab::prescription
