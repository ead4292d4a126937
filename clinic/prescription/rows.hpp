#pragma once
// ClinicRows: the row-level storage under ClinicRules (rules.hpp).
//
// Each method is one statement on one table (the reads of prescription
// versions: one join of prescriptions, prescription_versions and delivery),
// with no rules in it: no existence or revision checks, no audit entries, no
// messages but "the database failed". What is stored where, the revision
// bumps, diffs, audit rows and every message a user sees are ClinicRules'.
// Encoded columns (plan_json, report_json, the delivery state) are passed as
// stored; ClinicRules encodes and decodes them.
//
// Implementations: SqliteClinicStore's (sqlite_store.cpp), PgClinicStore's
// (pg_store.cpp, rows scoped to its site), and an in-memory one in the tests.
//
// Transactions: every call but schema_version() is made between begin() and
// commit() or rollback(); transactions do not nest.
//  - Access::kRead: reads one consistent snapshot.
//  - Access::kWrite: may write; not serialised against other writers (for
//    single-statement bookkeeping: last seen, session touches, appends).
//  - Access::kExclusive: serialised against every other kExclusive transaction
//    on the same database (and site), so that what it read still holds at
//    commit: optimistic versioning relies on it.
// After a failed call the transaction must be rolled back.
//
// Errors: Errc::kConflict for a unique violation or a guarded update whose
// row moved on, kInvalid for a foreign-key, check or not-null violation,
// kUnavailable for a busy database or a lost connection, kStorage for the
// rest; messages name the database and what was being done.
//
// Thread safety: one instance is one connection, used by one thread at a time.
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "clinic/prescription/domain.hpp"
#include "clinic/prescription/store.hpp"
#include "device/core/result.hpp"

namespace rehab::prescription {

// devices
struct DeviceRow {
  std::string id;
  DeviceModel model = DeviceModel::kUnknown;
  std::string serial;
  std::optional<std::string> report_json;  // DeviceReport as JSON (json_codec.hpp); nullopt: never reported
  std::int64_t report_utc_ns = 0;
  std::int64_t last_seen_utc_ns = 0;
  std::string assigned_patient_id;  // "": NULL
  std::int64_t created_utc_ns = 0;
  std::int64_t updated_utc_ns = 0;
  std::int64_t revision = 0;
};

// patient_care_team
struct CareTeamRow {
  std::string patient_id;
  std::string therapist_id;
  std::int64_t added_utc_ns = 0;
};

// prescriptions
struct PrescriptionRow {
  std::string id;
  std::string patient_id;
  std::string device_id;
  std::uint32_t latest_version = 0;
  std::int64_t created_utc_ns = 0;
};

// prescription_versions (immutable once inserted)
struct VersionRow {
  std::string prescription_id;
  std::uint32_t version = 0;
  std::int64_t issue_seq = 0;
  std::string therapist_id;
  std::int64_t issued_utc_ns = 0;
  bool active = true;
  std::string revoke_reason;
  std::string plan_json;  // plan_to_storage (plan.hpp)
  std::string source_format;
  std::string source_text;
};

// delivery
struct DeliveryRow {
  std::string prescription_id;
  std::uint32_t version = 0;
  std::string state;  // to_string(Delivery)
  std::string reason;
  std::int64_t published_utc_ns = 0;
  std::int64_t acked_utc_ns = 0;
  std::int64_t updated_utc_ns = 0;
};

// One version as read: its row, its prescription's patient and device, its delivery.
struct IssuedRow {
  VersionRow version;
  std::string patient_id;
  std::string device_id;
  DeliveryRow delivery;
};

class ClinicRows {
 public:
  enum class Access { kRead, kWrite, kExclusive };

  virtual ~ClinicRows() = default;

  virtual int schema_version() const = 0;

  virtual Status begin(Access access) = 0;
  virtual Status commit() = 0;
  virtual void rollback() noexcept = 0;

  // --- therapists (the password hash is read apart, never with the record)
  virtual Result<std::optional<Therapist>> therapist(const std::string& id) = 0;
  virtual Result<std::vector<Therapist>> therapists() = 0;  // by id
  virtual Result<std::size_t> therapist_count() = 0;
  virtual Result<std::optional<std::string>> password_hash(const std::string& therapist_id) = 0;
  virtual Status insert_therapist(const Therapist& t, const std::string& password_hash) = 0;
  // Writes t over the row while it is at expected_revision (else kConflict);
  // password_hash nullopt keeps the stored one.
  virtual Status update_therapist(const Therapist& t, const std::optional<std::string>& password_hash,
                                  std::int64_t expected_revision) = 0;

  // --- patients (Patient::care_team is not a column: see care_team())
  virtual Result<std::optional<Patient>> patient(const std::string& id) = 0;
  virtual Result<std::vector<Patient>> patients() = 0;  // by id
  virtual Status insert_patient(const Patient& p) = 0;
  virtual Status update_patient(const Patient& p, std::int64_t expected_revision) = 0;  // as update_therapist
  // The care-team rows of one patient, or of every patient; in no particular order.
  virtual Result<std::vector<CareTeamRow>> care_team(const std::optional<std::string>& patient_id) = 0;
  virtual Status delete_care_team(const std::string& patient_id) = 0;
  virtual Status insert_care_team(const CareTeamRow& r) = 0;
  virtual Result<std::optional<PatientIdentity>> identity(const std::string& patient_id) = 0;
  virtual Status upsert_identity(const std::string& patient_id, const PatientIdentity& i) = 0;

  // --- devices
  virtual Result<std::optional<DeviceRow>> device(const std::string& id) = 0;
  virtual Result<std::vector<DeviceRow>> devices() = 0;  // by id
  virtual Status insert_device(const DeviceRow& d) = 0;
  // Writes d over the row while it is at expected_revision (else kConflict);
  // last_seen_utc_ns becomes the larger of the stored and d's (it is also
  // written outside kExclusive, by raise_last_seen).
  virtual Status update_device(const DeviceRow& d, std::int64_t expected_revision) = 0;
  // last_seen_utc_ns = t when t is later; no row: nothing happens.
  virtual Status raise_last_seen(const std::string& device_id, std::int64_t t_utc_ns) = 0;

  // --- prescriptions, their versions and delivery
  virtual Result<std::optional<PrescriptionRow>> prescription(const std::string& id) = 0;
  virtual Status insert_prescription(const PrescriptionRow& p) = 0;
  // latest_version = latest while it is `expected` (else kConflict).
  virtual Status update_latest_version(const std::string& id, std::uint32_t latest, std::uint32_t expected) = 0;
  virtual Result<std::int64_t> max_issue_seq() = 0;  // 0 when nothing was issued
  virtual Status insert_version(const VersionRow& v) = 0;
  virtual Result<std::optional<DeliveryRow>> delivery(const std::string& id, std::uint32_t version) = 0;
  virtual Status insert_delivery(const DeliveryRow& d) = 0;
  virtual Status update_delivery(const DeliveryRow& d) = 0;
  // version nullopt: the latest (prescriptions.latest_version).
  virtual Result<std::optional<IssuedRow>> version(const std::string& id, std::optional<std::uint32_t> version) = 0;
  // Every version of one prescription, oldest first.
  virtual Result<std::vector<IssuedRow>> history(const std::string& id) = 0;
  // The latest version of each prescription matching both filters (nullopt:
  // any), newest issue first.
  virtual Result<std::vector<IssuedRow>> latest_versions(const std::optional<std::string>& patient_id,
                                                         const std::optional<std::string>& device_id) = 0;
  // Every version issued to a device, in issue order.
  virtual Result<std::vector<IssuedRow>> device_versions(const std::string& device_id) = 0;

  // --- login sessions
  virtual Result<std::optional<AuthSession>> auth_session(const std::string& token_hash) = 0;
  virtual Status insert_auth_session(const AuthSession& s) = 0;
  // last_used_utc_ns = t when t is later.
  virtual Status touch_auth_session(const std::string& token_hash, std::int64_t t_utc_ns) = 0;
  virtual Status delete_auth_session(const std::string& token_hash) = 0;
  virtual Status delete_auth_sessions_of(const std::string& therapist_id) = 0;
  // Deletes the sessions expired (absolute or idle) at t; returns how many.
  virtual Result<std::size_t> delete_expired_auth_sessions(std::int64_t t_utc_ns) = 0;

  // --- exercise sessions
  // Inserts or overwrites the (device_id, session_id) row; a row that differs
  // only in received_utc_ns is left alone. True when something was written.
  virtual Result<bool> upsert_session(const SessionReport& s) = 0;
  // Sessions of a patient that started in [from, to), by start.
  virtual Result<std::vector<SessionReport>> sessions(const std::string& patient_id, std::int64_t from_utc_ns,
                                                      std::int64_t to_utc_ns) = 0;

  // --- audit log (append-only)
  virtual Status insert_audit(const AuditEntry& e) = 0;  // e.seq is assigned by the database
  // The entries matching f (AuditFilter, store.hpp), newest first, at most f.limit.
  virtual Result<std::vector<AuditEntry>> audit(const AuditFilter& f) = 0;
};

// AuditScope as the two JSON arrays the audit queries take: the actors, and
// the entities as "type<US>id" (US = U+001F) keys. Bytes that are not UTF-8
// become U+FFFD.
std::pair<std::string, std::string> audit_scope_arrays(const AuditScope& scope);

}  // namespace rehab::prescription
