#pragma once
// Attention: what the console's home screen shows in one call, instead of
// one request per patient (who needs my attention): each patient the
// principal treats, with the devices assigned to them, their prescriptions
// (each with its delivery: a device's refusal shows there), their most recent
// recorded session (headline metrics) and their adherence over the last
// `days` local days and this week (Prescriptions::adherence). Read through the parts' own calls with the same
// principal, so the access rule is theirs (core.hpp): a therapist gets the
// patients they treat and the devices they may see, nothing else.
//
// A part that cannot answer for one patient (the site database missing or
// failing: kUnavailable) leaves its field empty with the reason, the rest of
// the overview is still given.
//
// Thread safety: as the parts (thread-safe); no lock held across the calls.
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "clinic/service/core.hpp"

namespace rehab::clinic {

struct PatientAttention {
  rx::Patient patient;
  std::vector<DeviceStatus> devices;          // assigned to the patient
  std::vector<rx::PrescriptionVersion> prescriptions;  // as Prescriptions::prescriptions of the patient (delivery, reason)
  std::optional<nlohmann::json> last_session;  // as an entry of Sessions::list; nullopt: none or sessions_error
  std::string sessions_error;                  // why there is no last session when it could not be read
  std::optional<nlohmann::json> adherence;     // Prescriptions::adherence(days)
  std::string adherence_error;
};

// days: 1..366 (the caller checks).
Result<std::vector<PatientAttention>> attention(ClinicCore& core, const Principal& p, int days);

}  // namespace rehab::clinic
