#include "clinic/prescription/sqlite_store.hpp"

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <iterator>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <unordered_map>
#include <utility>

#include <sqlite3.h>

#include <nlohmann/json.hpp>

#include "clinic/prescription/json_codec.hpp"
#include "device/core/file_mode.hpp"
#include "clinic/prescription/plan.hpp"
#include "clinic/prescription/timefmt.hpp"

namespace rehab::prescription {

using nlohmann::json;

namespace {

// ------------------------------------------------------------ schema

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
};
static_assert(std::size(kMigrations) == static_cast<std::size_t>(kClinicSchemaVersion));

// ------------------------------------------------------------ SQLite helpers

tl::unexpected<Error> db_fail(sqlite3* db, const std::string& what) {
  const int ext = sqlite3_extended_errcode(db);
  const std::string msg = what + ": " + sqlite3_errmsg(db);
  switch (ext) {
    case SQLITE_CONSTRAINT_PRIMARYKEY:
    case SQLITE_CONSTRAINT_UNIQUE: return fail(Errc::kConflict, msg);
    case SQLITE_CONSTRAINT_FOREIGNKEY:
    case SQLITE_CONSTRAINT_CHECK:
    case SQLITE_CONSTRAINT_NOTNULL: return fail(Errc::kInvalid, msg);
    case SQLITE_BUSY:
    case SQLITE_LOCKED: return fail(Errc::kUnavailable, msg + " (the database is locked by another process)");
    default: return fail(Errc::kStorage, msg);
  }
}

Status exec(sqlite3* db, const char* sql, const char* what) {
  char* err = nullptr;
  if (sqlite3_exec(db, sql, nullptr, nullptr, &err) != SQLITE_OK) {
    std::string m = err ? err : "unknown error";
    sqlite3_free(err);
    return fail(Errc::kStorage, std::string(what) + ": " + m);
  }
  return {};
}

class Stmt {
 public:
  Stmt(sqlite3* db, const char* sql) : db_(db) { rc_ = sqlite3_prepare_v2(db, sql, -1, &s_, nullptr); }
  ~Stmt() { sqlite3_finalize(s_); }
  Stmt(const Stmt&) = delete;
  Stmt& operator=(const Stmt&) = delete;

  bool prepared() const { return rc_ == SQLITE_OK; }
  Stmt& text(int i, const std::string& v) {
    sqlite3_bind_text(s_, i, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT);
    return *this;
  }
  // Empty string binds NULL (optional foreign keys).
  Stmt& text_or_null(int i, const std::string& v) {
    if (v.empty()) {
      sqlite3_bind_null(s_, i);
    } else {
      text(i, v);
    }
    return *this;
  }
  Stmt& i64(int i, std::int64_t v) {
    sqlite3_bind_int64(s_, i, static_cast<sqlite3_int64>(v));
    return *this;
  }
  // Steps once: SQLITE_ROW, SQLITE_DONE, or an error code.
  int step() { return sqlite3_step(s_); }
  // Runs a statement that returns no rows.
  Status run(const std::string& what) {
    if (!prepared()) return db_fail(db_, "cannot prepare (" + what + ")");
    const int rc = step();
    if (rc != SQLITE_DONE && rc != SQLITE_ROW) return db_fail(db_, what);
    return {};
  }
  std::int64_t col_i64(int c) const { return static_cast<std::int64_t>(sqlite3_column_int64(s_, c)); }
  std::string col_text(int c) const {
    const auto* p = sqlite3_column_text(s_, c);
    if (p == nullptr) return {};
    return std::string(reinterpret_cast<const char*>(p), static_cast<std::size_t>(sqlite3_column_bytes(s_, c)));
  }
  bool col_null(int c) const { return sqlite3_column_type(s_, c) == SQLITE_NULL; }

 private:
  sqlite3* db_;
  sqlite3_stmt* s_ = nullptr;
  int rc_ = SQLITE_ERROR;
};

// BEGIN IMMEDIATE: the write lock is taken up front, so the checks made
// inside the transaction still hold at COMMIT (optimistic versioning).
class Tx {
 public:
  explicit Tx(sqlite3* db) : db_(db) { ok_ = sqlite3_exec(db, "BEGIN IMMEDIATE", nullptr, nullptr, nullptr) == SQLITE_OK; }
  ~Tx() {
    if (ok_ && !done_) sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
  }
  Tx(const Tx&) = delete;
  Tx& operator=(const Tx&) = delete;
  Status begun() const {
    if (!ok_) return db_fail(db_, "cannot start a transaction");
    return {};
  }
  Status commit() {
    if (sqlite3_exec(db_, "COMMIT", nullptr, nullptr, nullptr) != SQLITE_OK) return db_fail(db_, "commit failed");
    done_ = true;
    return {};
  }

 private:
  sqlite3* db_;
  bool ok_ = false;
  bool done_ = false;
};

#define REHAB_TRY(expr)                                         \
  do {                                                          \
    if (auto rehab_try_ = (expr); !rehab_try_)                  \
      return tl::unexpected<Error>(std::move(rehab_try_).error()); \
  } while (false)

Status audit_row(sqlite3* db, const ChangeContext& ctx, const std::string& action, const std::string& type,
                 const std::string& id, const json& detail) {
  Stmt s(db, "INSERT INTO audit_log (t_utc_ns, actor, action, entity_type, entity_id, detail) VALUES (?,?,?,?,?,?)");
  s.i64(1, ctx.t_utc_ns).text(2, ctx.actor).text(3, action).text(4, type).text(5, id).text(6, detail.dump());
  return s.run("cannot write the audit log");
}

// "therapist:alice at 2024-05-01T10:00:00.000Z": the last change of an entity.
std::string last_change(sqlite3* db, const std::string& type, const std::string& id) {
  Stmt s(db, "SELECT actor, t_utc_ns FROM audit_log WHERE entity_type = ? AND entity_id = ? ORDER BY seq DESC LIMIT 1");
  s.text(1, type).text(2, id);
  if (s.prepared() && s.step() == SQLITE_ROW) return s.col_text(0) + " at " + format_utc(s.col_i64(1));
  return "someone else";
}

json change(const std::string& from, const std::string& to) { return {{"from", from}, {"to", to}}; }

// ------------------------------------------------------------ row readers

constexpr const char* kTherapistCols = "id, name, role, active, created_utc_ns, updated_utc_ns, revision";
Therapist read_therapist(const Stmt& s) {
  Therapist t;
  t.id = s.col_text(0);
  t.name = s.col_text(1);
  t.role = parse_role(s.col_text(2)).value_or(Role::kTherapist);
  t.active = s.col_i64(3) != 0;
  t.created_utc_ns = s.col_i64(4);
  t.updated_utc_ns = s.col_i64(5);
  t.revision = s.col_i64(6);
  return t;
}

constexpr const char* kPatientCols = "id, alias, therapist_id, created_utc_ns, updated_utc_ns, revision";
Patient read_patient(const Stmt& s) {
  Patient p;
  p.id = s.col_text(0);
  p.alias = s.col_text(1);
  p.therapist_id = s.col_text(2);
  p.created_utc_ns = s.col_i64(3);
  p.updated_utc_ns = s.col_i64(4);
  p.revision = s.col_i64(5);
  return p;
}

// A care team as given: sorted, without duplicates.
std::vector<std::string> normalised(std::vector<std::string> team) {
  std::sort(team.begin(), team.end());
  team.erase(std::unique(team.begin(), team.end()), team.end());
  return team;
}

Result<std::vector<std::string>> care_team_of(sqlite3* db, const std::string& patient_id) {
  Stmt s(db, "SELECT therapist_id FROM patient_care_team WHERE patient_id = ? ORDER BY therapist_id");
  s.text(1, patient_id);
  if (!s.prepared()) return db_fail(db, "cannot read the care team of patient " + patient_id);
  std::vector<std::string> out;
  int rc;
  while ((rc = s.step()) == SQLITE_ROW) out.push_back(s.col_text(0));
  if (rc != SQLITE_DONE) return db_fail(db, "cannot read the care team of patient " + patient_id);
  return out;
}

// Replaces a patient's care team (inside the caller's transaction).
Status store_care_team(sqlite3* db, const std::string& patient_id, const std::vector<std::string>& team,
                       std::int64_t t_utc_ns) {
  Stmt del(db, "DELETE FROM patient_care_team WHERE patient_id = ?");
  del.text(1, patient_id);
  if (auto ok = del.run("cannot change the care team of patient " + patient_id); !ok) return ok;
  for (const auto& t : team) {
    Stmt s(db, "SELECT 1 FROM therapists WHERE id = ?");
    s.text(1, t);
    if (!s.prepared() || s.step() != SQLITE_ROW)
      return fail(Errc::kInvalid, "care team of patient " + patient_id + ": therapist " + t + " does not exist");
    Stmt ins(db, "INSERT INTO patient_care_team (patient_id, therapist_id, added_utc_ns) VALUES (?,?,?)");
    ins.text(1, patient_id).text(2, t).i64(3, t_utc_ns);
    if (auto ok = ins.run("cannot change the care team of patient " + patient_id); !ok) return ok;
  }
  return {};
}

constexpr const char* kDeviceCols =
    "id, model, serial, report_json, report_utc_ns, last_seen_utc_ns, assigned_patient_id, created_utc_ns, "
    "updated_utc_ns, revision";
Result<Device> read_device(const Stmt& s) {
  Device d;
  d.id = s.col_text(0);
  d.model = static_cast<DeviceModel>(s.col_i64(1));
  d.serial = s.col_text(2);
  if (!s.col_null(3)) {
    json j = json::parse(s.col_text(3), nullptr, false);
    if (j.is_discarded()) return fail(Errc::kStorage, "device " + d.id + ": stored report is not JSON");
    auto r = device_report_from_json(j);
    if (!r) return fail(Errc::kStorage, "device " + d.id + ": " + r.error().message);
    d.report = *r;
  }
  d.report_utc_ns = s.col_i64(4);
  d.last_seen_utc_ns = s.col_i64(5);
  d.assigned_patient_id = s.col_text(6);
  d.created_utc_ns = s.col_i64(7);
  d.updated_utc_ns = s.col_i64(8);
  d.revision = s.col_i64(9);
  return d;
}

constexpr const char* kVersionSelect =
    "SELECT v.prescription_id, v.version, v.issue_seq, p.patient_id, p.device_id, v.therapist_id, v.issued_utc_ns, "
    "v.active, v.revoke_reason, v.plan_json, v.source_format, v.source_text, d.state, d.reason, d.published_utc_ns, "
    "d.acked_utc_ns FROM prescription_versions v JOIN prescriptions p ON p.id = v.prescription_id "
    "JOIN delivery d ON d.prescription_id = v.prescription_id AND d.version = v.version ";
Result<PrescriptionVersion> read_version(const Stmt& s) {
  PrescriptionVersion v;
  v.id = s.col_text(0);
  v.version = static_cast<std::uint32_t>(s.col_i64(1));
  v.issue_seq = s.col_i64(2);
  v.patient_id = s.col_text(3);
  v.device_id = s.col_text(4);
  v.therapist_id = s.col_text(5);
  v.issued_utc_ns = s.col_i64(6);
  v.active = s.col_i64(7) != 0;
  v.revoke_reason = s.col_text(8);
  json pj = json::parse(s.col_text(9), nullptr, false);
  if (pj.is_discarded())
    return fail(Errc::kStorage, "prescription " + v.id + " v" + std::to_string(v.version) + ": stored plan is not JSON");
  auto plan = plan_from_storage(pj);
  if (!plan)
    return fail(Errc::kStorage, "prescription " + v.id + " v" + std::to_string(v.version) + ": " + plan.error().message);
  v.plan = std::move(*plan);
  v.source_format = s.col_text(10);
  v.source_text = s.col_text(11);
  v.delivery = parse_delivery(s.col_text(12)).value_or(Delivery::kPending);
  v.delivery_reason = s.col_text(13);
  v.published_utc_ns = s.col_i64(14);
  v.acked_utc_ns = s.col_i64(15);
  return v;
}

Result<std::vector<PrescriptionVersion>> read_versions(Stmt& s, sqlite3* db) {
  if (!s.prepared()) return db_fail(db, "cannot read prescriptions");
  std::vector<PrescriptionVersion> out;
  int rc;
  while ((rc = s.step()) == SQLITE_ROW) {
    auto v = read_version(s);
    if (!v) return tl::unexpected(v.error());
    out.push_back(std::move(*v));
  }
  if (rc != SQLITE_DONE) return db_fail(db, "cannot read prescriptions");
  return out;
}

// The prescription in force on a device: latest version active. Returns
// (id, patient, version) or nullopt.
struct InForce {
  std::string id;
  std::string patient_id;
  std::uint32_t version;
};
Result<std::optional<InForce>> in_force(sqlite3* db, const std::string& device_id) {
  Stmt s(db,
         "SELECT p.id, p.patient_id, p.latest_version FROM prescriptions p JOIN prescription_versions v "
         "ON v.prescription_id = p.id AND v.version = p.latest_version WHERE p.device_id = ? AND v.active = 1 "
         "ORDER BY v.issue_seq DESC LIMIT 1");
  s.text(1, device_id);
  if (!s.prepared()) return db_fail(db, "cannot read prescriptions");
  const int rc = s.step();
  if (rc == SQLITE_ROW)
    return std::optional<InForce>(InForce{s.col_text(0), s.col_text(1), static_cast<std::uint32_t>(s.col_i64(2))});
  if (rc != SQLITE_DONE) return db_fail(db, "cannot read prescriptions");
  return std::optional<InForce>();
}

bool exists(sqlite3* db, const char* sql, const std::string& id) {
  Stmt s(db, sql);
  s.text(1, id);
  return s.prepared() && s.step() == SQLITE_ROW;
}

Result<std::int64_t> next_issue_seq(sqlite3* db) {
  Stmt s(db, "SELECT COALESCE(MAX(issue_seq), 0) + 1 FROM prescription_versions");
  if (!s.prepared() || s.step() != SQLITE_ROW) return db_fail(db, "cannot number the prescription version");
  return s.col_i64(0);
}

bool has_sqlite_header(const std::string& path, std::string& problem) {
  std::ifstream f(path, std::ios::binary);
  if (!f) {
    problem = "cannot read";
    return false;
  }
  char h[16] = {};
  f.read(h, sizeof h);
  if (f.gcount() == 0) return true;  // an empty file is an empty database
  if (f.gcount() < 16 || std::memcmp(h, "SQLite format 3\0", 16) != 0) {
    problem = "is not a SQLite database";
    return false;
  }
  return true;
}

}  // namespace

// ------------------------------------------------------------ open

std::string default_clinic_database() {
  if (const char* d = std::getenv("REHAB_DATA_DIR"); d != nullptr && *d != '\0') return std::string(d) + "/clinic.db";
  return "/var/lib/rehablink/clinic.db";
}

Result<std::unique_ptr<SqliteClinicStore>> SqliteClinicStore::open(const std::string& path,
                                                                   const SqliteClinicOptions& options) {
  namespace fs = std::filesystem;
  if (path.empty()) return fail(Errc::kInvalid, "clinic database path is empty");
  std::error_code ec;
  const bool existed = fs::exists(path, ec);
  if (existed) {
    if (!fs::is_regular_file(path, ec)) return fail(Errc::kInvalid, "clinic database " + path + " is not a regular file");
    std::string problem;
    if (!has_sqlite_header(path, problem))
      return fail(Errc::kInvalid, "clinic database " + path + " " + problem + "; refusing to open it (left untouched)");
  } else {
    const fs::path parent = fs::path(path).parent_path();
    if (!parent.empty() && !fs::is_directory(parent, ec))
      return fail(Errc::kInvalid, "directory " + parent.string() + " of the clinic database does not exist");
  }
  std::unique_ptr<SqliteClinicStore> st(new SqliteClinicStore());
  st->path_ = path;
  // Patient data: 0600 when created, whatever the umask; never readable by every user.
  auto modes = files::prepare_private_database(path);
  if (!modes) return fail(Errc::kStorage, "clinic database " + path + ": " + modes.error().message);
  st->restricted_modes_ = std::move(*modes);
  if (sqlite3_open_v2(path.c_str(), &st->db_, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX,
                      nullptr) != SQLITE_OK) {
    const std::string m = st->db_ ? sqlite3_errmsg(st->db_) : "out of memory";
    return fail(Errc::kStorage, "cannot open clinic database " + path + ": " + m);
  }
  sqlite3* db = st->db_;
  sqlite3_busy_timeout(db, options.busy_timeout_ms);
  sqlite3_extended_result_codes(db, 1);

  // Identify the file before changing anything in it.
  std::int64_t app_id = 0, user_version = 0, objects = 0;
  {
    Stmt a(db, "PRAGMA application_id");
    if (!a.prepared() || a.step() != SQLITE_ROW)
      return fail(Errc::kInvalid, "clinic database " + path + " cannot be read: " + sqlite3_errmsg(db));
    app_id = a.col_i64(0);
    Stmt u(db, "PRAGMA user_version");
    if (u.step() == SQLITE_ROW) user_version = u.col_i64(0);
    Stmt o(db, "SELECT count(*) FROM sqlite_master");
    if (o.step() == SQLITE_ROW) objects = o.col_i64(0);
  }
  const bool empty = objects == 0;
  if (!empty && app_id != kClinicApplicationId)
    return fail(Errc::kInvalid, "clinic database " + path +
                                    " belongs to another application (application_id " + std::to_string(app_id) +
                                    "); refusing to use it");
  if (user_version > kClinicSchemaVersion)
    return fail(Errc::kInvalid, "clinic database " + path + " has schema version " + std::to_string(user_version) +
                                    ", newer than this build's " + std::to_string(kClinicSchemaVersion) +
                                    "; use a newer rehab-clinic");
  if (!empty) {
    Stmt q(db, "PRAGMA quick_check");
    const std::string r = q.step() == SQLITE_ROW ? q.col_text(0) : std::string(sqlite3_errmsg(db));
    if (r != "ok") return fail(Errc::kStorage, "clinic database " + path + " failed its integrity check: " + r);
  }

  {
    Stmt w(db, "PRAGMA journal_mode = WAL");
    if (!w.prepared() || w.step() != SQLITE_ROW || w.col_text(0) != "wal")
      return fail(Errc::kStorage, "clinic database " + path + ": cannot switch to WAL journal");
  }
  REHAB_TRY(exec(db, "PRAGMA synchronous = FULL", "cannot set synchronous"));
  REHAB_TRY(exec(db, "PRAGMA foreign_keys = ON", "cannot enable foreign keys"));
  st->schema_version_ = static_cast<int>(user_version);
  REHAB_TRY(st->migrate(options, !empty));
  return st;
}

Status SqliteClinicStore::migrate(const SqliteClinicOptions& options, bool had_data) {
  const int target = options.migrate_to.value_or(kClinicSchemaVersion);
  if (schema_version_ >= target) return {};
  if (had_data && options.backup_before_migration) {
    backup_path_ = path_ + ".pre-v" + std::to_string(schema_version_ + 1) + ".bak";
    std::error_code ec;
    if (std::filesystem::exists(backup_path_, ec))
      backup_path_ += "." + std::to_string(std::chrono::system_clock::now().time_since_epoch().count());
    // The backup is a full copy: as private as the database (VACUUM INTO takes an empty file).
    if (auto made = files::create_private(backup_path_); !made || !*made)
      return fail(Errc::kStorage, "cannot create the backup " + backup_path_ + " before migrating" +
                                      (made ? std::string(": it already exists") : ": " + made.error().message));
    Stmt b(db_, "VACUUM INTO ?");
    b.text(1, backup_path_);
    if (auto ok = b.run("cannot back up the database before migrating it to " + backup_path_); !ok) return ok;
  }
  for (const Migration& m : kMigrations) {
    if (m.version <= schema_version_ || m.version > target) continue;
    Tx tx(db_);
    REHAB_TRY(tx.begun());
    char* err = nullptr;
    if (sqlite3_exec(db_, m.sql, nullptr, nullptr, &err) != SQLITE_OK) {
      std::string e = err ? err : "unknown error";
      sqlite3_free(err);
      return fail(Errc::kStorage, "schema migration to version " + std::to_string(m.version) + " (" + m.what +
                                      ") failed: " + e + "; the database is left at version " +
                                      std::to_string(schema_version_));
    }
    const std::string pragmas = "PRAGMA application_id = " + std::to_string(kClinicApplicationId) +
                                "; PRAGMA user_version = " + std::to_string(m.version);
    REHAB_TRY(exec(db_, pragmas.c_str(), "cannot record the schema version"));
    REHAB_TRY(tx.commit());
    schema_version_ = m.version;
  }
  Stmt fk(db_, "PRAGMA foreign_key_check");
  if (fk.prepared() && fk.step() == SQLITE_ROW)
    return fail(Errc::kStorage, "clinic database " + path_ + " violates a foreign key in table " + fk.col_text(0));
  return {};
}

SqliteClinicStore::~SqliteClinicStore() {
  if (db_ != nullptr) sqlite3_close_v2(db_);
}

// ------------------------------------------------------------ therapists

Result<Therapist> SqliteClinicStore::add_therapist(const NewTherapist& t, const ChangeContext& ctx) {
  Tx tx(db_);
  REHAB_TRY(tx.begun());
  if (exists(db_, "SELECT 1 FROM therapists WHERE id = ?", t.id))
    return fail(Errc::kConflict, "therapist " + t.id + " already exists");
  Stmt s(db_,
         "INSERT INTO therapists (id, name, role, password_hash, active, created_utc_ns, updated_utc_ns, revision) "
         "VALUES (?,?,?,?,1,?,?,1)");
  s.text(1, t.id).text(2, t.name).text(3, std::string(to_string(t.role))).text(4, t.password_hash);
  s.i64(5, ctx.t_utc_ns).i64(6, ctx.t_utc_ns);
  REHAB_TRY(s.run("cannot add therapist " + t.id));
  REHAB_TRY(audit_row(db_, ctx, "therapist.create", "therapist", t.id,
                      {{"name", t.name}, {"role", std::string(to_string(t.role))}}));
  REHAB_TRY(tx.commit());
  return therapist(t.id);
}

Result<Therapist> SqliteClinicStore::update_therapist(const TherapistUpdate& u, std::int64_t expected_revision,
                                                      const ChangeContext& ctx) {
  Tx tx(db_);
  REHAB_TRY(tx.begun());
  auto cur = therapist(u.id);
  if (!cur) return cur;
  if (cur->revision != expected_revision)
    return fail(Errc::kConflict, "therapist " + u.id + " was changed by " + last_change(db_, "therapist", u.id) +
                                     " (now revision " + std::to_string(cur->revision) +
                                     "); your change was based on revision " + std::to_string(expected_revision));
  json changed = json::object();
  Therapist next = *cur;
  if (u.name && *u.name != cur->name) {
    changed["name"] = change(cur->name, *u.name);
    next.name = *u.name;
  }
  if (u.role && *u.role != cur->role) {
    changed["role"] = change(std::string(to_string(cur->role)), std::string(to_string(*u.role)));
    next.role = *u.role;
  }
  if (u.active && *u.active != cur->active) {
    changed["active"] = {{"from", cur->active}, {"to", *u.active}};
    next.active = *u.active;
  }
  if (u.password_hash) changed["password"] = "changed";
  if (changed.empty()) return cur;
  Stmt s(db_,
         "UPDATE therapists SET name = ?, role = ?, active = ?, password_hash = COALESCE(?, password_hash), "
         "updated_utc_ns = ?, revision = revision + 1 WHERE id = ? AND revision = ?");
  s.text(1, next.name).text(2, std::string(to_string(next.role))).i64(3, next.active ? 1 : 0);
  if (u.password_hash) {
    s.text(4, *u.password_hash);
  } else {
    s.text_or_null(4, "");
  }
  s.i64(5, ctx.t_utc_ns).text(6, u.id).i64(7, expected_revision);
  REHAB_TRY(s.run("cannot update therapist " + u.id));
  if (!next.active || u.password_hash) {
    // A deactivated therapist or a new password ends every login session.
    Stmt d(db_, "DELETE FROM auth_sessions WHERE therapist_id = ?");
    d.text(1, u.id);
    REHAB_TRY(d.run("cannot end the therapist's sessions"));
  }
  REHAB_TRY(audit_row(db_, ctx, "therapist.update", "therapist", u.id, {{"changed", changed}}));
  REHAB_TRY(tx.commit());
  return therapist(u.id);
}

Result<Therapist> SqliteClinicStore::therapist(const std::string& id) {
  const std::string sql = std::string("SELECT ") + kTherapistCols + " FROM therapists WHERE id = ?";
  Stmt s(db_, sql.c_str());
  s.text(1, id);
  if (!s.prepared()) return db_fail(db_, "cannot read therapists");
  const int rc = s.step();
  if (rc == SQLITE_ROW) return read_therapist(s);
  if (rc != SQLITE_DONE) return db_fail(db_, "cannot read therapist " + id);
  return fail(Errc::kNotFound, "therapist " + id + " does not exist");
}

Result<std::string> SqliteClinicStore::password_hash(const std::string& therapist_id) {
  Stmt s(db_, "SELECT password_hash FROM therapists WHERE id = ?");
  s.text(1, therapist_id);
  if (!s.prepared()) return db_fail(db_, "cannot read therapists");
  const int rc = s.step();
  if (rc == SQLITE_ROW) return s.col_text(0);
  if (rc != SQLITE_DONE) return db_fail(db_, "cannot read therapist " + therapist_id);
  return fail(Errc::kNotFound, "therapist " + therapist_id + " does not exist");
}

Result<std::vector<Therapist>> SqliteClinicStore::therapists() {
  const std::string sql = std::string("SELECT ") + kTherapistCols + " FROM therapists ORDER BY id";
  Stmt s(db_, sql.c_str());
  if (!s.prepared()) return db_fail(db_, "cannot read therapists");
  std::vector<Therapist> out;
  int rc;
  while ((rc = s.step()) == SQLITE_ROW) out.push_back(read_therapist(s));
  if (rc != SQLITE_DONE) return db_fail(db_, "cannot read therapists");
  return out;
}

Result<std::size_t> SqliteClinicStore::therapist_count() {
  Stmt s(db_, "SELECT count(*) FROM therapists");
  if (!s.prepared() || s.step() != SQLITE_ROW) return db_fail(db_, "cannot count therapists");
  return static_cast<std::size_t>(s.col_i64(0));
}

// ------------------------------------------------------------ patients

Result<Patient> SqliteClinicStore::add_patient(const Patient& p, const std::optional<PatientIdentity>& identity,
                                               const ChangeContext& ctx) {
  Tx tx(db_);
  REHAB_TRY(tx.begun());
  if (exists(db_, "SELECT 1 FROM patients WHERE id = ?", p.id))
    return fail(Errc::kConflict, "patient " + p.id + " already exists");
  if (!p.therapist_id.empty() && !exists(db_, "SELECT 1 FROM therapists WHERE id = ?", p.therapist_id))
    return fail(Errc::kInvalid, "therapist " + p.therapist_id + " does not exist");
  Stmt s(db_,
         "INSERT INTO patients (id, alias, therapist_id, created_utc_ns, updated_utc_ns, revision) VALUES (?,?,?,?,?,1)");
  s.text(1, p.id).text(2, p.alias).text_or_null(3, p.therapist_id).i64(4, ctx.t_utc_ns).i64(5, ctx.t_utc_ns);
  REHAB_TRY(s.run("cannot add patient " + p.id));
  const auto team = normalised(p.care_team);
  REHAB_TRY(store_care_team(db_, p.id, team, ctx.t_utc_ns));
  if (identity) {
    Stmt i(db_,
           "INSERT INTO patient_identity (patient_id, full_name, birth_date, record_number, contact, updated_utc_ns) "
           "VALUES (?,?,?,?,?,?)");
    i.text(1, p.id).text(2, identity->full_name).text(3, identity->birth_date).text(4, identity->record_number);
    i.text(5, identity->contact).i64(6, ctx.t_utc_ns);
    REHAB_TRY(i.run("cannot store the patient's identifying details"));
  }
  REHAB_TRY(audit_row(db_, ctx, "patient.create", "patient", p.id,
                      {{"alias", p.alias},
                       {"therapist_id", p.therapist_id},
                       {"care_team", team},
                       {"identity", identity.has_value()}}));
  REHAB_TRY(tx.commit());
  return patient(p.id);
}

Result<Patient> SqliteClinicStore::update_patient(const PatientUpdate& u, std::int64_t expected_revision,
                                                  const ChangeContext& ctx) {
  Tx tx(db_);
  REHAB_TRY(tx.begun());
  auto cur = patient(u.id);
  if (!cur) return cur;
  if (cur->revision != expected_revision)
    return fail(Errc::kConflict, "patient " + u.id + " was changed by " + last_change(db_, "patient", u.id) +
                                     " (now revision " + std::to_string(cur->revision) +
                                     "); your change was based on revision " + std::to_string(expected_revision) +
                                     ": reload and apply it again");
  json changed = json::object();
  Patient next = *cur;
  if (u.alias && *u.alias != cur->alias) {
    changed["alias"] = change(cur->alias, *u.alias);
    next.alias = *u.alias;
  }
  if (u.therapist_id && *u.therapist_id != cur->therapist_id) {
    if (!u.therapist_id->empty() && !exists(db_, "SELECT 1 FROM therapists WHERE id = ?", *u.therapist_id))
      return fail(Errc::kInvalid, "therapist " + *u.therapist_id + " does not exist");
    changed["therapist_id"] = change(cur->therapist_id, *u.therapist_id);
    next.therapist_id = *u.therapist_id;
  }
  std::optional<std::vector<std::string>> team;
  if (u.care_team && normalised(*u.care_team) != cur->care_team) {
    team = normalised(*u.care_team);
    changed["care_team"] = {{"from", cur->care_team}, {"to", *team}};
  }
  if (changed.empty()) return cur;
  Stmt s(db_,
         "UPDATE patients SET alias = ?, therapist_id = ?, updated_utc_ns = ?, revision = revision + 1 "
         "WHERE id = ? AND revision = ?");
  s.text(1, next.alias).text_or_null(2, next.therapist_id).i64(3, ctx.t_utc_ns).text(4, u.id).i64(5, expected_revision);
  REHAB_TRY(s.run("cannot update patient " + u.id));
  if (team) REHAB_TRY(store_care_team(db_, u.id, *team, ctx.t_utc_ns));
  REHAB_TRY(audit_row(db_, ctx, "patient.update", "patient", u.id, {{"changed", changed}}));
  REHAB_TRY(tx.commit());
  return patient(u.id);
}

Result<Patient> SqliteClinicStore::patient(const std::string& id) {
  const std::string sql = std::string("SELECT ") + kPatientCols + " FROM patients WHERE id = ?";
  Stmt s(db_, sql.c_str());
  s.text(1, id);
  if (!s.prepared()) return db_fail(db_, "cannot read patients");
  const int rc = s.step();
  if (rc != SQLITE_ROW && rc != SQLITE_DONE) return db_fail(db_, "cannot read patient " + id);
  if (rc == SQLITE_DONE) return fail(Errc::kNotFound, "patient " + id + " does not exist");
  Patient p = read_patient(s);
  auto team = care_team_of(db_, id);
  if (!team) return tl::unexpected(team.error());
  p.care_team = std::move(*team);
  return p;
}

Result<std::vector<Patient>> SqliteClinicStore::patients() {
  const std::string sql = std::string("SELECT ") + kPatientCols + " FROM patients ORDER BY id";
  Stmt s(db_, sql.c_str());
  if (!s.prepared()) return db_fail(db_, "cannot read patients");
  std::vector<Patient> out;
  int rc;
  while ((rc = s.step()) == SQLITE_ROW) out.push_back(read_patient(s));
  if (rc != SQLITE_DONE) return db_fail(db_, "cannot read patients");
  // Care teams in one query.
  std::unordered_map<std::string, std::size_t> at;
  for (std::size_t i = 0; i < out.size(); ++i) at.emplace(out[i].id, i);
  Stmt t(db_, "SELECT patient_id, therapist_id FROM patient_care_team ORDER BY patient_id, therapist_id");
  if (!t.prepared()) return db_fail(db_, "cannot read care teams");
  while ((rc = t.step()) == SQLITE_ROW)
    if (auto it = at.find(t.col_text(0)); it != at.end()) out[it->second].care_team.push_back(t.col_text(1));
  if (rc != SQLITE_DONE) return db_fail(db_, "cannot read care teams");
  return out;
}

Result<std::optional<PatientIdentity>> SqliteClinicStore::read_identity(const std::string& patient_id,
                                                                        const ChangeContext& ctx) {
  Tx tx(db_);
  REHAB_TRY(tx.begun());
  if (!exists(db_, "SELECT 1 FROM patients WHERE id = ?", patient_id))
    return fail(Errc::kNotFound, "patient " + patient_id + " does not exist");
  Stmt s(db_,
         "SELECT full_name, birth_date, record_number, contact, updated_utc_ns FROM patient_identity WHERE patient_id = ?");
  s.text(1, patient_id);
  if (!s.prepared()) return db_fail(db_, "cannot read identifying details");
  std::optional<PatientIdentity> out;
  const int rc = s.step();
  if (rc == SQLITE_ROW) {
    out = PatientIdentity{s.col_text(0), s.col_text(1), s.col_text(2), s.col_text(3), s.col_i64(4)};
  } else if (rc != SQLITE_DONE) {
    return db_fail(db_, "cannot read identifying details");
  }
  REHAB_TRY(audit_row(db_, ctx, "patient.identity.read", "patient", patient_id, {{"present", out.has_value()}}));
  REHAB_TRY(tx.commit());
  return out;
}

Status SqliteClinicStore::set_identity(const std::string& patient_id, const PatientIdentity& identity,
                                       const ChangeContext& ctx) {
  Tx tx(db_);
  REHAB_TRY(tx.begun());
  if (!exists(db_, "SELECT 1 FROM patients WHERE id = ?", patient_id))
    return fail(Errc::kNotFound, "patient " + patient_id + " does not exist");
  Stmt s(db_,
         "INSERT INTO patient_identity (patient_id, full_name, birth_date, record_number, contact, updated_utc_ns) "
         "VALUES (?,?,?,?,?,?) ON CONFLICT (patient_id) DO UPDATE SET full_name = excluded.full_name, "
         "birth_date = excluded.birth_date, record_number = excluded.record_number, contact = excluded.contact, "
         "updated_utc_ns = excluded.updated_utc_ns");
  s.text(1, patient_id).text(2, identity.full_name).text(3, identity.birth_date).text(4, identity.record_number);
  s.text(5, identity.contact).i64(6, ctx.t_utc_ns);
  REHAB_TRY(s.run("cannot store identifying details"));
  // The audit names which fields are set, never their values.
  json fields = json::array();
  if (!identity.full_name.empty()) fields.push_back("full_name");
  if (!identity.birth_date.empty()) fields.push_back("birth_date");
  if (!identity.record_number.empty()) fields.push_back("record_number");
  if (!identity.contact.empty()) fields.push_back("contact");
  REHAB_TRY(audit_row(db_, ctx, "patient.identity.set", "patient", patient_id, {{"fields", fields}}));
  return tx.commit();
}

// ------------------------------------------------------------ devices

Result<Device> SqliteClinicStore::register_device(const DeviceRegistration& r, const ChangeContext& ctx) {
  Tx tx(db_);
  REHAB_TRY(tx.begun());
  if (exists(db_, "SELECT 1 FROM devices WHERE id = ?", r.id))
    return fail(Errc::kConflict, "device " + r.id + " already exists");
  Stmt s(db_,
         "INSERT INTO devices (id, model, serial, created_utc_ns, updated_utc_ns, revision) VALUES (?,?,?,?,?,1)");
  s.text(1, r.id).i64(2, static_cast<std::int64_t>(r.model)).text(3, r.serial).i64(4, ctx.t_utc_ns).i64(5, ctx.t_utc_ns);
  REHAB_TRY(s.run("cannot register device " + r.id));
  REHAB_TRY(audit_row(db_, ctx, "device.register", "device", r.id,
                      {{"model", std::string(to_string(r.model))}, {"serial", r.serial}}));
  REHAB_TRY(tx.commit());
  return device(r.id);
}

Result<Device> SqliteClinicStore::apply_device_info(const DeviceInfoUpdate& u, const ChangeContext& ctx) {
  Tx tx(db_);
  REHAB_TRY(tx.begun());
  const std::string report = to_json(u.report).dump();
  auto cur = device(u.id);
  if (!cur && kind(cur.error()) != Errc::kNotFound) return cur;
  if (!cur) {
    Stmt s(db_,
           "INSERT INTO devices (id, model, serial, report_json, report_utc_ns, last_seen_utc_ns, created_utc_ns, "
           "updated_utc_ns, revision) VALUES (?,?,?,?,?,?,?,?,1)");
    s.text(1, u.id).i64(2, static_cast<std::int64_t>(u.model)).text(3, u.serial).text(4, report);
    s.i64(5, u.received_utc_ns).i64(6, u.received_utc_ns).i64(7, ctx.t_utc_ns).i64(8, ctx.t_utc_ns);
    REHAB_TRY(s.run("cannot add device " + u.id));
    REHAB_TRY(audit_row(db_, ctx, "device.discover", "device", u.id,
                        {{"model", std::string(to_string(u.model))},
                         {"serial", u.serial},
                         {"calibration_version", u.report.calibration_version}}));
  } else {
    json changed = json::object();
    if (cur->model != u.model)
      changed["model"] = change(std::string(to_string(cur->model)), std::string(to_string(u.model)));
    if (cur->serial != u.serial) changed["serial"] = change(cur->serial, u.serial);
    const std::string old_report = cur->report ? to_json(*cur->report).dump() : "";
    if (old_report != report) {
      json rc = json::object();
      if (!cur->report || cur->report->calibration_version != u.report.calibration_version)
        rc["calibration_version"] = {{"from", cur->report ? cur->report->calibration_version : 0},
                                     {"to", u.report.calibration_version}};
      if (!cur->report || cur->report->software_version != u.report.software_version)
        rc["software_version"] = change(cur->report ? cur->report->software_version : "", u.report.software_version);
      changed["report"] = rc.empty() ? json("limits or geometry changed") : rc;
    }
    if (changed.empty()) {
      Stmt s(db_,
             "UPDATE devices SET report_utc_ns = ?, last_seen_utc_ns = MAX(last_seen_utc_ns, ?) WHERE id = ?");
      s.i64(1, u.received_utc_ns).i64(2, u.received_utc_ns).text(3, u.id);
      REHAB_TRY(s.run("cannot update device " + u.id));
    } else {
      Stmt s(db_,
             "UPDATE devices SET model = ?, serial = ?, report_json = ?, report_utc_ns = ?, "
             "last_seen_utc_ns = MAX(last_seen_utc_ns, ?), updated_utc_ns = ?, revision = revision + 1 WHERE id = ?");
      s.i64(1, static_cast<std::int64_t>(u.model)).text(2, u.serial).text(3, report).i64(4, u.received_utc_ns);
      s.i64(5, u.received_utc_ns).i64(6, ctx.t_utc_ns).text(7, u.id);
      REHAB_TRY(s.run("cannot update device " + u.id));
      REHAB_TRY(audit_row(db_, ctx, "device.info", "device", u.id, {{"changed", changed}}));
    }
  }
  REHAB_TRY(tx.commit());
  return device(u.id);
}

Status SqliteClinicStore::record_device_seen(const std::string& device_id, std::int64_t t_utc_ns) {
  Stmt s(db_, "UPDATE devices SET last_seen_utc_ns = ? WHERE id = ? AND last_seen_utc_ns < ?");
  s.i64(1, t_utc_ns).text(2, device_id).i64(3, t_utc_ns);
  return s.run("cannot record when device " + device_id + " was seen");
}

Result<Device> SqliteClinicStore::assign_device(const std::string& device_id, const std::string& patient_id,
                                                std::optional<std::int64_t> expected_revision,
                                                const ChangeContext& ctx) {
  Tx tx(db_);
  REHAB_TRY(tx.begun());
  auto cur = device(device_id);
  if (!cur) return cur;
  if (!patient_id.empty() && !exists(db_, "SELECT 1 FROM patients WHERE id = ?", patient_id))
    return fail(Errc::kNotFound, "patient " + patient_id + " does not exist");
  if (expected_revision && *expected_revision != cur->revision)
    return fail(Errc::kConflict, "device " + device_id + " was changed by " + last_change(db_, "device", device_id) +
                                     " (now revision " + std::to_string(cur->revision) +
                                     "); your change was based on revision " + std::to_string(*expected_revision));
  if (cur->assigned_patient_id == patient_id) return cur;
  auto force = in_force(db_, device_id);
  if (!force) return tl::unexpected(force.error());
  if (*force && (*force)->patient_id != patient_id)
    return fail(Errc::kConflict, "device " + device_id + " runs prescription " + (*force)->id + " (version " +
                                     std::to_string((*force)->version) + ") of patient " + (*force)->patient_id +
                                     ": revoke it before assigning the device to " +
                                     (patient_id.empty() ? std::string("nobody") : "patient " + patient_id));
  Stmt s(db_,
         "UPDATE devices SET assigned_patient_id = ?, updated_utc_ns = ?, revision = revision + 1 WHERE id = ?");
  s.text_or_null(1, patient_id).i64(2, ctx.t_utc_ns).text(3, device_id);
  REHAB_TRY(s.run("cannot assign device " + device_id));
  REHAB_TRY(audit_row(db_, ctx, patient_id.empty() ? "device.unassign" : "device.assign", "device", device_id,
                      {{"patient_id", change(cur->assigned_patient_id, patient_id)}}));
  REHAB_TRY(tx.commit());
  return device(device_id);
}

Result<Device> SqliteClinicStore::device(const std::string& id) {
  const std::string sql = std::string("SELECT ") + kDeviceCols + " FROM devices WHERE id = ?";
  Stmt s(db_, sql.c_str());
  s.text(1, id);
  if (!s.prepared()) return db_fail(db_, "cannot read devices");
  const int rc = s.step();
  if (rc == SQLITE_ROW) return read_device(s);
  if (rc != SQLITE_DONE) return db_fail(db_, "cannot read device " + id);
  return fail(Errc::kNotFound, "device " + id + " does not exist");
}

Result<std::vector<Device>> SqliteClinicStore::devices() {
  const std::string sql = std::string("SELECT ") + kDeviceCols + " FROM devices ORDER BY id";
  Stmt s(db_, sql.c_str());
  if (!s.prepared()) return db_fail(db_, "cannot read devices");
  std::vector<Device> out;
  int rc;
  while ((rc = s.step()) == SQLITE_ROW) {
    auto d = read_device(s);
    if (!d) return tl::unexpected(d.error());
    out.push_back(std::move(*d));
  }
  if (rc != SQLITE_DONE) return db_fail(db_, "cannot read devices");
  return out;
}

// ------------------------------------------------------------ prescriptions

Result<PrescriptionVersion> SqliteClinicStore::issue(const NewVersion& v, const ChangeContext& ctx) {
  Tx tx(db_);
  REHAB_TRY(tx.begun());
  if (!exists(db_, "SELECT 1 FROM patients WHERE id = ?", v.patient_id))
    return fail(Errc::kNotFound, "patient " + v.patient_id + " does not exist");
  auto dev = device(v.device_id);
  if (!dev) return tl::unexpected(dev.error());
  if (!dev->assigned_patient_id.empty() && dev->assigned_patient_id != v.patient_id)
    return fail(Errc::kConflict, "device " + v.device_id + " is assigned to patient " + dev->assigned_patient_id +
                                     ", not " + v.patient_id);
  if (dev->model != v.plan.model)
    return fail(Errc::kInvalid, "the plan is for a " + std::string(to_string(v.plan.model)) + " but device " +
                                    v.device_id + " is a " + std::string(to_string(dev->model)));
  std::string id = v.prescription_id;
  std::uint32_t version = 1;
  if (id.empty()) {
    id = v.new_id;
    if (id.empty()) return fail(Errc::kInvalid, "a new prescription needs an id");
    if (exists(db_, "SELECT 1 FROM prescriptions WHERE id = ?", id))
      return fail(Errc::kConflict, "prescription " + id + " already exists");
    auto force = in_force(db_, v.device_id);
    if (!force) return tl::unexpected(force.error());
    if (*force)
      return fail(Errc::kConflict, "device " + v.device_id + " already runs prescription " + (*force)->id +
                                       " (version " + std::to_string((*force)->version) +
                                       "): issue a new version of it or revoke it first");
    Stmt p(db_,
           "INSERT INTO prescriptions (id, patient_id, device_id, latest_version, created_utc_ns) VALUES (?,?,?,1,?)");
    p.text(1, id).text(2, v.patient_id).text(3, v.device_id).i64(4, ctx.t_utc_ns);
    REHAB_TRY(p.run("cannot create prescription " + id));
  } else {
    auto latest = prescription(id, std::nullopt);
    if (!latest) return latest;
    if (latest->patient_id != v.patient_id || latest->device_id != v.device_id)
      return fail(Errc::kInvalid, "prescription " + id + " belongs to patient " + latest->patient_id + " on device " +
                                      latest->device_id + ", not patient " + v.patient_id + " on device " + v.device_id);
    if (v.base_version && *v.base_version != latest->version)
      return fail(Errc::kConflict, "prescription " + id + " is at version " + std::to_string(latest->version) +
                                       " (issued by " + latest->therapist_id + " at " +
                                       format_utc(latest->issued_utc_ns) + "); your edit was based on version " +
                                       std::to_string(*v.base_version) + ": reload it and apply your changes again");
    if (!latest->active)
      return fail(Errc::kConflict, "prescription " + id + " was revoked at version " + std::to_string(latest->version) +
                                       "; issue a new prescription instead");
    version = latest->version + 1;
    Stmt p(db_, "UPDATE prescriptions SET latest_version = ? WHERE id = ? AND latest_version = ?");
    p.i64(1, version).text(2, id).i64(3, latest->version);
    REHAB_TRY(p.run("cannot update prescription " + id));
  }
  if (dev->assigned_patient_id.empty()) {
    // A free device goes to the patient it is prescribed for.
    Stmt a(db_, "UPDATE devices SET assigned_patient_id = ?, updated_utc_ns = ?, revision = revision + 1 WHERE id = ?");
    a.text(1, v.patient_id).i64(2, ctx.t_utc_ns).text(3, v.device_id);
    REHAB_TRY(a.run("cannot assign device " + v.device_id));
    REHAB_TRY(audit_row(db_, ctx, "device.assign", "device", v.device_id,
                        {{"patient_id", change("", v.patient_id)}, {"by", "prescription " + id}}));
  }
  auto seq = next_issue_seq(db_);
  if (!seq) return tl::unexpected(seq.error());
  Stmt s(db_,
         "INSERT INTO prescription_versions (prescription_id, version, issue_seq, therapist_id, issued_utc_ns, active, "
         "revoke_reason, plan_json, source_format, source_text) VALUES (?,?,?,?,?,1,'',?,?,?)");
  s.text(1, id).i64(2, version).i64(3, *seq).text(4, v.therapist_id).i64(5, ctx.t_utc_ns);
  s.text(6, plan_to_storage(v.plan).dump()).text(7, v.source_format).text(8, v.source_text);
  REHAB_TRY(s.run("cannot store prescription " + id + " version " + std::to_string(version)));
  Stmt d(db_, "INSERT INTO delivery (prescription_id, version, state, updated_utc_ns) VALUES (?,?,'pending',?)");
  d.text(1, id).i64(2, version).i64(3, ctx.t_utc_ns);
  REHAB_TRY(d.run("cannot store the delivery state"));
  json detail = {{"version", version},
                 {"patient_id", v.patient_id},
                 {"device_id", v.device_id},
                 {"blocks", v.plan.blocks.size()},
                 {"source_format", v.source_format}};
  if (v.base_version) detail["base_version"] = *v.base_version;
  REHAB_TRY(audit_row(db_, ctx, "prescription.issue", "prescription", id, detail));
  REHAB_TRY(tx.commit());
  return prescription(id, version);
}

Result<PrescriptionVersion> SqliteClinicStore::revoke(const std::string& prescription_id,
                                                      std::optional<std::uint32_t> base_version,
                                                      const std::string& therapist_id, const std::string& reason,
                                                      const ChangeContext& ctx) {
  Tx tx(db_);
  REHAB_TRY(tx.begun());
  auto latest = prescription(prescription_id, std::nullopt);
  if (!latest) return latest;
  if (base_version && *base_version != latest->version)
    return fail(Errc::kConflict, "prescription " + prescription_id + " is at version " +
                                     std::to_string(latest->version) + " (issued by " + latest->therapist_id + " at " +
                                     format_utc(latest->issued_utc_ns) + "); your request was based on version " +
                                     std::to_string(*base_version));
  if (!latest->active)
    return fail(Errc::kConflict, "prescription " + prescription_id + " is already revoked (version " +
                                     std::to_string(latest->version) + ")");
  const std::uint32_t version = latest->version + 1;
  Stmt p(db_, "UPDATE prescriptions SET latest_version = ? WHERE id = ? AND latest_version = ?");
  p.i64(1, version).text(2, prescription_id).i64(3, latest->version);
  REHAB_TRY(p.run("cannot update prescription " + prescription_id));
  auto seq = next_issue_seq(db_);
  if (!seq) return tl::unexpected(seq.error());
  Stmt s(db_,
         "INSERT INTO prescription_versions (prescription_id, version, issue_seq, therapist_id, issued_utc_ns, active, "
         "revoke_reason, plan_json, source_format, source_text) VALUES (?,?,?,?,?,0,?,?,'','')");
  s.text(1, prescription_id).i64(2, version).i64(3, *seq).text(4, therapist_id).i64(5, ctx.t_utc_ns).text(6, reason);
  s.text(7, plan_to_storage(latest->plan).dump());
  REHAB_TRY(s.run("cannot store the revocation of " + prescription_id));
  Stmt d(db_, "INSERT INTO delivery (prescription_id, version, state, updated_utc_ns) VALUES (?,?,'pending',?)");
  d.text(1, prescription_id).i64(2, version).i64(3, ctx.t_utc_ns);
  REHAB_TRY(d.run("cannot store the delivery state"));
  REHAB_TRY(audit_row(db_, ctx, "prescription.revoke", "prescription", prescription_id,
                      {{"version", version}, {"reason", reason}}));
  REHAB_TRY(tx.commit());
  return prescription(prescription_id, version);
}

Result<PrescriptionVersion> SqliteClinicStore::prescription(const std::string& id, std::optional<std::uint32_t> version) {
  const std::string sql = std::string(kVersionSelect) +
                          (version ? "WHERE v.prescription_id = ? AND v.version = ?"
                                   : "WHERE v.prescription_id = ? AND v.version = p.latest_version");
  Stmt s(db_, sql.c_str());
  s.text(1, id);
  if (version) s.i64(2, *version);
  auto rows = read_versions(s, db_);
  if (!rows) return tl::unexpected(rows.error());
  if (rows->empty()) {
    if (version && exists(db_, "SELECT 1 FROM prescriptions WHERE id = ?", id))
      return fail(Errc::kNotFound, "prescription " + id + " has no version " + std::to_string(*version));
    return fail(Errc::kNotFound, "prescription " + id + " does not exist");
  }
  return std::move(rows->front());
}

Result<std::vector<PrescriptionVersion>> SqliteClinicStore::history(const std::string& id) {
  const std::string sql = std::string(kVersionSelect) + "WHERE v.prescription_id = ? ORDER BY v.version";
  Stmt s(db_, sql.c_str());
  s.text(1, id);
  auto rows = read_versions(s, db_);
  if (rows && rows->empty()) return fail(Errc::kNotFound, "prescription " + id + " does not exist");
  return rows;
}

Result<std::vector<PrescriptionVersion>> SqliteClinicStore::prescriptions(const PrescriptionFilter& f) {
  const std::string sql = std::string(kVersionSelect) +
                          "WHERE v.version = p.latest_version AND (?1 IS NULL OR p.patient_id = ?1) "
                          "AND (?2 IS NULL OR p.device_id = ?2) ORDER BY v.issue_seq DESC";
  Stmt s(db_, sql.c_str());
  if (f.patient_id) s.text(1, *f.patient_id);
  if (f.device_id) s.text(2, *f.device_id);
  return read_versions(s, db_);
}

Result<std::vector<PrescriptionVersion>> SqliteClinicStore::device_versions(const std::string& device_id) {
  const std::string sql = std::string(kVersionSelect) + "WHERE p.device_id = ? ORDER BY v.issue_seq";
  Stmt s(db_, sql.c_str());
  s.text(1, device_id);
  return read_versions(s, db_);
}

Status SqliteClinicStore::set_delivery(const std::string& id, std::uint32_t version, Delivery state,
                                       const std::string& reason, std::int64_t published_utc_ns,
                                       std::int64_t acked_utc_ns, const ChangeContext& ctx) {
  Tx tx(db_);
  REHAB_TRY(tx.begun());
  Stmt c(db_, "SELECT state, reason FROM delivery WHERE prescription_id = ? AND version = ?");
  c.text(1, id).i64(2, version);
  if (!c.prepared()) return db_fail(db_, "cannot read the delivery state");
  const int rc = c.step();
  if (rc == SQLITE_DONE)
    return fail(Errc::kNotFound, "prescription " + id + " has no version " + std::to_string(version));
  if (rc != SQLITE_ROW) return db_fail(db_, "cannot read the delivery state");
  const std::string from = c.col_text(0), from_reason = c.col_text(1);
  const std::string to(to_string(state));
  Stmt s(db_,
         "UPDATE delivery SET state = ?, reason = ?, published_utc_ns = CASE WHEN ? = 0 THEN published_utc_ns ELSE ? END, "
         "acked_utc_ns = CASE WHEN ? = 0 THEN acked_utc_ns ELSE ? END, updated_utc_ns = ? "
         "WHERE prescription_id = ? AND version = ?");
  s.text(1, to).text(2, reason).i64(3, published_utc_ns).i64(4, published_utc_ns).i64(5, acked_utc_ns);
  s.i64(6, acked_utc_ns).i64(7, ctx.t_utc_ns).text(8, id).i64(9, version);
  REHAB_TRY(s.run("cannot store the delivery state"));
  if (from != to || from_reason != reason) {
    json detail = {{"version", version}, {"from", from}, {"to", to}};
    if (!reason.empty()) detail["reason"] = reason;
    REHAB_TRY(audit_row(db_, ctx, "prescription.delivery", "prescription", id, detail));
  }
  return tx.commit();
}

// ------------------------------------------------------------ login sessions

Status SqliteClinicStore::create_auth_session(const AuthSession& a, const ChangeContext& ctx) {
  Tx tx(db_);
  REHAB_TRY(tx.begun());
  Stmt s(db_,
         "INSERT INTO auth_sessions (token_hash, therapist_id, created_utc_ns, expires_utc_ns, last_used_utc_ns, "
         "idle_timeout_ns) VALUES (?,?,?,?,?,?)");
  s.text(1, a.token_hash).text(2, a.therapist_id).i64(3, a.created_utc_ns).i64(4, a.expires_utc_ns);
  s.i64(5, a.last_used_utc_ns).i64(6, a.idle_timeout_ns);
  REHAB_TRY(s.run("cannot store the login session"));
  // The token hash's prefix lets an administrator match log lines to sessions.
  REHAB_TRY(audit_row(db_, ctx, "login", "therapist", a.therapist_id,
                      {{"session", a.token_hash.substr(0, 8)}, {"expires_utc", format_utc(a.expires_utc_ns)}}));
  return tx.commit();
}

Result<std::optional<AuthSession>> SqliteClinicStore::auth_session(const std::string& token_hash) {
  Stmt s(db_,
         "SELECT token_hash, therapist_id, created_utc_ns, expires_utc_ns, last_used_utc_ns, idle_timeout_ns "
         "FROM auth_sessions WHERE token_hash = ?");
  s.text(1, token_hash);
  if (!s.prepared()) return db_fail(db_, "cannot read login sessions");
  const int rc = s.step();
  if (rc == SQLITE_DONE) return std::optional<AuthSession>();
  if (rc != SQLITE_ROW) return db_fail(db_, "cannot read login sessions");
  return std::optional<AuthSession>(
      AuthSession{s.col_text(0), s.col_text(1), s.col_i64(2), s.col_i64(3), s.col_i64(4), s.col_i64(5)});
}

Status SqliteClinicStore::touch_auth_session(const std::string& token_hash, std::int64_t t_utc_ns) {
  Stmt s(db_, "UPDATE auth_sessions SET last_used_utc_ns = ? WHERE token_hash = ? AND last_used_utc_ns < ?");
  s.i64(1, t_utc_ns).text(2, token_hash).i64(3, t_utc_ns);
  return s.run("cannot update the login session");
}

Status SqliteClinicStore::delete_auth_session(const std::string& token_hash, const ChangeContext& ctx) {
  Tx tx(db_);
  REHAB_TRY(tx.begun());
  auto cur = auth_session(token_hash);
  if (!cur) return tl::unexpected(cur.error());
  if (!*cur) return tx.commit();
  Stmt s(db_, "DELETE FROM auth_sessions WHERE token_hash = ?");
  s.text(1, token_hash);
  REHAB_TRY(s.run("cannot end the login session"));
  REHAB_TRY(audit_row(db_, ctx, "logout", "therapist", (*cur)->therapist_id, {{"session", token_hash.substr(0, 8)}}));
  return tx.commit();
}

Result<std::size_t> SqliteClinicStore::purge_auth_sessions(std::int64_t t_utc_ns) {
  Stmt s(db_, "DELETE FROM auth_sessions WHERE expires_utc_ns <= ?1 OR last_used_utc_ns + idle_timeout_ns <= ?1");
  s.i64(1, t_utc_ns);
  REHAB_TRY(s.run("cannot purge login sessions"));
  return static_cast<std::size_t>(sqlite3_changes(db_));
}

// ------------------------------------------------------------ exercise sessions

Result<bool> SqliteClinicStore::record_session(const SessionRecord& r) {
  Stmt s(db_,
         "INSERT INTO exercise_sessions (device_id, session_id, patient_id, prescription_id, prescription_version, "
         "started_utc_ns, ended_utc_ns, completed, blocks_completed, blocks_prescribed, received_utc_ns) "
         "VALUES (?1,?2,?3,?4,?5,?6,?7,?8,?9,?10,?11) ON CONFLICT (device_id, session_id) DO UPDATE SET "
         "patient_id = ?3, prescription_id = ?4, prescription_version = ?5, started_utc_ns = ?6, ended_utc_ns = ?7, "
         "completed = ?8, blocks_completed = ?9, blocks_prescribed = ?10, received_utc_ns = ?11 "
         "WHERE patient_id IS NOT ?3 OR prescription_id IS NOT ?4 OR prescription_version IS NOT ?5 OR "
         "started_utc_ns IS NOT ?6 OR ended_utc_ns IS NOT ?7 OR completed IS NOT ?8 OR blocks_completed IS NOT ?9 OR "
         "blocks_prescribed IS NOT ?10");
  s.text(1, r.device_id).text(2, r.session_id).text(3, r.patient_id).text(4, r.prescription_id);
  s.i64(5, r.prescription_version).i64(6, r.started_utc_ns).i64(7, r.ended_utc_ns).i64(8, r.completed ? 1 : 0);
  s.i64(9, r.blocks_completed).i64(10, r.blocks_prescribed).i64(11, r.received_utc_ns);
  REHAB_TRY(s.run("cannot record session " + r.session_id));
  return sqlite3_changes(db_) > 0;
}

Result<std::vector<SessionRecord>> SqliteClinicStore::sessions(const std::string& patient_id, std::int64_t from_utc_ns,
                                                               std::int64_t to_utc_ns) {
  Stmt s(db_,
         "SELECT device_id, session_id, patient_id, prescription_id, prescription_version, started_utc_ns, "
         "ended_utc_ns, completed, blocks_completed, blocks_prescribed, received_utc_ns FROM exercise_sessions "
         "WHERE patient_id = ? AND started_utc_ns >= ? AND started_utc_ns < ? ORDER BY started_utc_ns");
  s.text(1, patient_id).i64(2, from_utc_ns).i64(3, to_utc_ns);
  if (!s.prepared()) return db_fail(db_, "cannot read sessions");
  std::vector<SessionRecord> out;
  int rc;
  while ((rc = s.step()) == SQLITE_ROW) {
    SessionRecord r;
    r.device_id = s.col_text(0);
    r.session_id = s.col_text(1);
    r.patient_id = s.col_text(2);
    r.prescription_id = s.col_text(3);
    r.prescription_version = static_cast<std::uint32_t>(s.col_i64(4));
    r.started_utc_ns = s.col_i64(5);
    r.ended_utc_ns = s.col_i64(6);
    r.completed = s.col_i64(7) != 0;
    r.blocks_completed = static_cast<std::uint32_t>(s.col_i64(8));
    r.blocks_prescribed = static_cast<std::uint32_t>(s.col_i64(9));
    r.received_utc_ns = s.col_i64(10);
    out.push_back(std::move(r));
  }
  if (rc != SQLITE_DONE) return db_fail(db_, "cannot read sessions");
  return out;
}

// ------------------------------------------------------------ audit

Status SqliteClinicStore::append_audit(const AuditEntry& e) {
  json detail = json::parse(e.detail.empty() ? std::string("{}") : e.detail, nullptr, false);
  if (detail.is_discarded()) detail = {{"text", e.detail}};
  return audit_row(db_, {e.actor, e.t_utc_ns}, e.action, e.entity_type, e.entity_id, detail);
}

Result<std::vector<AuditEntry>> SqliteClinicStore::audit(const AuditFilter& f) {
  Stmt s(db_,
         "SELECT seq, t_utc_ns, actor, action, entity_type, entity_id, detail FROM audit_log WHERE seq > ?1 "
         "AND (?2 IS NULL OR entity_type = ?2) AND (?3 IS NULL OR entity_id = ?3) AND (?4 IS NULL OR actor = ?4) "
         "AND (?6 IS NULL OR actor IN (SELECT value FROM json_each(?6)) "
         "OR entity_type || char(31) || entity_id IN (SELECT value FROM json_each(?7))) "
         "ORDER BY seq DESC LIMIT ?5");
  s.i64(1, f.after_seq);
  if (f.entity_type) s.text(2, *f.entity_type);
  if (f.entity_id) s.text(3, *f.entity_id);
  if (f.actor) s.text(4, *f.actor);
  if (f.scope) {
    json keys = json::array();
    for (const auto& [type, id] : f.scope->entities) keys.push_back(type + '\x1f' + id);
    const auto h = json::error_handler_t::replace;
    s.text(6, json(f.scope->actors).dump(-1, ' ', false, h)).text(7, keys.dump(-1, ' ', false, h));
  }
  s.i64(5, static_cast<std::int64_t>(std::min<std::size_t>(f.limit, 10000)));
  if (!s.prepared()) return db_fail(db_, "cannot read the audit log");
  std::vector<AuditEntry> out;
  int rc;
  while ((rc = s.step()) == SQLITE_ROW)
    out.push_back({s.col_i64(0), s.col_i64(1), s.col_text(2), s.col_text(3), s.col_text(4), s.col_text(5), s.col_text(6)});
  if (rc != SQLITE_DONE) return db_fail(db_, "cannot read the audit log");
  return out;
}

}  // namespace rehab::prescription
