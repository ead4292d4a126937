#pragma once
// SQLite implementation of ClinicStore: one database file per clinic
// (default $REHAB_DATA_DIR/clinic.db, else /var/lib/rehablink/clinic.db).
//
// Opening is careful with what is on disk:
//  1. an existing file must start with the SQLite header, else it is refused
//     without being opened;
//  2. its application_id must be RehabLink clinic's ("RHCL"), or the file must
//     be an empty database; its schema version must not be newer than this
//     build's; PRAGMA quick_check must pass. A refused file is not modified.
//  3. pending schema migrations are applied, each in its own transaction
//     (schema version = PRAGMA user_version). Before the first migration of
//     a database that holds data, a copy is written beside it with
//     VACUUM INTO (<file>.pre-v<N>.bak), so an upgrade can be undone.
// Settings: WAL journal, synchronous = FULL (a committed prescription
// survives a power cut), foreign_keys = ON, busy_timeout so that the service
// and a local console can share the file.
// Immutability of issued prescription versions and of the audit log is
// enforced by triggers in the database itself, not only by this code.
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "clinic/prescription/store.hpp"

struct sqlite3;

namespace rehab::prescription {

inline constexpr std::int32_t kClinicApplicationId = 0x5248434C;  // "RHCL"
inline constexpr int kClinicSchemaVersion = 4;

struct SqliteClinicOptions {
  int busy_timeout_ms = 5000;
  bool backup_before_migration = true;
  // Tests only: stop migrating at this schema version (to build old databases).
  std::optional<int> migrate_to;
};

// $REHAB_DATA_DIR/clinic.db, else /var/lib/rehablink/clinic.db.
std::string default_clinic_database();

class SqliteClinicStore final : public ClinicStore {
 public:
  static Result<std::unique_ptr<SqliteClinicStore>> open(const std::string& path,
                                                         const SqliteClinicOptions& options = {});
  ~SqliteClinicStore() override;
  SqliteClinicStore(const SqliteClinicStore&) = delete;
  SqliteClinicStore& operator=(const SqliteClinicStore&) = delete;

  const std::string& path() const { return path_; }
  // The backup written before migrating, if any.
  const std::string& backup_path() const { return backup_path_; }
  // Files whose "other" permissions open() removed (one line each; the
  // database and its -wal/-shm are 0600 when created here).
  const std::vector<std::string>& restricted_modes() const { return restricted_modes_; }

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
  SqliteClinicStore() = default;
  Status migrate(const SqliteClinicOptions& options, bool had_data);

  sqlite3* db_ = nullptr;
  std::string path_;
  std::string backup_path_;
  std::vector<std::string> restricted_modes_;
  int schema_version_ = 0;
};

}  // namespace rehab::prescription
