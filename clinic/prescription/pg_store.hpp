#pragma once
// PostgreSQL implementation of ClinicStore, for multi-site clinics: one
// database holds every site, each row carries the site id of its store
// (what one clinic.db per site is to SqliteClinicStore). Tables live in the
// schema rehab_clinic (the recorder's in rehab_recording: both may share a
// database).
//
// Same contract as SqliteClinicStore (store.hpp; the conformance tests in
// tests/clinic/prescription/test_pg_store.cpp hold both to it):
//  - every mutating call is one transaction with its audit entry; a failure
//    rolls all of it back. Writers of one site are serialised by a
//    transaction-scoped advisory lock taken first (SQLite's BEGIN IMMEDIATE),
//    so the checks made inside a transaction still hold at COMMIT.
//  - the schema is created or migrated on open, one transaction per version
//    (rehab_clinic.schema_version), under an advisory lock; a newer schema,
//    or a rehab_clinic schema with tables but no version, is refused untouched.
//    Back up with pg_dump before upgrading (there is no VACUUM INTO here).
//  - issued prescription versions and the audit log are immutable, enforced
//    by triggers in the database (UPDATE, DELETE, TRUNCATE are refused).
//  - every statement is prepared once per connection.
//  - errors carry an Errc: unique violations are kConflict, foreign-key and
//    check violations kInvalid, a lost connection kUnavailable, the rest
//    kStorage; messages name the URI without its password.
//
// Target: a libpq URI, postgresql://user@host/db[?site=<id>&...] (see
// clinic/pgsql/uri.hpp).
//
// Thread safety: one instance is one connection and is not thread-safe (the
// service serialises calls, services/clinic/core.hpp). Several instances and
// processes may share one database and one site.
#include <memory>
#include <optional>
#include <string>

#include "clinic/prescription/store.hpp"

namespace rehab::prescription {

inline constexpr int kPgClinicSchemaVersion = 4;

struct PgClinicOptions {
  // Tests only: stop migrating at this schema version (to build old schemas).
  std::optional<int> migrate_to;
};

class PgClinicStore final : public ClinicStore {
 public:
  static Result<std::unique_ptr<PgClinicStore>> open(const std::string& uri, const PgClinicOptions& options = {});
  ~PgClinicStore() override;
  PgClinicStore(const PgClinicStore&) = delete;
  PgClinicStore& operator=(const PgClinicStore&) = delete;

  const std::string& site() const { return site_; }
  // The URI without its password.
  const std::string& shown() const { return shown_; }

  int schema_version() const override { return schema_version_; }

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
  Result<std::optional<PatientIdentity>> read_identity(const std::string& patient_id, const ChangeContext& ctx) override;
  Status set_identity(const std::string& patient_id, const PatientIdentity& identity, const ChangeContext& ctx) override;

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

  Result<bool> record_session(const SessionRecord& s) override;
  Result<std::vector<SessionRecord>> sessions(const std::string& patient_id, std::int64_t from_utc_ns,
                                              std::int64_t to_utc_ns) override;

  Status append_audit(const AuditEntry& e) override;
  Result<std::vector<AuditEntry>> audit(const AuditFilter& f) override;

 private:
  struct Impl;  // the connection (keeps libpqxx out of this header)
  PgClinicStore();

  std::unique_ptr<Impl> impl_;
  std::string site_;
  std::string shown_;
  int schema_version_ = 0;
};

}  // namespace rehab::prescription
