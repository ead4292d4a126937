#pragma once
// ClinicRules: the ClinicStore contract (store.hpp), written once over the
// row-level storage of a backend (ClinicRows, rows.hpp).
//
// It owns what the backends used to write twice: existence checks and the
// not-found / conflict messages, optimistic versioning (revisions of
// therapists, patients and devices; prescription versions), the diffs and
// audit rows of every change, care-team rules (sorted, no duplicates, only
// existing therapists), device assignment and the prescription in force,
// delivery transitions (published/acked times kept when 0), and the stored
// forms of plans and device reports. Each ClinicStore call is one row
// transaction: Access::kExclusive for every call that checks before it
// writes, kWrite for unchecked bookkeeping (last seen, session touches and
// purges, exercise sessions, appended audit entries), kRead for reads. A
// failed check, a failed row call or an exception rolls all of it back; an
// exception becomes a kStorage error and never leaves a call.
//
// SqliteClinicStore and PgClinicStore are ClinicRules over their rows.
//
// Thread safety: as its rows (one connection): not thread-safe; the service
// serialises calls (clinic/service/core.hpp).
#include <memory>

#include "clinic/prescription/rows.hpp"
#include "clinic/prescription/store.hpp"

namespace rehab::prescription {

class ClinicRules : public ClinicStore {
 public:
  explicit ClinicRules(std::unique_ptr<ClinicRows> rows);
  ~ClinicRules() override;
  ClinicRules(const ClinicRules&) = delete;
  ClinicRules& operator=(const ClinicRules&) = delete;

  int schema_version() const override;

  Result<Therapist> add_therapist(const NewTherapist& t, const ChangeContext& ctx) override;
  Result<Therapist> update_therapist(const TherapistUpdate& u, std::int64_t expected_revision,
                                     const ChangeContext& ctx) override;
  Result<Therapist> therapist(const std::string& id) override;
  Result<std::string> password_hash(const std::string& therapist_id) override;
  Result<std::vector<Therapist>> therapists() override;
  Result<std::size_t> therapist_count() override;

  Result<Patient> add_patient(const Patient& p, const std::optional<PatientIdentity>& identity,
                              const ChangeContext& ctx) override;
  Result<Patient> update_patient(const PatientUpdate& u, std::int64_t expected_revision,
                                 const ChangeContext& ctx) override;
  Result<Patient> patient(const std::string& id) override;
  Result<std::vector<Patient>> patients() override;
  Result<std::optional<PatientIdentity>> read_identity(const std::string& patient_id,
                                                       const ChangeContext& ctx) override;
  Status set_identity(const std::string& patient_id, const PatientIdentity& identity,
                      const ChangeContext& ctx) override;

  Result<Device> register_device(const DeviceRegistration& r, const ChangeContext& ctx) override;
  Result<Device> apply_device_info(const DeviceInfoUpdate& u, const ChangeContext& ctx) override;
  Status record_device_seen(const std::string& device_id, std::int64_t t_utc_ns) override;
  Result<Device> assign_device(const std::string& device_id, const std::string& patient_id,
                               std::optional<std::int64_t> expected_revision, const ChangeContext& ctx) override;
  Result<Device> device(const std::string& id) override;
  Result<std::vector<Device>> devices() override;

  Result<PrescriptionVersion> issue(const NewVersion& v, const ChangeContext& ctx) override;
  Result<PrescriptionVersion> revoke(const std::string& prescription_id, std::optional<std::uint32_t> base_version,
                                     const std::string& therapist_id, const std::string& reason,
                                     const ChangeContext& ctx) override;
  Result<PrescriptionVersion> prescription(const std::string& id, std::optional<std::uint32_t> version) override;
  Result<std::vector<PrescriptionVersion>> history(const std::string& id) override;
  Result<std::vector<PrescriptionVersion>> prescriptions(const PrescriptionFilter& f) override;
  Result<std::vector<PrescriptionVersion>> device_versions(const std::string& device_id) override;
  Status set_delivery(const std::string& id, std::uint32_t version, Delivery state, const std::string& reason,
                      std::int64_t published_utc_ns, std::int64_t acked_utc_ns, const ChangeContext& ctx) override;

  Status create_auth_session(const AuthSession& s, const ChangeContext& ctx) override;
  Result<std::optional<AuthSession>> auth_session(const std::string& token_hash) override;
  Status touch_auth_session(const std::string& token_hash, std::int64_t t_utc_ns) override;
  Status delete_auth_session(const std::string& token_hash, const ChangeContext& ctx) override;
  Result<std::size_t> purge_auth_sessions(std::int64_t t_utc_ns) override;

  Result<bool> record_session(const SessionReport& s) override;
  Result<std::vector<SessionReport>> sessions(const std::string& patient_id, std::int64_t from_utc_ns,
                                              std::int64_t to_utc_ns) override;

  Status append_audit(const AuditEntry& e) override;
  Result<std::vector<AuditEntry>> audit(const AuditFilter& f) override;

 private:
  // Runs body (returning a Result or Status) in one row transaction:
  // committed when it succeeds, else rolled back.
  template <class Body>
  auto transaction(ClinicRows::Access access, Body&& body) -> decltype(body());

  std::unique_ptr<ClinicRows> rows_;
};

}  // namespace rehab::prescription
