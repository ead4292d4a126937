#pragma once
// Directory: the clinic's therapists, patients (with their identities and
// care teams), registered devices and their assignment to patients, and the
// audit log, each read and changed under the access rule
// (clinic/service/core.hpp): only admins manage therapists; a therapist
// sees and changes the patients they treat and the devices of those
// patients (and unassigned ones).
//
// Thread safety: every public member is thread-safe (the store lock of
// ServiceContext).
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "clinic/service/context.hpp"

namespace rehab::clinic {

class Directory {
 public:
  explicit Directory(ServiceContext& c) : c_(c) {}
  Directory(const Directory&) = delete;
  Directory& operator=(const Directory&) = delete;

  // ---- therapists
  Result<rx::Therapist> add_therapist(const Principal& p, const std::string& id, const std::string& name,
                                      rx::Role role, const std::string& password);
  Result<std::vector<rx::Therapist>> therapists(const Principal& p);
  Result<rx::Therapist> therapist(const Principal& p, const std::string& id);
  Result<rx::Therapist> update_therapist(const Principal& p, const rx::TherapistUpdate& u, std::int64_t revision);

  // ---- patients and their care teams
  Result<rx::Patient> add_patient(const Principal& p, const NewPatientRequest& r);
  Result<std::vector<rx::Patient>> patients(const Principal& p);
  Result<rx::Patient> patient(const Principal& p, const std::string& id);
  Result<rx::Patient> update_patient(const Principal& p, const rx::PatientUpdate& u, std::int64_t revision);
  Result<std::optional<rx::PatientIdentity>> identity(const Principal& p, const std::string& patient_id);
  Status set_identity(const Principal& p, const std::string& patient_id, const rx::PatientIdentity& identity);

  // ---- devices (their live status: Fleet)
  Result<rx::Device> register_device(const Principal& p, const std::string& id, rx::DeviceModel model,
                                     const std::string& serial);
  Result<rx::Device> assign_device(const Principal& p, const std::string& device_id, const std::string& patient_id,
                                   std::optional<std::int64_t> revision);
  Result<rx::DeviceCaps> device_caps(const Principal& p, const std::string& device_id);

  // ---- audit log (a therapist's view: the access rule)
  Result<std::vector<rx::AuditEntry>> audit(const Principal& p, const rx::AuditFilter& f);

 private:
  ServiceContext& c_;
};

}  // namespace rehab::clinic
