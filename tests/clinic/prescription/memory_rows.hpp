#pragma once
// An in-memory ClinicRows (rows.hpp) for the tests of ClinicRules: tables as
// maps, transactions serialised on one mutex with a copy taken at begin() to
// roll back to, unique keys enforced like the databases' (kConflict). No SQL,
// no files.
//
// Test hooks on the shared database: every row call is recorded by name and
// may be failed or made to throw (on_call), the access of every begin() is
// recorded, and care-team rows are returned newest first (the databases
// return them in key order, which would hide a missing sort).
//
// Thread safety: several MemoryRows (connections) may share one MemoryDb from
// several threads; one MemoryRows is used by one thread at a time.
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include "clinic/prescription/rows.hpp"

namespace rehab::prescription::testing {

struct MemoryTables {
  std::map<std::string, std::pair<Therapist, std::string>> therapists;  // with the password hash
  std::map<std::string, Patient> patients;
  std::vector<CareTeamRow> care_team;
  std::map<std::string, PatientIdentity> identities;
  std::map<std::string, DeviceRow> devices;
  std::map<std::string, PrescriptionRow> prescriptions;
  std::map<std::pair<std::string, std::uint32_t>, VersionRow> versions;
  std::map<std::pair<std::string, std::uint32_t>, DeliveryRow> delivery;
  std::map<std::string, AuthSession> auth;
  std::map<std::pair<std::string, std::string>, SessionReport> sessions;
  std::vector<AuditEntry> audit;
};

struct MemoryDb {
  std::mutex mutex;  // held from begin() to commit()/rollback()
  MemoryTables tables;
  // Called first by every row call with its name; an error fails the call
  // (it may also throw). Set and read it only while no transaction runs.
  std::function<Status(const std::string& call)> on_call;
  std::vector<std::string> calls;
  std::vector<ClinicRows::Access> begun;
  int commits = 0;
  int rollbacks = 0;
  std::function<Status()> on_commit;  // an error fails the commit
};

class MemoryRows final : public ClinicRows {
 public:
  explicit MemoryRows(std::shared_ptr<MemoryDb> db, int schema_version = 4)
      : db_(std::move(db)), schema_version_(schema_version) {}
  ~MemoryRows() override { rollback(); }

  int schema_version() const override { return schema_version_; }
  Status begin(Access access) override;
  Status commit() override;
  void rollback() noexcept override;

  Result<std::optional<Therapist>> therapist(const std::string& id) override;
  Result<std::vector<Therapist>> therapists() override;
  Result<std::size_t> therapist_count() override;
  Result<std::optional<std::string>> password_hash(const std::string& therapist_id) override;
  Status insert_therapist(const Therapist& t, const std::string& password_hash) override;
  Status update_therapist(const Therapist& t, const std::optional<std::string>& password_hash,
                          std::int64_t expected_revision) override;

  Result<std::optional<Patient>> patient(const std::string& id) override;
  Result<std::vector<Patient>> patients() override;
  Status insert_patient(const Patient& p) override;
  Status update_patient(const Patient& p, std::int64_t expected_revision) override;
  Result<std::vector<CareTeamRow>> care_team(const std::optional<std::string>& patient_id) override;
  Status delete_care_team(const std::string& patient_id) override;
  Status insert_care_team(const CareTeamRow& r) override;
  Result<std::optional<PatientIdentity>> identity(const std::string& patient_id) override;
  Status upsert_identity(const std::string& patient_id, const PatientIdentity& i) override;

  Result<std::optional<DeviceRow>> device(const std::string& id) override;
  Result<std::vector<DeviceRow>> devices() override;
  Status insert_device(const DeviceRow& d) override;
  Status update_device(const DeviceRow& d, std::int64_t expected_revision) override;
  Status raise_last_seen(const std::string& device_id, std::int64_t t_utc_ns) override;

  Result<std::optional<PrescriptionRow>> prescription(const std::string& id) override;
  Status insert_prescription(const PrescriptionRow& p) override;
  Status update_latest_version(const std::string& id, std::uint32_t latest, std::uint32_t expected) override;
  Result<std::int64_t> max_issue_seq() override;
  Status insert_version(const VersionRow& v) override;
  Result<std::optional<DeliveryRow>> delivery(const std::string& id, std::uint32_t version) override;
  Status insert_delivery(const DeliveryRow& d) override;
  Status update_delivery(const DeliveryRow& d) override;
  Result<std::optional<IssuedRow>> version(const std::string& id, std::optional<std::uint32_t> version) override;
  Result<std::vector<IssuedRow>> history(const std::string& id) override;
  Result<std::vector<IssuedRow>> latest_versions(const std::optional<std::string>& patient_id,
                                                 const std::optional<std::string>& device_id) override;
  Result<std::vector<IssuedRow>> device_versions(const std::string& device_id) override;

  Result<std::optional<AuthSession>> auth_session(const std::string& token_hash) override;
  Status insert_auth_session(const AuthSession& s) override;
  Status touch_auth_session(const std::string& token_hash, std::int64_t t_utc_ns) override;
  Status delete_auth_session(const std::string& token_hash) override;
  Status delete_auth_sessions_of(const std::string& therapist_id) override;
  Result<std::size_t> delete_expired_auth_sessions(std::int64_t t_utc_ns) override;

  Result<bool> upsert_session(const SessionReport& s) override;
  Result<std::vector<SessionReport>> sessions(const std::string& patient_id, std::int64_t from_utc_ns,
                                              std::int64_t to_utc_ns) override;

  Status insert_audit(const AuditEntry& e) override;
  Result<std::vector<AuditEntry>> audit(const AuditFilter& f) override;

 private:
  Status enter(const std::string& call);  // the hook; fails outside a transaction
  MemoryTables& t() { return db_->tables; }
  std::optional<IssuedRow> issued(const VersionRow& v);

  std::shared_ptr<MemoryDb> db_;
  int schema_version_;
  std::unique_lock<std::mutex> lock_;
  std::optional<MemoryTables> before_;  // the tables at begin() of a writing transaction
};

}  // namespace rehab::prescription::testing
