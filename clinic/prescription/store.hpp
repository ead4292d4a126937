#pragma once
// ClinicStore: the prescription manager's storage interface.
//
// Implementations: SqliteClinicStore (sqlite_store.hpp, the default) and
// PgClinicStore (pg_store.hpp, multi-site). Both are ClinicRules (rules.hpp):
// the contract below is written once there, over the row-level storage each
// backend implements (ClinicRows, rows.hpp). Nothing here is SQL: dialect
// details (upserts, types, locking) stay inside the rows.
//
// Contract every implementation keeps:
//  - Every mutating call is one transaction: all of it or nothing, and the
//    audit entry describing it is written in the same transaction (who:
//    ChangeContext::actor, when: ChangeContext::t_utc_ns, what: action,
//    entity and a JSON detail without identifying details).
//  - Optimistic versioning: updates name the revision (or prescription
//    version) they were based on; when the stored one moved on, the call
//    fails with Errc::kConflict, names the current revision and changes
//    nothing.
//  - Prescription versions are immutable once issued; only their delivery
//    state changes (set_delivery). A change of plan is a new version, a
//    revocation is a new version with active = false.
//  - Errors carry an Errc (errors.hpp): kNotFound, kConflict, kInvalid
//    (e.g. a foreign key to nothing), kStorage (the database failed).
//
// Thread safety: one instance is one connection and is not thread-safe;
// the service serialises calls (clinic/service/core.hpp). Several
// instances (processes) may share one database.
#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "clinic/prescription/domain.hpp"
#include "clinic/prescription/errors.hpp"
#include "device/core/result.hpp"

namespace rehab::prescription {

struct ChangeContext {
  std::string actor;  // "therapist:<id>", "local:<user>", "device:<id>", "system"
  std::int64_t t_utc_ns = 0;
};

struct NewTherapist {
  std::string id;
  std::string name;
  Role role = Role::kTherapist;
  std::string password_hash;  // crypto_pwhash_str output (Argon2id)
};

struct TherapistUpdate {
  std::string id;
  std::optional<std::string> name;
  std::optional<Role> role;
  std::optional<bool> active;
  std::optional<std::string> password_hash;
};

struct PatientUpdate {
  std::string id;
  std::optional<std::string> alias;
  std::optional<std::string> therapist_id;             // "" clears it
  std::optional<std::vector<std::string>> care_team;  // replaces the care team (order and duplicates ignored)
  std::optional<std::string> time_zone;               // IANA name; "" uses the clinic's zone again
  std::optional<std::string> language;                // BCP 47 tag; "" leaves it to the device's display
};

struct DeviceRegistration {
  std::string id;
  DeviceModel model = DeviceModel::kUnknown;
  std::string serial;
};

// A DeviceInfo as received over DDS.
struct DeviceInfoUpdate {
  std::string id;
  DeviceModel model = DeviceModel::kUnknown;
  std::string serial;
  DeviceReport report;
  std::int64_t received_utc_ns = 0;
};

struct NewVersion {
  // Empty: a new prescription (the caller supplies new_id); else a new
  // version of that prescription.
  std::string prescription_id;
  std::string new_id;
  // The version the edit was based on; for an existing prescription it must
  // equal the latest version or the call fails with kConflict. nullopt:
  // "after whatever is latest" (only for callers that do not edit).
  std::optional<std::uint32_t> base_version;
  std::string patient_id;
  std::string device_id;
  std::string therapist_id;
  Plan plan;
  std::string source_format;
  std::string source_text;
};

struct PrescriptionFilter {
  std::optional<std::string> patient_id;
  std::optional<std::string> device_id;
};

// What one reader of the audit log may see (ClinicCore computes it from its
// access rule): entries whose actor is one of `actors`, or whose
// (entity_type, entity_id) is one of `entities`.
struct AuditScope {
  std::vector<std::string> actors;
  std::vector<std::pair<std::string, std::string>> entities;
};

struct AuditFilter {
  std::optional<std::string> entity_type;
  std::optional<std::string> entity_id;
  std::optional<std::string> actor;
  std::int64_t after_seq = 0;  // entries with seq > after_seq
  std::size_t limit = 200;     // newest first
  std::optional<AuditScope> scope;  // nullopt: every entry
};

class ClinicStore {
 public:
  virtual ~ClinicStore() = default;

  virtual int schema_version() const = 0;

  // --- therapists
  virtual Result<Therapist> add_therapist(const NewTherapist& t, const ChangeContext& ctx) = 0;
  virtual Result<Therapist> update_therapist(const TherapistUpdate& u, std::int64_t expected_revision,
                                             const ChangeContext& ctx) = 0;
  virtual Result<Therapist> therapist(const std::string& id) = 0;
  // The stored password hash; kNotFound for an unknown id.
  virtual Result<std::string> password_hash(const std::string& therapist_id) = 0;
  virtual Result<std::vector<Therapist>> therapists() = 0;
  virtual Result<std::size_t> therapist_count() = 0;

  // --- patients
  // Patient::care_team is stored (it must name existing therapists: else
  // kInvalid); reads return it sorted without duplicates.
  virtual Result<Patient> add_patient(const Patient& p, const std::optional<PatientIdentity>& identity,
                                      const ChangeContext& ctx) = 0;
  virtual Result<Patient> update_patient(const PatientUpdate& u, std::int64_t expected_revision,
                                         const ChangeContext& ctx) = 0;
  virtual Result<Patient> patient(const std::string& id) = 0;
  virtual Result<std::vector<Patient>> patients() = 0;
  // Identifying details: reading them is audited ("patient.identity.read").
  virtual Result<std::optional<PatientIdentity>> read_identity(const std::string& patient_id,
                                                               const ChangeContext& ctx) = 0;
  virtual Status set_identity(const std::string& patient_id, const PatientIdentity& identity,
                              const ChangeContext& ctx) = 0;

  // --- devices
  virtual Result<Device> register_device(const DeviceRegistration& r, const ChangeContext& ctx) = 0;
  // Creates or refreshes a device from its DeviceInfo; audited when
  // something other than the reception time changed.
  virtual Result<Device> apply_device_info(const DeviceInfoUpdate& u, const ChangeContext& ctx) = 0;
  // Liveliness: not audited (high rate); only moves forward in time.
  virtual Status record_device_seen(const std::string& device_id, std::int64_t t_utc_ns) = 0;
  // patient_id empty: unassign. Fails with kConflict when the device has a
  // prescription in force for another patient (revoke it first).
  virtual Result<Device> assign_device(const std::string& device_id, const std::string& patient_id,
                                       std::optional<std::int64_t> expected_revision, const ChangeContext& ctx) = 0;
  virtual Result<Device> device(const std::string& id) = 0;
  virtual Result<std::vector<Device>> devices() = 0;

  // --- prescriptions
  // The device must be assigned to the patient, or to nobody (then it is
  // assigned in the same transaction).
  virtual Result<PrescriptionVersion> issue(const NewVersion& v, const ChangeContext& ctx) = 0;
  virtual Result<PrescriptionVersion> revoke(const std::string& prescription_id, std::optional<std::uint32_t> base_version,
                                             const std::string& therapist_id, const std::string& reason,
                                             const ChangeContext& ctx) = 0;
  // version nullopt: the latest.
  virtual Result<PrescriptionVersion> prescription(const std::string& id, std::optional<std::uint32_t> version) = 0;
  // Every version, oldest first.
  virtual Result<std::vector<PrescriptionVersion>> history(const std::string& id) = 0;
  // Latest version of each matching prescription, newest first.
  virtual Result<std::vector<PrescriptionVersion>> prescriptions(const PrescriptionFilter& f) = 0;
  // Every version ever issued to a device, in issue order.
  virtual Result<std::vector<PrescriptionVersion>> device_versions(const std::string& device_id) = 0;
  // Delivery bookkeeping for one version; audited. published/acked times
  // are kept when the argument is 0.
  virtual Status set_delivery(const std::string& id, std::uint32_t version, Delivery state, const std::string& reason,
                              std::int64_t published_utc_ns, std::int64_t acked_utc_ns, const ChangeContext& ctx) = 0;

  // --- login sessions
  virtual Status create_auth_session(const AuthSession& s, const ChangeContext& ctx) = 0;
  virtual Result<std::optional<AuthSession>> auth_session(const std::string& token_hash) = 0;
  virtual Status touch_auth_session(const std::string& token_hash, std::int64_t t_utc_ns) = 0;
  virtual Status delete_auth_session(const std::string& token_hash, const ChangeContext& ctx) = 0;
  // Removes sessions expired at t; returns how many.
  virtual Result<std::size_t> purge_auth_sessions(std::int64_t t_utc_ns) = 0;

  // --- exercise sessions (adherence)
  // Upsert keyed by (device_id, session_id); true when new or changed.
  virtual Result<bool> record_session(const SessionReport& s) = 0;
  // Sessions of a patient that started in [from, to).
  virtual Result<std::vector<SessionReport>> sessions(const std::string& patient_id, std::int64_t from_utc_ns,
                                                      std::int64_t to_utc_ns) = 0;

  // --- audit
  virtual Status append_audit(const AuditEntry& e) = 0;
  virtual Result<std::vector<AuditEntry>> audit(const AuditFilter& f) = 0;
};

}  // namespace rehab::prescription
