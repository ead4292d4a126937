#include "clinic/prescription/sqlite_store.hpp"

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <iterator>
#include <tuple>
#include <utility>

#include "clinic/sqlite/sqlite.hpp"
#include "device/core/file_mode.hpp"
#include "device/core/paths.hpp"

namespace rehab::prescription {

namespace {

using sqlite::Stmt;
using Access = ClinicRows::Access;

// ------------------------------------------------------------ schema

// The id CHECKs below are the contract's bounds (released migrations are
// never edited, so the numbers are written out and held here).
static_assert(contract::kDeviceIdMaxLength == 32 && contract::kEntityIdMaxLength == 64);

// Each migration moves the schema from version - 1 to version. Never edit a
// released migration: add a new one (tests keep a frozen copy of v1).
struct Migration {
  int version;
  const char* what;
  const char* sql;
};

constexpr Migration kMigrations[] = {
    {1, "patients, therapists, devices, prescriptions, audit log", R"sql(
CREATE TABLE therapists (
  id TEXT PRIMARY KEY NOT NULL CHECK (length(id) BETWEEN 1 AND 64),
  name TEXT NOT NULL,
  role TEXT NOT NULL CHECK (role IN ('therapist', 'admin')),
  password_hash TEXT NOT NULL,
  active INTEGER NOT NULL DEFAULT 1 CHECK (active IN (0, 1)),
  created_utc_ns INTEGER NOT NULL,
  updated_utc_ns INTEGER NOT NULL,
  revision INTEGER NOT NULL DEFAULT 1
);
CREATE TABLE patients (
  id TEXT PRIMARY KEY NOT NULL CHECK (length(id) BETWEEN 1 AND 64),
  alias TEXT NOT NULL DEFAULT '',
  therapist_id TEXT REFERENCES therapists(id),
  created_utc_ns INTEGER NOT NULL,
  updated_utc_ns INTEGER NOT NULL,
  revision INTEGER NOT NULL DEFAULT 1
);
-- Identifying details live apart from the pseudonymous record.
CREATE TABLE patient_identity (
  patient_id TEXT PRIMARY KEY NOT NULL REFERENCES patients(id),
  full_name TEXT NOT NULL DEFAULT '',
  birth_date TEXT NOT NULL DEFAULT '',
  record_number TEXT NOT NULL DEFAULT '',
  contact TEXT NOT NULL DEFAULT '',
  updated_utc_ns INTEGER NOT NULL
);
CREATE TABLE devices (
  id TEXT PRIMARY KEY NOT NULL CHECK (length(id) BETWEEN 1 AND 32),
  model INTEGER NOT NULL CHECK (model IN (0, 1, 2)),
  serial TEXT NOT NULL DEFAULT '',
  report_json TEXT,
  report_utc_ns INTEGER NOT NULL DEFAULT 0,
  last_seen_utc_ns INTEGER NOT NULL DEFAULT 0,
  assigned_patient_id TEXT REFERENCES patients(id),
  created_utc_ns INTEGER NOT NULL,
  updated_utc_ns INTEGER NOT NULL,
  revision INTEGER NOT NULL DEFAULT 1
);
CREATE TABLE prescriptions (
  id TEXT PRIMARY KEY NOT NULL CHECK (length(id) BETWEEN 1 AND 64),
  patient_id TEXT NOT NULL REFERENCES patients(id),
  device_id TEXT NOT NULL REFERENCES devices(id),
  latest_version INTEGER NOT NULL CHECK (latest_version >= 1),
  created_utc_ns INTEGER NOT NULL
);
CREATE INDEX prescriptions_device ON prescriptions(device_id);
CREATE INDEX prescriptions_patient ON prescriptions(patient_id);
CREATE TABLE prescription_versions (
  prescription_id TEXT NOT NULL REFERENCES prescriptions(id),
  version INTEGER NOT NULL CHECK (version >= 1),
  issue_seq INTEGER NOT NULL UNIQUE,
  therapist_id TEXT NOT NULL,
  issued_utc_ns INTEGER NOT NULL,
  active INTEGER NOT NULL CHECK (active IN (0, 1)),
  revoke_reason TEXT NOT NULL DEFAULT '',
  plan_json TEXT NOT NULL,
  source_format TEXT NOT NULL DEFAULT '',
  source_text TEXT NOT NULL DEFAULT '',
  PRIMARY KEY (prescription_id, version)
);
CREATE TRIGGER prescription_versions_immutable BEFORE UPDATE ON prescription_versions
BEGIN SELECT RAISE(ABORT, 'issued prescription versions are immutable'); END;
CREATE TRIGGER prescription_versions_kept BEFORE DELETE ON prescription_versions
BEGIN SELECT RAISE(ABORT, 'issued prescription versions are never deleted'); END;
CREATE TABLE audit_log (
  seq INTEGER PRIMARY KEY AUTOINCREMENT,
  t_utc_ns INTEGER NOT NULL,
  actor TEXT NOT NULL,
  action TEXT NOT NULL,
  entity_type TEXT NOT NULL,
  entity_id TEXT NOT NULL,
  detail TEXT NOT NULL DEFAULT '{}'
);
CREATE INDEX audit_entity ON audit_log(entity_type, entity_id, seq);
CREATE TRIGGER audit_log_append_only BEFORE UPDATE ON audit_log
BEGIN SELECT RAISE(ABORT, 'the audit log is append-only'); END;
CREATE TRIGGER audit_log_kept BEFORE DELETE ON audit_log
BEGIN SELECT RAISE(ABORT, 'the audit log is append-only'); END;
)sql"},
    {2, "delivery state per prescription version, login sessions", R"sql(
CREATE TABLE delivery (
  prescription_id TEXT NOT NULL,
  version INTEGER NOT NULL,
  state TEXT NOT NULL CHECK (state IN ('pending', 'published', 'accepted', 'rejected', 'superseded')),
  reason TEXT NOT NULL DEFAULT '',
  published_utc_ns INTEGER NOT NULL DEFAULT 0,
  acked_utc_ns INTEGER NOT NULL DEFAULT 0,
  updated_utc_ns INTEGER NOT NULL,
  PRIMARY KEY (prescription_id, version),
  FOREIGN KEY (prescription_id, version) REFERENCES prescription_versions(prescription_id, version)
);
-- Versions issued before delivery was tracked: not known to be delivered,
-- so the service publishes the latest of each device again.
INSERT INTO delivery (prescription_id, version, state, updated_utc_ns)
  SELECT prescription_id, version, 'pending', issued_utc_ns FROM prescription_versions;
CREATE TABLE auth_sessions (
  token_hash TEXT PRIMARY KEY NOT NULL,
  therapist_id TEXT NOT NULL REFERENCES therapists(id),
  created_utc_ns INTEGER NOT NULL,
  expires_utc_ns INTEGER NOT NULL,
  last_used_utc_ns INTEGER NOT NULL,
  idle_timeout_ns INTEGER NOT NULL
);
)sql"},
    {3, "exercise sessions from the recorder (adherence)", R"sql(
CREATE TABLE exercise_sessions (
  device_id TEXT NOT NULL,
  session_id TEXT NOT NULL,
  patient_id TEXT NOT NULL,
  prescription_id TEXT NOT NULL,
  prescription_version INTEGER NOT NULL,
  started_utc_ns INTEGER NOT NULL,
  ended_utc_ns INTEGER NOT NULL,
  completed INTEGER NOT NULL CHECK (completed IN (0, 1)),
  blocks_completed INTEGER NOT NULL,
  blocks_prescribed INTEGER NOT NULL,
  received_utc_ns INTEGER NOT NULL,
  PRIMARY KEY (device_id, session_id)
);
CREATE INDEX exercise_sessions_patient ON exercise_sessions(patient_id, started_utc_ns);
)sql"},
    {4, "care teams: further therapists treating a patient", R"sql(
CREATE TABLE patient_care_team (
  patient_id TEXT NOT NULL REFERENCES patients(id),
  therapist_id TEXT NOT NULL REFERENCES therapists(id),
  added_utc_ns INTEGER NOT NULL,
  PRIMARY KEY (patient_id, therapist_id)
);
CREATE INDEX patient_care_team_therapist ON patient_care_team(therapist_id);
)sql"},
    {5, "the patient's time zone (\"\": the clinic's)", R"sql(
ALTER TABLE patients ADD COLUMN time_zone TEXT NOT NULL DEFAULT '' CHECK (length(time_zone) <= 64);
)sql"},
    {6, "the patient's language (BCP 47 tag, \"\": the display's own)", R"sql(
ALTER TABLE patients ADD COLUMN language TEXT NOT NULL DEFAULT '' CHECK (length(language) <= 35);
)sql"},
};
static_assert(std::size(kMigrations) == static_cast<std::size_t>(kClinicSchemaVersion));

// ------------------------------------------------------------ rows

tl::unexpected<Error> db_fail(const sqlite::Failure& f, const std::string& what) {
  const std::string msg = what + ": " + f.message;
  switch (f.code) {
    case SQLITE_CONSTRAINT_PRIMARYKEY:
    case SQLITE_CONSTRAINT_UNIQUE:
      return fail(Errc::kConflict, msg);
    case SQLITE_CONSTRAINT_FOREIGNKEY:
    case SQLITE_CONSTRAINT_CHECK:
    case SQLITE_CONSTRAINT_NOTNULL:
      return fail(Errc::kInvalid, msg);
    default:
      break;
  }
  if ((f.code & 0xff) == SQLITE_BUSY || (f.code & 0xff) == SQLITE_LOCKED)
    return fail(Errc::kUnavailable, msg + " (the database is locked by another process)");
  return fail(Errc::kStorage, msg);
}

// The fail function of the sqlite:: row loops for one statement.
auto failing(std::string what) {
  return [what = std::move(what)](const sqlite::Failure& f) { return db_fail(f, what); };
}

constexpr const char* kTherapistSelect =
    "SELECT id, name, role, active, created_utc_ns, updated_utc_ns, revision FROM therapists ";
Therapist read_therapist(const Stmt& s) {
  return {s.text(0), s.text(1), parse_role(s.text(2)).value_or(Role::kTherapist), s.boolean(3), s.i64(4),
          s.i64(5),  s.i64(6)};
}

constexpr const char* kPatientSelect =
    "SELECT id, alias, therapist_id, created_utc_ns, updated_utc_ns, revision, time_zone, language FROM patients ";
Patient read_patient(const Stmt& s) {
  return {s.text(0), s.text(1), s.text(2), s.i64(3), s.i64(4), s.i64(5), {}, s.text(6), s.text(7)};
}

CareTeamRow read_care_team(const Stmt& s) { return {s.text(0), s.text(1), s.i64(2)}; }

DeliveryRow read_delivery(const Stmt& s) {
  return {s.text(0), s.u32(1), s.text(2), s.text(3), s.i64(4), s.i64(5), s.i64(6)};
}

AuditEntry read_audit(const Stmt& s) {
  return {s.i64(0), s.i64(1), s.text(2), s.text(3), s.text(4), s.text(5), s.text(6)};
}

// "" as NULL: an optional reference to another row.
std::optional<std::string> null_if_empty(const std::string& v) {
  return v.empty() ? std::nullopt : std::optional<std::string>(v);
}

constexpr const char* kDeviceSelect =
    "SELECT id, model, serial, report_json, report_utc_ns, last_seen_utc_ns, assigned_patient_id, created_utc_ns, "
    "updated_utc_ns, revision FROM devices ";
DeviceRow read_device(const Stmt& s) {
  return {s.text(0), static_cast<DeviceModel>(s.i32(1)),
          s.text(2), s.opt_text(3),
          s.i64(4),  s.i64(5),
          s.text(6), s.i64(7),
          s.i64(8),  s.i64(9)};
}

constexpr const char* kVersionSelect =
    "SELECT v.prescription_id, v.version, v.issue_seq, v.therapist_id, v.issued_utc_ns, v.active, v.revoke_reason, "
    "v.plan_json, v.source_format, v.source_text, p.patient_id, p.device_id, d.state, d.reason, d.published_utc_ns, "
    "d.acked_utc_ns, d.updated_utc_ns FROM prescription_versions v JOIN prescriptions p ON p.id = v.prescription_id "
    "JOIN delivery d ON d.prescription_id = v.prescription_id AND d.version = v.version ";
IssuedRow read_issued(const Stmt& s) {
  IssuedRow r;
  r.version = {s.text(0),    s.u32(1),  s.i64(2),  s.text(3), s.i64(4),
               s.boolean(5), s.text(6), s.text(7), s.text(8), s.text(9)};
  r.patient_id = s.text(10);
  r.device_id = s.text(11);
  r.delivery = {r.version.prescription_id, r.version.version, s.text(12), s.text(13), s.i64(14), s.i64(15), s.i64(16)};
  return r;
}

constexpr const char* kSessionSelect =
    "SELECT device_id, session_id, patient_id, prescription_id, prescription_version, started_utc_ns, "
    "ended_utc_ns, completed, blocks_completed, blocks_prescribed, received_utc_ns FROM exercise_sessions ";
SessionReport read_session(const Stmt& s) {
  return {{s.text(0), s.text(1)}, s.text(2), s.text(3), s.u32(4), s.i64(5),
          s.i64(6),  s.boolean(7), s.u32(8),  s.u32(9),  s.i64(10)};
}

// One clinic.db connection's rows (ClinicRows, rows.hpp). Statements are
// prepared per call: none is hot enough to keep.
class SqliteRows final : public ClinicRows {
 public:
  SqliteRows(sqlite3* db, int schema_version) : db_(db), schema_version_(schema_version) {}
  ~SqliteRows() override { sqlite3_close_v2(db_); }
  SqliteRows(const SqliteRows&) = delete;
  SqliteRows& operator=(const SqliteRows&) = delete;

  int schema_version() const override { return schema_version_; }

  // BEGIN IMMEDIATE (kWrite, kExclusive) takes the write lock up front: one
  // writer at a time, so the checks made inside still hold at COMMIT.
  Status begin(Access a) override {
    if (sqlite3_get_autocommit(db_) == 0) return fail(Errc::kStorage, "a clinic database transaction is already open");
    if (!sqlite::exec(db_, a == Access::kRead ? "BEGIN" : "BEGIN IMMEDIATE"))
      return db_fail(sqlite::failure(db_), "cannot start a transaction");
    return {};
  }
  Status commit() override {
    if (!sqlite::exec(db_, "COMMIT")) return db_fail(sqlite::failure(db_), "commit failed");
    return {};
  }
  void rollback() noexcept override {
    // Some errors have rolled back already.
    if (sqlite3_get_autocommit(db_) == 0) sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
  }

  Result<std::optional<Therapist>> therapist(const std::string& id) override {
    return first("cannot read therapist " + id, read_therapist, std::string(kTherapistSelect) + "WHERE id = ?", id);
  }
  Result<std::vector<Therapist>> therapists() override {
    return all("cannot read therapists", read_therapist, std::string(kTherapistSelect) + "ORDER BY id");
  }
  Result<std::size_t> therapist_count() override {
    auto n = first(
        "cannot count therapists", [](const Stmt& q) { return static_cast<std::size_t>(q.i64(0)); },
        "SELECT count(*) FROM therapists");
    if (!n) return tl::unexpected(n.error());
    return n->value_or(0);
  }
  Result<std::optional<std::string>> password_hash(const std::string& therapist_id) override {
    return first(
        "cannot read therapist " + therapist_id, [](const Stmt& q) { return q.text(0); },
        "SELECT password_hash FROM therapists WHERE id = ?", therapist_id);
  }
  Status insert_therapist(const Therapist& t, const std::string& password_hash) override {
    return run("cannot add therapist " + t.id,
               "INSERT INTO therapists (id, name, role, password_hash, active, created_utc_ns, updated_utc_ns, "
               "revision) VALUES (?,?,?,?,?,?,?,?)",
               t.id, t.name, to_string(t.role), password_hash, t.active, t.created_utc_ns, t.updated_utc_ns,
               t.revision);
  }
  Status update_therapist(const Therapist& t, const std::optional<std::string>& password_hash,
                          std::int64_t expected_revision) override {
    return guarded("cannot update therapist " + t.id,
                   "UPDATE therapists SET name = ?, role = ?, active = ?, password_hash = COALESCE(?, password_hash), "
                   "updated_utc_ns = ?, revision = ? WHERE id = ? AND revision = ?",
                   t.name, to_string(t.role), t.active, password_hash, t.updated_utc_ns, t.revision, t.id,
                   expected_revision);
  }

  Result<std::optional<Patient>> patient(const std::string& id) override {
    return first("cannot read patient " + id, read_patient, std::string(kPatientSelect) + "WHERE id = ?", id);
  }
  Result<std::vector<Patient>> patients() override {
    return all("cannot read patients", read_patient, std::string(kPatientSelect) + "ORDER BY id");
  }
  Status insert_patient(const Patient& p) override {
    return run("cannot add patient " + p.id,
               "INSERT INTO patients (id, alias, therapist_id, created_utc_ns, updated_utc_ns, revision, time_zone, "
               "language) VALUES (?,?,?,?,?,?,?,?)",
               p.id, p.alias, null_if_empty(p.therapist_id), p.created_utc_ns, p.updated_utc_ns, p.revision,
               p.time_zone, p.language);
  }
  Status update_patient(const Patient& p, std::int64_t expected_revision) override {
    return guarded("cannot update patient " + p.id,
                   "UPDATE patients SET alias = ?, therapist_id = ?, updated_utc_ns = ?, revision = ?, time_zone = ?, "
                   "language = ? WHERE id = ? AND revision = ?",
                   p.alias, null_if_empty(p.therapist_id), p.updated_utc_ns, p.revision, p.time_zone, p.language,
                   p.id, expected_revision);
  }
  Result<std::vector<CareTeamRow>> care_team(const std::optional<std::string>& patient_id) override {
    const std::string select = "SELECT patient_id, therapist_id, added_utc_ns FROM patient_care_team";
    if (patient_id)
      return all("cannot read the care team of patient " + *patient_id, read_care_team,
                 select + " WHERE patient_id = ?", *patient_id);
    return all("cannot read care teams", read_care_team, select);
  }
  Status delete_care_team(const std::string& patient_id) override {
    return run("cannot change the care team of patient " + patient_id,
               "DELETE FROM patient_care_team WHERE patient_id = ?", patient_id);
  }
  Status insert_care_team(const CareTeamRow& r) override {
    return run("cannot change the care team of patient " + r.patient_id,
               "INSERT INTO patient_care_team (patient_id, therapist_id, added_utc_ns) VALUES (?,?,?)", r.patient_id,
               r.therapist_id, r.added_utc_ns);
  }
  Result<std::optional<PatientIdentity>> identity(const std::string& patient_id) override {
    return first(
        "cannot read identifying details",
        [](const Stmt& q) {
          return PatientIdentity{q.text(0), q.text(1), q.text(2), q.text(3), q.i64(4)};
        },
        "SELECT full_name, birth_date, record_number, contact, updated_utc_ns FROM patient_identity "
        "WHERE patient_id = ?",
        patient_id);
  }
  Status upsert_identity(const std::string& patient_id, const PatientIdentity& i) override {
    return run("cannot store identifying details",
               "INSERT INTO patient_identity (patient_id, full_name, birth_date, record_number, contact, "
               "updated_utc_ns) VALUES (?,?,?,?,?,?) ON CONFLICT (patient_id) DO UPDATE SET "
               "full_name = excluded.full_name, birth_date = excluded.birth_date, "
               "record_number = excluded.record_number, contact = excluded.contact, "
               "updated_utc_ns = excluded.updated_utc_ns",
               patient_id, i.full_name, i.birth_date, i.record_number, i.contact, i.updated_utc_ns);
  }

  Result<std::optional<DeviceRow>> device(const std::string& id) override {
    return first("cannot read device " + id, read_device, std::string(kDeviceSelect) + "WHERE id = ?", id);
  }
  Result<std::vector<DeviceRow>> devices() override {
    return all("cannot read devices", read_device, std::string(kDeviceSelect) + "ORDER BY id");
  }
  Status insert_device(const DeviceRow& d) override {
    return run("cannot add device " + d.id,
               "INSERT INTO devices (id, model, serial, report_json, report_utc_ns, last_seen_utc_ns, "
               "assigned_patient_id, created_utc_ns, updated_utc_ns, revision) VALUES (?,?,?,?,?,?,?,?,?,?)",
               d.id, static_cast<std::int32_t>(d.model), d.serial, d.report_json, d.report_utc_ns, d.last_seen_utc_ns,
               null_if_empty(d.assigned_patient_id), d.created_utc_ns, d.updated_utc_ns, d.revision);
  }
  Status update_device(const DeviceRow& d, std::int64_t expected_revision) override {
    return guarded("cannot update device " + d.id,
                   "UPDATE devices SET model = ?, serial = ?, report_json = ?, report_utc_ns = ?, "
                   "last_seen_utc_ns = MAX(last_seen_utc_ns, ?), assigned_patient_id = ?, updated_utc_ns = ?, "
                   "revision = ? WHERE id = ? AND revision = ?",
                   static_cast<std::int32_t>(d.model), d.serial, d.report_json, d.report_utc_ns, d.last_seen_utc_ns,
                   null_if_empty(d.assigned_patient_id), d.updated_utc_ns, d.revision, d.id, expected_revision);
  }
  Status raise_last_seen(const std::string& device_id, std::int64_t t_utc_ns) override {
    return run("cannot record when device " + device_id + " was seen",
               "UPDATE devices SET last_seen_utc_ns = ?1 WHERE id = ?2 AND last_seen_utc_ns < ?1", t_utc_ns, device_id);
  }

  Result<std::optional<PrescriptionRow>> prescription(const std::string& id) override {
    return first(
        "cannot read prescription " + id,
        [](const Stmt& q) {
          return PrescriptionRow{q.text(0), q.text(1), q.text(2), q.u32(3), q.i64(4)};
        },
        "SELECT id, patient_id, device_id, latest_version, created_utc_ns FROM prescriptions WHERE id = ?", id);
  }
  Status insert_prescription(const PrescriptionRow& p) override {
    return run("cannot create prescription " + p.id,
               "INSERT INTO prescriptions (id, patient_id, device_id, latest_version, created_utc_ns) "
               "VALUES (?,?,?,?,?)",
               p.id, p.patient_id, p.device_id, p.latest_version, p.created_utc_ns);
  }
  Status update_latest_version(const std::string& id, std::uint32_t latest, std::uint32_t expected) override {
    return guarded("cannot update prescription " + id,
                   "UPDATE prescriptions SET latest_version = ? WHERE id = ? AND latest_version = ?", latest, id,
                   expected);
  }
  Result<std::int64_t> max_issue_seq() override {
    auto n = first(
        "cannot number the prescription version", [](const Stmt& q) { return q.i64(0); },
        "SELECT COALESCE(MAX(issue_seq), 0) FROM prescription_versions");
    if (!n) return tl::unexpected(n.error());
    return n->value_or(0);
  }
  Status insert_version(const VersionRow& v) override {
    return run("cannot store prescription " + v.prescription_id + " version " + std::to_string(v.version),
               "INSERT INTO prescription_versions (prescription_id, version, issue_seq, therapist_id, "
               "issued_utc_ns, active, revoke_reason, plan_json, source_format, source_text) "
               "VALUES (?,?,?,?,?,?,?,?,?,?)",
               v.prescription_id, v.version, v.issue_seq, v.therapist_id, v.issued_utc_ns, v.active, v.revoke_reason,
               v.plan_json, v.source_format, v.source_text);
  }
  Result<std::optional<DeliveryRow>> delivery(const std::string& id, std::uint32_t version) override {
    return first("cannot read the delivery state", read_delivery,
                 "SELECT prescription_id, version, state, reason, published_utc_ns, acked_utc_ns, updated_utc_ns "
                 "FROM delivery WHERE prescription_id = ? AND version = ?",
                 id, version);
  }
  Status insert_delivery(const DeliveryRow& d) override {
    return run("cannot store the delivery state",
               "INSERT INTO delivery (prescription_id, version, state, reason, published_utc_ns, acked_utc_ns, "
               "updated_utc_ns) VALUES (?,?,?,?,?,?,?)",
               d.prescription_id, d.version, d.state, d.reason, d.published_utc_ns, d.acked_utc_ns, d.updated_utc_ns);
  }
  Status update_delivery(const DeliveryRow& d) override {
    return run("cannot store the delivery state",
               "UPDATE delivery SET state = ?, reason = ?, published_utc_ns = ?, acked_utc_ns = ?, "
               "updated_utc_ns = ? WHERE prescription_id = ? AND version = ?",
               d.state, d.reason, d.published_utc_ns, d.acked_utc_ns, d.updated_utc_ns, d.prescription_id, d.version);
  }
  Result<std::optional<IssuedRow>> version(const std::string& id, std::optional<std::uint32_t> version) override {
    if (version)
      return first("cannot read prescription " + id, read_issued,
                   std::string(kVersionSelect) + "WHERE v.prescription_id = ? AND v.version = ?", id, *version);
    return first("cannot read prescription " + id, read_issued,
                 std::string(kVersionSelect) + "WHERE v.prescription_id = ? AND v.version = p.latest_version", id);
  }
  Result<std::vector<IssuedRow>> history(const std::string& id) override {
    return all("cannot read prescription " + id, read_issued,
               std::string(kVersionSelect) + "WHERE v.prescription_id = ? ORDER BY v.version", id);
  }
  Result<std::vector<IssuedRow>> latest_versions(const std::optional<std::string>& patient_id,
                                                 const std::optional<std::string>& device_id) override {
    return all("cannot read prescriptions", read_issued,
               std::string(kVersionSelect) +
                   "WHERE v.version = p.latest_version AND (?1 IS NULL OR p.patient_id = ?1) "
                   "AND (?2 IS NULL OR p.device_id = ?2) ORDER BY v.issue_seq DESC",
               patient_id, device_id);
  }
  Result<std::vector<IssuedRow>> device_versions(const std::string& device_id) override {
    return all("cannot read prescriptions of device " + device_id, read_issued,
               std::string(kVersionSelect) + "WHERE p.device_id = ? ORDER BY v.issue_seq", device_id);
  }

  Result<std::optional<AuthSession>> auth_session(const std::string& token_hash) override {
    return first(
        "cannot read login sessions",
        [](const Stmt& q) { return AuthSession{q.text(0), q.text(1), q.i64(2), q.i64(3), q.i64(4), q.i64(5)}; },
        "SELECT token_hash, therapist_id, created_utc_ns, expires_utc_ns, last_used_utc_ns, idle_timeout_ns "
        "FROM auth_sessions WHERE token_hash = ?",
        token_hash);
  }
  Status insert_auth_session(const AuthSession& a) override {
    return run("cannot store the login session",
               "INSERT INTO auth_sessions (token_hash, therapist_id, created_utc_ns, expires_utc_ns, "
               "last_used_utc_ns, idle_timeout_ns) VALUES (?,?,?,?,?,?)",
               a.token_hash, a.therapist_id, a.created_utc_ns, a.expires_utc_ns, a.last_used_utc_ns, a.idle_timeout_ns);
  }
  Status touch_auth_session(const std::string& token_hash, std::int64_t t_utc_ns) override {
    return run("cannot update the login session",
               "UPDATE auth_sessions SET last_used_utc_ns = ?1 WHERE token_hash = ?2 AND last_used_utc_ns < ?1",
               t_utc_ns, token_hash);
  }
  Status delete_auth_session(const std::string& token_hash) override {
    return run("cannot end the login session", "DELETE FROM auth_sessions WHERE token_hash = ?", token_hash);
  }
  Status delete_auth_sessions_of(const std::string& therapist_id) override {
    return run("cannot end the therapist's sessions", "DELETE FROM auth_sessions WHERE therapist_id = ?", therapist_id);
  }
  Result<std::size_t> delete_expired_auth_sessions(std::int64_t t_utc_ns) override {
    return changes("cannot purge login sessions",
                   "DELETE FROM auth_sessions WHERE expires_utc_ns <= ?1 OR last_used_utc_ns + idle_timeout_ns <= ?1",
                   t_utc_ns);
  }

  Result<bool> upsert_session(const SessionReport& r) override {
    auto n =
        changes("cannot record session " + r.session.session_id,
                "INSERT INTO exercise_sessions (device_id, session_id, patient_id, prescription_id, "
                "prescription_version, started_utc_ns, ended_utc_ns, completed, blocks_completed, "
                "blocks_prescribed, received_utc_ns) VALUES (?1,?2,?3,?4,?5,?6,?7,?8,?9,?10,?11) "
                "ON CONFLICT (device_id, session_id) DO UPDATE SET patient_id = ?3, prescription_id = ?4, "
                "prescription_version = ?5, started_utc_ns = ?6, ended_utc_ns = ?7, completed = ?8, "
                "blocks_completed = ?9, blocks_prescribed = ?10, received_utc_ns = ?11 "
                "WHERE patient_id IS NOT ?3 OR prescription_id IS NOT ?4 OR prescription_version IS NOT ?5 OR "
                "started_utc_ns IS NOT ?6 OR ended_utc_ns IS NOT ?7 OR completed IS NOT ?8 OR "
                "blocks_completed IS NOT ?9 OR blocks_prescribed IS NOT ?10",
                r.session.device_id, r.session.session_id, r.patient_id, r.prescription_id, r.prescription_version, r.started_utc_ns,
                r.ended_utc_ns, r.completed, r.blocks_completed, r.blocks_prescribed, r.received_utc_ns);
    if (!n) return tl::unexpected(n.error());
    return *n > 0;
  }
  Result<std::vector<SessionReport>> sessions(const std::string& patient_id, std::int64_t from_utc_ns,
                                              std::int64_t to_utc_ns) override {
    return all("cannot read sessions", read_session,
               std::string(kSessionSelect) +
                   "WHERE patient_id = ? AND started_utc_ns >= ? AND started_utc_ns < ? ORDER BY started_utc_ns",
               patient_id, from_utc_ns, to_utc_ns);
  }

  Status insert_audit(const AuditEntry& e) override {
    return run("cannot write the audit log",
               "INSERT INTO audit_log (t_utc_ns, actor, action, entity_type, entity_id, detail) VALUES (?,?,?,?,?,?)",
               e.t_utc_ns, e.actor, e.action, e.entity_type, e.entity_id, e.detail);
  }
  Result<std::vector<AuditEntry>> audit(const AuditFilter& f) override {
    std::optional<std::string> actors, entities;
    if (f.scope) std::tie(actors, entities) = audit_scope_arrays(*f.scope);
    return all("cannot read the audit log", read_audit,
               "SELECT seq, t_utc_ns, actor, action, entity_type, entity_id, detail FROM audit_log WHERE seq > ?1 "
               "AND (?2 IS NULL OR entity_type = ?2) AND (?3 IS NULL OR entity_id = ?3) "
               "AND (?4 IS NULL OR actor = ?4) AND (?6 IS NULL OR actor IN (SELECT value FROM json_each(?6)) "
               "OR entity_type || char(31) || entity_id IN (SELECT value FROM json_each(?7))) "
               "ORDER BY seq DESC LIMIT ?5",
               f.after_seq, f.entity_type, f.entity_id, f.actor, static_cast<std::int64_t>(f.limit), actors, entities);
  }

 private:
  // One statement with its parameters bound in order (?N: the N-th).
  template <class... A>
  Stmt bound(std::string_view sql, const A&... a) {
    Stmt s(db_, sql);
    if (s) (s.bind(a), ...);
    return s;
  }
  template <class... A>
  Status run(const std::string& what, std::string_view sql, const A&... a) {
    Stmt s = bound(sql, a...);
    return sqlite::done(s, failing(what));
  }
  // How many rows the statement wrote.
  template <class... A>
  Result<std::size_t> changes(const std::string& what, std::string_view sql, const A&... a) {
    if (auto ok = run(what, sql, a...); !ok) return tl::unexpected(ok.error());
    return static_cast<std::size_t>(sqlite3_changes(db_));
  }
  // An update guarded by the row's revision: kConflict when no row was at it.
  template <class... A>
  Status guarded(const std::string& what, std::string_view sql, const A&... a) {
    auto n = changes(what, sql, a...);
    if (!n) return tl::unexpected(n.error());
    if (*n == 0) return fail(Errc::kConflict, what + ": the row changed meanwhile");
    return {};
  }
  template <class Read, class... A>
  Result<std::vector<sqlite::detail::RowOf<const Read&>>> all(const std::string& what, const Read& read,
                                                              std::string_view sql, const A&... a) {
    Stmt s = bound(sql, a...);
    return sqlite::all(s, read, failing(what));
  }
  template <class Read, class... A>
  Result<std::optional<sqlite::detail::RowOf<const Read&>>> first(const std::string& what, const Read& read,
                                                                  std::string_view sql, const A&... a) {
    Stmt s = bound(sql, a...);
    return sqlite::first(s, read, failing(what));
  }

  sqlite3* db_;
  int schema_version_;
};

// ------------------------------------------------------------ open

tl::unexpected<Error> refuse(Errc e, const std::string& path, const std::string& why) {
  return fail(e, "clinic database " + path + " " + why);
}

// Brings the schema from `version` to the target, one transaction per
// migration; a database that holds data is first copied to <path>.pre-v<N>.bak.
Status migrate(sqlite3* db, const std::string& path, const SqliteClinicOptions& options, bool had_data, int& version,
               std::string& backup_path) {
  const int target = options.migrate_to.value_or(kClinicSchemaVersion);
  if (version >= target) return {};
  if (had_data && options.backup_before_migration) {
    backup_path = path + ".pre-v" + std::to_string(version + 1) + ".bak";
    std::error_code ec;
    if (std::filesystem::exists(backup_path, ec))
      backup_path += "." + std::to_string(std::chrono::system_clock::now().time_since_epoch().count());
    // The backup is a full copy: as private as the database (VACUUM INTO takes an empty file).
    if (auto made = files::create_private(backup_path); !made || !*made)
      return fail(Errc::kStorage, "cannot create the backup " + backup_path + " before migrating" +
                                      (made ? std::string(": it already exists") : ": " + made.error().message));
    Stmt b(db, "VACUUM INTO ?");
    b.bind(backup_path);
    if (auto ok = sqlite::done(b, failing("cannot back up the database before migrating it to " + backup_path)); !ok)
      return ok;
  }
  for (const Migration& m : kMigrations) {
    if (m.version <= version || m.version > target) continue;
    sqlite::Transaction tx(db);
    if (!tx.begun()) return db_fail(sqlite::failure(db), "cannot start a transaction");
    if (auto ok = sqlite::exec(db, m.sql); !ok)
      return fail(Errc::kStorage, "schema migration to version " + std::to_string(m.version) + " (" + m.what +
                                      ") failed: " + ok.error().message + "; the database is left at version " +
                                      std::to_string(version));
    const std::string pragmas = "PRAGMA application_id = " + std::to_string(kClinicApplicationId) +
                                "; PRAGMA user_version = " + std::to_string(m.version);
    if (auto ok = sqlite::exec(db, pragmas.c_str()); !ok)
      return fail(Errc::kStorage, "cannot record the schema version: " + ok.error().message);
    if (auto ok = tx.commit(); !ok) return db_fail(sqlite::failure(db), "commit failed");
    version = m.version;
  }
  Stmt fk(db, "PRAGMA foreign_key_check");
  if (fk.prepared() && fk.step() == SQLITE_ROW)
    return fail(Errc::kStorage, "clinic database " + path + " violates a foreign key in table " + fk.text(0));
  return {};
}

std::int64_t pragma_i64(sqlite3* db, const char* sql) {
  Stmt s(db, sql);
  return s.step() == SQLITE_ROW ? s.i64(0) : 0;
}

}  // namespace

std::string default_clinic_database() { return paths::clinic_database(); }

SqliteClinicStore::SqliteClinicStore(std::unique_ptr<ClinicRows> rows, std::string path, std::string backup_path,
                                     std::vector<std::string> restricted_modes)
    : ClinicRules(std::move(rows)),
      path_(std::move(path)),
      backup_path_(std::move(backup_path)),
      restricted_modes_(std::move(restricted_modes)) {}

SqliteClinicStore::~SqliteClinicStore() = default;

Result<std::unique_ptr<SqliteClinicStore>> SqliteClinicStore::open(const std::string& path,
                                                                   const SqliteClinicOptions& options) {
  namespace fs = std::filesystem;
  if (path.empty()) return fail(Errc::kInvalid, "clinic database path is empty");
  std::error_code ec;
  if (fs::exists(path, ec)) {
    if (!fs::is_regular_file(path, ec)) return refuse(Errc::kInvalid, path, "is not a regular file");
    if (auto ok = sqlite::check_header(path); !ok)
      return refuse(Errc::kInvalid, path, ok.error().message + "; refusing to open it (left untouched)");
  } else {
    const fs::path parent = fs::path(path).parent_path();
    if (!parent.empty() && !fs::is_directory(parent, ec))
      return fail(Errc::kInvalid, "directory " + parent.string() + " of the clinic database does not exist");
  }
  // Patient data: 0600 when created, whatever the umask; never readable by every user.
  auto modes = files::prepare_private_database(path);
  if (!modes) return fail(Errc::kStorage, "clinic database " + path + ": " + modes.error().message);
  sqlite3* raw = nullptr;
  const int rc =
      sqlite3_open_v2(path.c_str(), &raw, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX, nullptr);
  std::unique_ptr<sqlite3, int (*)(sqlite3*)> db(raw, sqlite3_close_v2);
  if (rc != SQLITE_OK)
    return fail(Errc::kStorage, "cannot open clinic database " + path + ": " + sqlite::failure(raw).message);
  sqlite3_busy_timeout(raw, options.busy_timeout_ms);
  sqlite3_extended_result_codes(raw, 1);

  // Identify the file before changing anything in it.
  std::int64_t app_id = 0;
  {
    Stmt a(raw, "PRAGMA application_id");
    if (a.step() != SQLITE_ROW) return refuse(Errc::kInvalid, path, "cannot be read: " + sqlite::failure(raw).message);
    app_id = a.i64(0);
  }
  const std::int64_t user_version = pragma_i64(raw, "PRAGMA user_version");
  const bool empty = pragma_i64(raw, "SELECT count(*) FROM sqlite_master") == 0;
  if (!empty && app_id != kClinicApplicationId)
    return refuse(Errc::kInvalid, path,
                  "belongs to another application (application_id " + std::to_string(app_id) + "); refusing to use it");
  if (user_version > kClinicSchemaVersion)
    return refuse(Errc::kInvalid, path,
                  "has schema version " + std::to_string(user_version) + ", newer than this build's " +
                      std::to_string(kClinicSchemaVersion) + "; use a newer rehab-clinic");
  if (!empty) {
    Stmt q(raw, "PRAGMA quick_check");
    const std::string r = q.step() == SQLITE_ROW ? q.text(0) : sqlite::failure(raw).message;
    if (r != "ok") return refuse(Errc::kStorage, path, "failed its integrity check: " + r);
  }
  {
    Stmt w(raw, "PRAGMA journal_mode = WAL");
    if (w.step() != SQLITE_ROW || w.text(0) != "wal")
      return refuse(Errc::kStorage, path, "cannot switch to WAL journal");
  }
  if (!sqlite::exec(raw, "PRAGMA synchronous = FULL")) return db_fail(sqlite::failure(raw), "cannot set synchronous");
  if (!sqlite::exec(raw, "PRAGMA foreign_keys = ON"))
    return db_fail(sqlite::failure(raw), "cannot enable foreign keys");
  int version = static_cast<int>(user_version);
  std::string backup;
  if (auto ok = migrate(raw, path, options, !empty, version, backup); !ok) return tl::unexpected(ok.error());
  auto rows = std::make_unique<SqliteRows>(db.release(), version);
  return std::unique_ptr<SqliteClinicStore>(
      new SqliteClinicStore(std::move(rows), path, std::move(backup), std::move(*modes)));
}

}  // namespace rehab::prescription
