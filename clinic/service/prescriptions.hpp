#pragma once
// Prescriptions: validating, issuing and revoking prescription versions for
// a patient on a device, reading them, and adherence (sessions done against
// sessions prescribed, from the recorder's session summaries).
//  - Validation: a prescription is validated against the target device's
//    capabilities (DeviceInfo or built-in defaults) and its own patient
//    limits before anything is stored; failures list every offending field.
//  - Every call applies the access rule (clinic/service/core.hpp).
//  - A new version or a revocation is handed to Deliveries as its device's
//    new target (the DDS link publishes it).
//
// Thread safety: every public member is thread-safe (the store lock of
// ServiceContext).
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "clinic/service/context.hpp"
#include "clinic/service/deliveries.hpp"

namespace rehab::clinic {

class Prescriptions {
 public:
  Prescriptions(ServiceContext& c, Deliveries& deliveries) : c_(c), deliveries_(deliveries) {}
  Prescriptions(const Prescriptions&) = delete;
  Prescriptions& operator=(const Prescriptions&) = delete;

  Outcome<ValidatedPlan> validate(const Principal& p, const PrescribeRequest& r);
  Outcome<rx::PrescriptionVersion> prescribe(const Principal& p, const PrescribeRequest& r);
  Result<rx::PrescriptionVersion> revoke(const Principal& p, const std::string& id,
                                         std::optional<std::uint32_t> base_version, const std::string& reason);
  Result<rx::PrescriptionVersion> prescription(const Principal& p, const std::string& id,
                                               std::optional<std::uint32_t> version);
  Result<std::vector<rx::PrescriptionVersion>> history(const Principal& p, const std::string& id);
  Result<std::vector<rx::PrescriptionVersion>> prescriptions(const Principal& p, const rx::PrescriptionFilter& f);
  // Sessions done against sessions prescribed over the patient's last `days`
  // local days (1..366), over those days before today (`ended_days`, what
  // the console's low-adherence alert judges) and over the patient's
  // current week, Monday to today (`week`, what the home screen shows).
  // Expected counts are exact (`expected_sessions`, sessions_per_week / 7
  // per active day, to 0.1) and whole (`expected_whole_sessions`, the
  // nearest whole number).
  Result<nlohmann::json> adherence(const Principal& p, const std::string& patient_id, int days);
  // A session summary from the recorder (stored; adherence reads it).
  void on_session(const rx::SessionReport& s);

 private:
  ServiceContext& c_;
  Deliveries& deliveries_;
};

}  // namespace rehab::clinic
