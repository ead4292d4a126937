#include "clinic/recording/sqlite_store.hpp"

#include <sqlite3.h>

#include <bit>
#include <chrono>
#include <cstdio>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <system_error>
#include <utility>
#include <vector>

#include "clinic/recording/sample_block.hpp"
#include "clinic/recording/sample_stream.hpp"
#include "device/core/file_mode.hpp"

namespace rehab::recording {

static_assert(std::endian::native == std::endian::little,
              "sample arrays are stored as little-endian doubles; add byte swapping for this target");

void WriteBatch::clear() noexcept {
  device_infos.clear();
  device_progress.clear();
  sessions.clear();
  blocks.clear();
  samples.clear();
  events.clear();
  faults.clear();
  commands.clear();
  prescriptions.clear();
  gaps.clear();
  summaries.clear();
  run.reset();
}

const char* to_string(EndReason r) noexcept {
  switch (r) {
    case EndReason::kOpen: return "open";
    case EndReason::kStopped: return "stopped";
    case EndReason::kAborted: return "aborted";
  }
  return "unknown";
}

const char* to_string(EventKind k) noexcept {
  switch (k) {
    case EventKind::kStart: return "start";
    case EventKind::kBlockStart: return "block_start";
    case EventKind::kRepetition: return "repetition";
    case EventKind::kBlockEnd: return "block_end";
    case EventKind::kRestStart: return "rest_start";
    case EventKind::kRestEnd: return "rest_end";
    case EventKind::kPause: return "pause";
    case EventKind::kResume: return "resume";
    case EventKind::kStop: return "stop";
    case EventKind::kAbort: return "abort";
    case EventKind::kRecorderSequenceReset: return "recorder_sequence_reset";
    case EventKind::kRecorderResumed: return "recorder_resumed";
  }
  return "unknown";
}

std::string default_site_database() {
  const char* dir = std::getenv("REHAB_DATA_DIR");
  if (dir && *dir) return (std::filesystem::path(dir) / "site.db").string();
  return "/var/lib/rehablink/site.db";
}

namespace {

// Schema migrations, applied in order; migration i brings the schema to version i + 1.
// Never edit a released migration: add a new one.
const char* const kMigrations[] = {
    // v1
    R"sql(
CREATE TABLE devices (
  device_id TEXT PRIMARY KEY,
  model INTEGER NOT NULL DEFAULT 0,
  serial TEXT NOT NULL DEFAULT '',
  software_version TEXT NOT NULL DEFAULT '',
  hardware_backend TEXT NOT NULL DEFAULT '',
  control_rate_hz REAL,
  state_rate_hz REAL,
  calibration_version INTEGER NOT NULL DEFAULT 0,
  started_utc_ns INTEGER,
  detail_json TEXT NOT NULL DEFAULT '',
  last_sequence INTEGER,
  last_seen_utc_ns INTEGER
);
CREATE TABLE sessions (
  id INTEGER PRIMARY KEY,
  device_id TEXT NOT NULL REFERENCES devices(device_id),
  session_id TEXT NOT NULL,
  patient_id TEXT NOT NULL DEFAULT '',
  prescription_id TEXT NOT NULL DEFAULT '',
  prescription_version INTEGER NOT NULL DEFAULT 0,
  started_utc_ns INTEGER NOT NULL,
  ended_utc_ns INTEGER,
  end_reason INTEGER NOT NULL DEFAULT 0,
  blocks_completed INTEGER NOT NULL DEFAULT 0,
  samples_recorded INTEGER NOT NULL DEFAULT 0,
  samples_lost INTEGER NOT NULL DEFAULT 0,
  gaps INTEGER NOT NULL DEFAULT 0,
  first_sequence INTEGER NOT NULL DEFAULT 0,
  last_sequence INTEGER NOT NULL DEFAULT 0,
  UNIQUE (device_id, session_id)
);
CREATE INDEX sessions_by_patient ON sessions(patient_id, started_utc_ns);
CREATE INDEX sessions_by_device ON sessions(device_id, started_utc_ns);
CREATE INDEX sessions_by_time ON sessions(started_utc_ns);
CREATE INDEX sessions_by_session_id ON sessions(session_id);
CREATE TABLE blocks (
  session_ref INTEGER NOT NULL REFERENCES sessions(id),
  block_index INTEGER NOT NULL,
  mode INTEGER NOT NULL DEFAULT 0,
  started_utc_ns INTEGER NOT NULL,
  ended_utc_ns INTEGER,
  repetitions INTEGER NOT NULL DEFAULT 0,
  PRIMARY KEY (session_ref, block_index)
);
CREATE TABLE state_samples (
  session_ref INTEGER NOT NULL REFERENCES sessions(id),
  seq INTEGER NOT NULL,
  cycle INTEGER NOT NULL,
  t_utc_ns INTEGER NOT NULL,
  t_mono_ns INTEGER NOT NULL,
  block_index INTEGER NOT NULL,
  repetition INTEGER NOT NULL,
  mode INTEGER NOT NULL,
  safety INTEGER NOT NULL,
  fault INTEGER NOT NULL,
  joint_position BLOB NOT NULL,
  joint_velocity BLOB NOT NULL,
  joint_effort BLOB NOT NULL,
  joint_reference BLOB NOT NULL,
  task_position BLOB NOT NULL,
  task_velocity BLOB NOT NULL,
  task_reference BLOB NOT NULL,
  force BLOB NOT NULL,
  torque BLOB NOT NULL,
  condition_number REAL,
  loop_overruns INTEGER NOT NULL
);
CREATE INDEX state_samples_by_session_time ON state_samples(session_ref, t_utc_ns);
CREATE TABLE events (
  id INTEGER PRIMARY KEY,
  device_id TEXT NOT NULL,
  session_ref INTEGER REFERENCES sessions(id),
  event_sequence INTEGER NOT NULL,
  t_utc_ns INTEGER NOT NULL,
  kind INTEGER NOT NULL,
  patient_id TEXT NOT NULL DEFAULT '',
  prescription_id TEXT NOT NULL DEFAULT '',
  prescription_version INTEGER NOT NULL DEFAULT 0,
  block_index INTEGER NOT NULL DEFAULT 0,
  repetition INTEGER NOT NULL DEFAULT 0,
  mode INTEGER NOT NULL DEFAULT 0,
  state_sequence INTEGER NOT NULL DEFAULT 0,
  detail TEXT NOT NULL DEFAULT '',
  UNIQUE (device_id, event_sequence, t_utc_ns, kind)
);
CREATE INDEX events_by_session ON events(session_ref, t_utc_ns);
CREATE INDEX events_by_device ON events(device_id, t_utc_ns);
CREATE TABLE faults (
  id INTEGER PRIMARY KEY,
  device_id TEXT NOT NULL,
  session_ref INTEGER REFERENCES sessions(id),
  fault_sequence INTEGER NOT NULL,
  t_utc_ns INTEGER NOT NULL,
  code INTEGER NOT NULL,
  severity INTEGER NOT NULL,
  active INTEGER NOT NULL,
  axis INTEGER NOT NULL,
  measured_si REAL,
  limit_si REAL,
  message TEXT NOT NULL DEFAULT '',
  UNIQUE (device_id, fault_sequence, t_utc_ns)
);
CREATE INDEX faults_by_session ON faults(session_ref, t_utc_ns);
CREATE INDEX faults_by_device ON faults(device_id, t_utc_ns);
CREATE TABLE commands (
  id INTEGER PRIMARY KEY,
  device_id TEXT NOT NULL,
  session_id TEXT NOT NULL DEFAULT '',
  command_sequence INTEGER NOT NULL,
  t_utc_ns INTEGER NOT NULL,
  kind INTEGER NOT NULL,
  issuer TEXT NOT NULL DEFAULT '',
  block_json TEXT NOT NULL DEFAULT '',
  calibration_version INTEGER NOT NULL DEFAULT 0,
  UNIQUE (device_id, command_sequence, t_utc_ns)
);
CREATE INDEX commands_by_device ON commands(device_id, t_utc_ns);
CREATE TABLE prescriptions (
  id INTEGER PRIMARY KEY,
  device_id TEXT NOT NULL,
  prescription_id TEXT NOT NULL,
  version INTEGER NOT NULL,
  patient_id TEXT NOT NULL DEFAULT '',
  therapist_id TEXT NOT NULL DEFAULT '',
  issued_utc_ns INTEGER NOT NULL,
  active INTEGER NOT NULL,
  body_json TEXT NOT NULL DEFAULT '',
  first_seen_utc_ns INTEGER NOT NULL,
  UNIQUE (device_id, prescription_id, version, active)
);
CREATE INDEX prescriptions_by_patient ON prescriptions(patient_id, issued_utc_ns);
CREATE TABLE gaps (
  id INTEGER PRIMARY KEY,
  device_id TEXT NOT NULL,
  session_ref INTEGER REFERENCES sessions(id),
  first_missing INTEGER NOT NULL,
  count INTEGER NOT NULL,
  before_utc_ns INTEGER NOT NULL,
  after_utc_ns INTEGER NOT NULL
);
CREATE INDEX gaps_by_session ON gaps(session_ref);
CREATE INDEX gaps_by_device ON gaps(device_id, after_utc_ns);
CREATE TABLE summaries (
  session_ref INTEGER NOT NULL REFERENCES sessions(id),
  block_index INTEGER NOT NULL,
  computed_utc_ns INTEGER NOT NULL,
  mode INTEGER, samples INTEGER, movement_time_s REAL,
  md_0 REAL, md_1 REAL, md_2 REAL, rmsd_0 REAL, rmsd_1 REAL, rmsd_2 REAL,
  min_0 REAL, min_1 REAL, min_2 REAL, max_0 REAL, max_1 REAL, max_2 REAL,
  rom_0 REAL, rom_1 REAL, rom_2 REAL,
  path_length_si REAL, mean_speed_si REAL, peak_speed_si REAL, sparc REAL, ldlj REAL,
  velocity_peaks INTEGER, force_mean_n REAL, force_peak_n REAL, force_rms_n REAL,
  torque_mean_nm REAL, torque_peak_nm REAL, repetitions INTEGER,
  PRIMARY KEY (session_ref, block_index)
);
CREATE TABLE recorder_runs (
  run_id INTEGER PRIMARY KEY,
  started_utc_ns INTEGER NOT NULL,
  updated_utc_ns INTEGER NOT NULL,
  stopped_utc_ns INTEGER,
  host TEXT NOT NULL DEFAULT '',
  pid INTEGER NOT NULL DEFAULT 0,
  samples_received INTEGER NOT NULL DEFAULT 0,
  samples_stored INTEGER NOT NULL DEFAULT 0,
  samples_dropped INTEGER NOT NULL DEFAULT 0,
  records_dropped INTEGER NOT NULL DEFAULT 0,
  samples_idle INTEGER NOT NULL DEFAULT 0,
  duplicates INTEGER NOT NULL DEFAULT 0
);
CREATE TABLE schema_migrations (
  version INTEGER PRIMARY KEY,
  applied_utc_ns INTEGER NOT NULL
);
)sql",
    // v2: samples in compressed blocks (sample_block.hpp), one row per commit
    // and session. Rows of state_samples written before stay and are read too.
    R"sql(
CREATE TABLE sample_blocks (
  id INTEGER PRIMARY KEY,
  session_ref INTEGER NOT NULL REFERENCES sessions(id),
  t_first_utc_ns INTEGER NOT NULL,
  t_last_utc_ns INTEGER NOT NULL,
  first_seq INTEGER NOT NULL,
  last_seq INTEGER NOT NULL,
  samples INTEGER NOT NULL,
  data BLOB NOT NULL
);
CREATE INDEX sample_blocks_by_session_time ON sample_blocks(session_ref, t_first_utc_ns);
)sql",
};
constexpr int kMigrationCount = static_cast<int>(std::size(kMigrations));
static_assert(kMigrationCount == kSqliteSchemaVersion);

std::string sqlite_message(sqlite3* db) { return db ? sqlite3_errmsg(db) : "out of memory"; }

// RAII prepared statement with typed binds; SQLite details stay in this file.
class Stmt {
 public:
  Stmt() = default;
  Stmt(sqlite3* db, const char* sql) : db_(db) {
    if (sqlite3_prepare_v3(db, sql, -1, SQLITE_PREPARE_PERSISTENT, &s_, nullptr) != SQLITE_OK) {
      error_ = sqlite_message(db);
      s_ = nullptr;
    }
  }
  ~Stmt() { sqlite3_finalize(s_); }
  Stmt(Stmt&& o) noexcept : db_(o.db_), s_(std::exchange(o.s_, nullptr)), error_(std::move(o.error_)) {}
  Stmt& operator=(Stmt&& o) noexcept {
    std::swap(db_, o.db_);
    std::swap(s_, o.s_);
    std::swap(error_, o.error_);
    return *this;
  }
  explicit operator bool() const { return s_ != nullptr; }
  const std::string& error() const { return error_; }
  std::string error_message() const { return sqlite_message(db_); }

  Stmt& reset() {
    sqlite3_reset(s_);
    sqlite3_clear_bindings(s_);
    i_ = 0;
    return *this;
  }
  Stmt& bind(std::int64_t v) { sqlite3_bind_int64(s_, ++i_, v); return *this; }
  Stmt& bind_u64(std::uint64_t v) { return bind(static_cast<std::int64_t>(v)); }
  Stmt& bind(std::uint32_t v) { return bind(static_cast<std::int64_t>(v)); }
  Stmt& bind(std::int32_t v) { return bind(static_cast<std::int64_t>(v)); }
  Stmt& bind(bool v) { return bind(static_cast<std::int64_t>(v ? 1 : 0)); }
  // NaN (an undefined metric) is stored as NULL and read back as NaN.
  Stmt& bind(double v) {
    if (std::isnan(v)) {
      sqlite3_bind_null(s_, ++i_);
    } else {
      sqlite3_bind_double(s_, ++i_, v);
    }
    return *this;
  }
  Stmt& bind(std::string_view v) {
    sqlite3_bind_text(s_, ++i_, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT);
    return *this;
  }
  Stmt& bind(const std::string& v) { return bind(std::string_view(v)); }
  Stmt& bind(const char* v) { return bind(std::string_view(v)); }
  Stmt& bind(const Axes& a) {
    sqlite3_bind_blob(s_, ++i_, a.data(), static_cast<int>(sizeof(a)), SQLITE_STATIC);
    return *this;
  }
  Stmt& bind_blob(const std::string& v) {
    sqlite3_bind_blob(s_, ++i_, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT);
    return *this;
  }
  Stmt& bind_null() { sqlite3_bind_null(s_, ++i_); return *this; }
  Stmt& bind_opt_ns(std::int64_t v) { return v ? bind(v) : bind_null(); }

  // SQLITE_ROW, SQLITE_DONE or an error code.
  int step() { return sqlite3_step(s_); }

  std::int64_t i64(int c) const { return sqlite3_column_int64(s_, c); }
  std::uint64_t u64(int c) const { return static_cast<std::uint64_t>(i64(c)); }
  std::uint32_t u32(int c) const { return static_cast<std::uint32_t>(i64(c)); }
  std::int32_t i32(int c) const { return static_cast<std::int32_t>(i64(c)); }
  double real(int c) const {
    if (sqlite3_column_type(s_, c) == SQLITE_NULL) return std::numeric_limits<double>::quiet_NaN();
    return sqlite3_column_double(s_, c);
  }
  std::string text(int c) const {
    const auto* p = sqlite3_column_text(s_, c);
    return p ? std::string(reinterpret_cast<const char*>(p), static_cast<std::size_t>(sqlite3_column_bytes(s_, c)))
             : std::string();
  }
  std::string blob(int c) const {
    const void* p = sqlite3_column_blob(s_, c);
    return p ? std::string(static_cast<const char*>(p), static_cast<std::size_t>(sqlite3_column_bytes(s_, c)))
             : std::string();
  }
  // A damaged blob (wrong size) reads as NaNs, never as garbage numbers.
  Axes axes(int c) const {
    Axes a{};
    const void* p = sqlite3_column_blob(s_, c);
    if (p && sqlite3_column_bytes(s_, c) == static_cast<int>(sizeof(a))) {
      std::memcpy(a.data(), p, sizeof(a));
    } else {
      a.fill(std::numeric_limits<double>::quiet_NaN());
    }
    return a;
  }

 private:
  sqlite3* db_ = nullptr;
  sqlite3_stmt* s_ = nullptr;
  std::string error_;
  int i_ = 0;
};

Status exec(sqlite3* db, const char* sql) {
  char* err = nullptr;
  if (sqlite3_exec(db, sql, nullptr, nullptr, &err) != SQLITE_OK) {
    std::string m = err ? err : sqlite_message(db);
    sqlite3_free(err);
    return error(m);
  }
  return {};
}

// Reads the header without SQLite: refuse anything that is not a database
// before the library gets a chance to touch it.
Status check_header(const std::string& path) {
  std::error_code ec;
  const auto size = std::filesystem::file_size(path, ec);
  if (ec) return error(ec, path + ": cannot read: " + ec.message());
  if (size == 0) return {};  // empty file: SQLite treats it as an empty database
  if (size < 100) return error(path + ": not a SQLite database (file of " + std::to_string(size) + " bytes); left untouched");
  std::ifstream in(path, std::ios::binary);
  char header[16] = {};
  if (!in.read(header, sizeof header)) return error(path + ": cannot read header; left untouched");
  if (std::memcmp(header, "SQLite format 3\0", 16) != 0) {
    return error(path + ": not a SQLite database (bad header); left untouched");
  }
  return {};
}

Result<std::int64_t> pragma_int(sqlite3* db, const char* pragma) {
  Stmt s(db, pragma);
  if (!s) return error(s.error());
  const int rc = s.step();
  if (rc == SQLITE_ROW) return s.i64(0);
  return error(sqlite_message(db));
}

struct Inspection {
  std::int64_t application_id = 0;
  int user_version = 0;
  int user_tables = 0;
};

// Read-only checks. Nothing here writes to the file.
Result<Inspection> inspect(sqlite3* db, const std::string& path, IntegrityCheck check) {
  Inspection r;
  auto app = pragma_int(db, "PRAGMA application_id");
  if (!app) return error(path + ": not a readable SQLite database (" + app.error().message + "); left untouched");
  r.application_id = *app;
  auto ver = pragma_int(db, "PRAGMA user_version");
  if (!ver) return error(path + ": " + ver.error().message);
  r.user_version = static_cast<int>(*ver);
  auto tables = pragma_int(db, "SELECT count(*) FROM sqlite_schema WHERE type = 'table' AND name NOT LIKE 'sqlite_%'");
  if (!tables) return error(path + ": cannot read the schema (" + tables.error().message + "); left untouched");
  r.user_tables = static_cast<int>(*tables);
  if (r.application_id != kSqliteApplicationId && (r.application_id != 0 || r.user_tables != 0)) {
    char buf[16];
    std::snprintf(buf, sizeof buf, "0x%08llx", static_cast<unsigned long long>(r.application_id));
    return error(path + ": not a RehabLink database (application_id " + buf + ", " + std::to_string(r.user_tables) +
                 " tables); left untouched");
  }
  if (r.user_version > kSqliteSchemaVersion) {
    return error(path + ": schema version " + std::to_string(r.user_version) + " is newer than this build supports (" +
                 std::to_string(kSqliteSchemaVersion) + "); left untouched");
  }
  if (check != IntegrityCheck::kNone) {
    Stmt s(db, check == IntegrityCheck::kFull ? "PRAGMA integrity_check(20)" : "PRAGMA quick_check(20)");
    if (!s) return error(path + ": integrity check failed to run (" + s.error() + "); left untouched");
    std::string problems;
    int rc;
    while ((rc = s.step()) == SQLITE_ROW) {
      const std::string line = s.text(0);
      if (line != "ok") problems += (problems.empty() ? "" : "; ") + line;
    }
    if (rc != SQLITE_DONE) {
      return error(path + ": database is corrupt (" + sqlite_message(db) + "); left untouched");
    }
    if (!problems.empty()) {
      if (problems.size() > 200) problems = problems.substr(0, 200) + "...";
      return error(path + ": database is corrupt (" + problems + "); left untouched");
    }
  }
  return r;
}

void close_db(sqlite3* db) { sqlite3_close_v2(db); }

}  // namespace

struct SqliteStore::Impl {
  sqlite3* db = nullptr;
  SampleFormat format = SampleFormat::kBlocks;
  std::map<SessionKey, std::int64_t> refs;  // session key -> sessions.id
  std::map<std::string, DeviceModel, std::less<>> models;  // device id -> model, for the block policy
  // Per session ref: the small blocks this connection wrote since the
  // session's last merge; merged into one at block_samples or at the
  // session's end (sample_block.hpp, merge_blocks).
  struct Run {
    std::vector<std::int64_t> ids;
    std::size_t samples = 0;
    std::string device;
  };
  std::map<std::int64_t, Run> runs;
  std::size_t block_samples = 2000;
  std::vector<StateSample> merge_scratch;
  Stmt select_block, delete_block;
  Stmt upsert_device_info, upsert_progress, ensure_device, upsert_session, session_ref, upsert_block, insert_sample,
      insert_sample_block, device_model, insert_event, insert_fault, insert_command, insert_prescription, insert_gap,
      upsert_summary, upsert_run;
  bool prepared = false;
  std::string prepare_error;

  ~Impl() { close_db(db); }

  Status prepare() {
    if (prepared) return {};
    auto p = [&](Stmt& s, const char* sql) {
      s = Stmt(db, sql);
      if (!s && prepare_error.empty()) prepare_error = s.error();
    };
    p(upsert_device_info,
      "INSERT INTO devices (device_id, model, serial, software_version, hardware_backend, control_rate_hz, "
      "state_rate_hz, calibration_version, started_utc_ns, detail_json) VALUES (?,?,?,?,?,?,?,?,?,?) "
      "ON CONFLICT(device_id) DO UPDATE SET model=excluded.model, serial=excluded.serial, "
      "software_version=excluded.software_version, hardware_backend=excluded.hardware_backend, "
      "control_rate_hz=excluded.control_rate_hz, state_rate_hz=excluded.state_rate_hz, "
      "calibration_version=excluded.calibration_version, started_utc_ns=excluded.started_utc_ns, "
      "detail_json=excluded.detail_json");
    p(upsert_progress,
      "INSERT INTO devices (device_id, last_sequence, last_seen_utc_ns) VALUES (?,?,?) "
      "ON CONFLICT(device_id) DO UPDATE SET last_sequence=excluded.last_sequence, "
      "last_seen_utc_ns=excluded.last_seen_utc_ns");
    p(ensure_device, "INSERT OR IGNORE INTO devices (device_id) VALUES (?)");
    p(upsert_session,
      "INSERT INTO sessions (device_id, session_id, patient_id, prescription_id, prescription_version, "
      "started_utc_ns, ended_utc_ns, end_reason, blocks_completed, samples_recorded, samples_lost, gaps, "
      "first_sequence, last_sequence) VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?) "
      // Monotonic merge: a snapshot can add to what is stored, never erase it
      // (ids only replace empty ones, counters only grow, an end is never undone).
      "ON CONFLICT(device_id, session_id) DO UPDATE SET "
      "patient_id=CASE WHEN excluded.patient_id <> '' THEN excluded.patient_id ELSE patient_id END, "
      "prescription_id=CASE WHEN excluded.prescription_id <> '' THEN excluded.prescription_id "
      "ELSE prescription_id END, "
      "prescription_version=MAX(prescription_version, excluded.prescription_version), "
      "started_utc_ns=MIN(started_utc_ns, excluded.started_utc_ns), "
      "ended_utc_ns=COALESCE(excluded.ended_utc_ns, ended_utc_ns), "
      "end_reason=CASE WHEN excluded.end_reason <> 0 THEN excluded.end_reason ELSE end_reason END, "
      "blocks_completed=MAX(blocks_completed, excluded.blocks_completed), "
      "samples_recorded=MAX(samples_recorded, excluded.samples_recorded), "
      "samples_lost=MAX(samples_lost, excluded.samples_lost), gaps=MAX(gaps, excluded.gaps), "
      "first_sequence=CASE WHEN first_sequence = 0 THEN excluded.first_sequence ELSE first_sequence END, "
      "last_sequence=excluded.last_sequence");
    p(session_ref, "SELECT id FROM sessions WHERE device_id = ? AND session_id = ?");
    p(upsert_block,
      "INSERT INTO blocks (session_ref, block_index, mode, started_utc_ns, ended_utc_ns, repetitions) "
      "VALUES (?,?,?,?,?,?) ON CONFLICT(session_ref, block_index) DO UPDATE SET mode=excluded.mode, "
      "started_utc_ns=excluded.started_utc_ns, ended_utc_ns=COALESCE(excluded.ended_utc_ns, ended_utc_ns), "
      "repetitions=MAX(repetitions, excluded.repetitions)");
    p(insert_sample,
      "INSERT INTO state_samples (session_ref, seq, cycle, t_utc_ns, t_mono_ns, block_index, repetition, mode, "
      "safety, fault, joint_position, joint_velocity, joint_effort, joint_reference, task_position, "
      "task_velocity, task_reference, force, torque, condition_number, loop_overruns) "
      "VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)");
    if (format == SampleFormat::kBlocks) {
      p(insert_sample_block,
        "INSERT INTO sample_blocks (session_ref, t_first_utc_ns, t_last_utc_ns, first_seq, last_seq, samples, data) "
        "VALUES (?,?,?,?,?,?,?)");
      p(select_block, "SELECT data FROM sample_blocks WHERE id = ?");
      p(delete_block, "DELETE FROM sample_blocks WHERE id = ?");
    }
    p(device_model, "SELECT model FROM devices WHERE device_id = ?");
    p(insert_event,
      "INSERT OR IGNORE INTO events (device_id, session_ref, event_sequence, t_utc_ns, kind, patient_id, "
      "prescription_id, prescription_version, block_index, repetition, mode, state_sequence, detail) "
      "VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?)");
    p(insert_fault,
      "INSERT OR IGNORE INTO faults (device_id, session_ref, fault_sequence, t_utc_ns, code, severity, active, "
      "axis, measured_si, limit_si, message) VALUES (?,?,?,?,?,?,?,?,?,?,?)");
    p(insert_command,
      "INSERT OR IGNORE INTO commands (device_id, session_id, command_sequence, t_utc_ns, kind, issuer, "
      "block_json, calibration_version) VALUES (?,?,?,?,?,?,?,?)");
    p(insert_prescription,
      "INSERT OR IGNORE INTO prescriptions (device_id, prescription_id, version, patient_id, therapist_id, "
      "issued_utc_ns, active, body_json, first_seen_utc_ns) VALUES (?,?,?,?,?,?,?,?,?)");
    p(insert_gap,
      "INSERT INTO gaps (device_id, session_ref, first_missing, count, before_utc_ns, after_utc_ns) "
      "VALUES (?,?,?,?,?,?)");
    p(upsert_summary,
      "INSERT OR REPLACE INTO summaries (session_ref, block_index, computed_utc_ns, mode, samples, "
      "movement_time_s, md_0, md_1, md_2, rmsd_0, rmsd_1, rmsd_2, min_0, min_1, min_2, max_0, max_1, max_2, "
      "rom_0, rom_1, rom_2, path_length_si, mean_speed_si, peak_speed_si, sparc, ldlj, velocity_peaks, "
      "force_mean_n, force_peak_n, force_rms_n, torque_mean_nm, torque_peak_nm, repetitions) "
      "VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)");
    p(upsert_run,
      "INSERT INTO recorder_runs (run_id, started_utc_ns, updated_utc_ns, stopped_utc_ns, host, pid, "
      "samples_received, samples_stored, samples_dropped, records_dropped, samples_idle, duplicates) "
      "VALUES (?,?,?,?,?,?,?,?,?,?,?,?) ON CONFLICT(run_id) DO UPDATE SET updated_utc_ns=excluded.updated_utc_ns, "
      "stopped_utc_ns=excluded.stopped_utc_ns, samples_received=excluded.samples_received, "
      "samples_stored=excluded.samples_stored, samples_dropped=excluded.samples_dropped, "
      "records_dropped=excluded.records_dropped, samples_idle=excluded.samples_idle, "
      "duplicates=excluded.duplicates");
    if (!prepare_error.empty()) return error("prepare: " + prepare_error);
    prepared = true;
    return {};
  }

  // sessions.id of a key, or 0 when the session is not stored.
  Result<std::int64_t> ref_of(const SessionKey& k) {
    if (auto it = refs.find(k); it != refs.end()) return it->second;
    session_ref.reset().bind(k.device_id).bind(k.session_id);
    const int rc = session_ref.step();
    if (rc == SQLITE_ROW) {
      const auto id = session_ref.i64(0);
      session_ref.reset();
      refs.emplace(k, id);
      return id;
    }
    session_ref.reset();
    if (rc != SQLITE_DONE) return error(sqlite_message(db));
    return std::int64_t{0};
  }

  // The device's model (its stored DeviceInfo), which picks the block policy.
  Result<DeviceModel> model_of(std::string_view device_id) {
    if (auto it = models.find(device_id); it != models.end()) return it->second;
    device_model.reset().bind(device_id);
    const int rc = device_model.step();
    DeviceModel m = DeviceModel::kUnknown;
    if (rc == SQLITE_ROW) m = static_cast<DeviceModel>(device_model.i32(0));
    device_model.reset();
    if (rc != SQLITE_ROW && rc != SQLITE_DONE) return error("device model: " + sqlite_message(db));
    models.emplace(std::string(device_id), m);
    return m;
  }

  Status write_blocks(const std::vector<StateSample>& samples);
  Status insert_block(std::int64_t ref, const BlockBounds& b, std::size_t n, const std::string& data);
  Status merge_run(std::int64_t ref);
  // Merges the runs of sessions this batch ended.
  Status merge_ended(const WriteBatch& b);

  Status step_done(Stmt& s, const char* what) {
    const int rc = s.step();
    s.reset();
    if (rc != SQLITE_DONE) return error(std::string(what) + ": " + sqlite_message(db));
    return {};
  }

  Status write(const WriteBatch& b);
};

Status SqliteStore::Impl::write(const WriteBatch& b) {
  if (auto st = prepare(); !st) return st;
  for (const auto& d : b.device_infos) {
    upsert_device_info.reset()
        .bind(d.device_id)
        .bind(static_cast<std::int32_t>(d.model))
        .bind(d.serial)
        .bind(d.software_version)
        .bind(d.hardware_backend)
        .bind(d.control_rate_hz)
        .bind(d.state_rate_hz)
        .bind(d.calibration_version)
        .bind(d.started_utc_ns)
        .bind(d.detail_json);
    if (auto st = step_done(upsert_device_info, "device info"); !st) return st;
    models[d.device_id] = d.model;
  }
  for (const auto& p : b.device_progress) {
    upsert_progress.reset().bind(p.device_id).bind_u64(p.last_sequence).bind(p.last_seen_utc_ns);
    if (auto st = step_done(upsert_progress, "device progress"); !st) return st;
  }
  for (const auto& s : b.sessions) {
    ensure_device.reset().bind(s.key.device_id);
    if (auto st = step_done(ensure_device, "device"); !st) return st;
    upsert_session.reset()
        .bind(s.key.device_id)
        .bind(s.key.session_id)
        .bind(s.patient_id)
        .bind(s.prescription_id)
        .bind(s.prescription_version)
        .bind(s.started_utc_ns)
        .bind_opt_ns(s.ended_utc_ns)
        .bind(static_cast<std::int32_t>(s.end_reason))
        .bind(s.blocks_completed)
        .bind_u64(s.samples_recorded)
        .bind_u64(s.samples_lost)
        .bind(s.gaps)
        .bind_u64(s.first_sequence)
        .bind_u64(s.last_sequence);
    if (auto st = step_done(upsert_session, "session"); !st) return st;
  }
  auto need_ref = [&](const SessionKey& k) -> Result<std::int64_t> {
    auto r = ref_of(k);
    if (!r) return r;
    if (*r == 0) return error("session " + k.device_id + "/" + k.session_id + " is not in the database");
    return r;
  };
  auto opt_ref = [&](const std::string& device, const std::string& session) -> Result<std::int64_t> {
    if (session.empty()) return std::int64_t{0};
    return ref_of({device, session});
  };
  for (const auto& blk : b.blocks) {
    auto ref = need_ref(blk.key);
    if (!ref) return tl::unexpected(ref.error());
    upsert_block.reset()
        .bind(*ref)
        .bind(blk.block_index)
        .bind(blk.mode)
        .bind(blk.started_utc_ns)
        .bind_opt_ns(blk.ended_utc_ns)
        .bind(blk.repetitions);
    if (auto st = step_done(upsert_block, "block"); !st) return st;
  }
  if (format == SampleFormat::kBlocks) {
    if (auto st = write_blocks(b.samples); !st) return st;
    if (auto st = merge_ended(b); !st) return st;
  } else {
    SessionKey last_key;
    std::int64_t last_ref = 0;
    for (const auto& s : b.samples) {
      if (last_ref == 0 || s.device_id.view() != last_key.device_id || s.session_id.view() != last_key.session_id) {
        last_key = {s.device_id.str(), s.session_id.str()};
        auto ref = need_ref(last_key);
        if (!ref) return tl::unexpected(ref.error());
        last_ref = *ref;
      }
      insert_sample.reset()
          .bind(last_ref)
          .bind_u64(s.sequence)
          .bind_u64(s.cycle)
          .bind(s.t_utc_ns)
          .bind(s.t_mono_ns)
          .bind(s.block_index)
          .bind(s.repetition)
          .bind(s.mode)
          .bind(s.safety)
          .bind(s.active_fault)
          .bind(s.joint_position_si)
          .bind(s.joint_velocity_si)
          .bind(s.joint_effort_si)
          .bind(s.joint_reference_si)
          .bind(s.task_position_si)
          .bind(s.task_velocity_si)
          .bind(s.task_reference_si)
          .bind(s.force_N)
          .bind(s.torque_Nm)
          .bind(s.condition_number)
          .bind_u64(s.loop_overruns);
      if (auto st = step_done(insert_sample, "state sample"); !st) return st;
    }
  }
  for (const auto& e : b.events) {
    auto ref = opt_ref(e.device_id, e.session_id);
    if (!ref) return tl::unexpected(ref.error());
    insert_event.reset().bind(e.device_id);
    if (*ref) insert_event.bind(*ref); else insert_event.bind_null();
    insert_event.bind_u64(e.event_sequence)
        .bind(e.t_utc_ns)
        .bind(static_cast<std::int32_t>(e.kind))
        .bind(e.patient_id)
        .bind(e.prescription_id)
        .bind(e.prescription_version)
        .bind(e.block_index)
        .bind(e.repetition)
        .bind(e.mode)
        .bind_u64(e.state_sequence)
        .bind(e.detail);
    if (auto st = step_done(insert_event, "event"); !st) return st;
  }
  for (const auto& f : b.faults) {
    auto ref = opt_ref(f.device_id, f.session_id);
    if (!ref) return tl::unexpected(ref.error());
    insert_fault.reset().bind(f.device_id);
    if (*ref) insert_fault.bind(*ref); else insert_fault.bind_null();
    insert_fault.bind_u64(f.fault_sequence)
        .bind(f.t_utc_ns)
        .bind(f.code)
        .bind(f.severity)
        .bind(f.active)
        .bind(f.axis)
        .bind(f.measured_si)
        .bind(f.limit_si)
        .bind(f.message);
    if (auto st = step_done(insert_fault, "fault"); !st) return st;
  }
  for (const auto& c : b.commands) {
    insert_command.reset()
        .bind(c.device_id)
        .bind(c.session_id)
        .bind_u64(c.command_sequence)
        .bind(c.t_utc_ns)
        .bind(c.kind)
        .bind(c.issuer)
        .bind(c.block_json)
        .bind(c.calibration_version);
    if (auto st = step_done(insert_command, "command"); !st) return st;
  }
  for (const auto& p : b.prescriptions) {
    insert_prescription.reset()
        .bind(p.device_id)
        .bind(p.prescription_id)
        .bind(p.version)
        .bind(p.patient_id)
        .bind(p.therapist_id)
        .bind(p.issued_utc_ns)
        .bind(p.active)
        .bind(p.body_json)
        .bind(p.seen_utc_ns);
    if (auto st = step_done(insert_prescription, "prescription"); !st) return st;
  }
  for (const auto& g : b.gaps) {
    auto ref = opt_ref(g.device_id, g.session_id);
    if (!ref) return tl::unexpected(ref.error());
    insert_gap.reset().bind(g.device_id);
    if (*ref) insert_gap.bind(*ref); else insert_gap.bind_null();
    insert_gap.bind_u64(g.first_missing).bind_u64(g.count).bind(g.before_utc_ns).bind(g.after_utc_ns);
    if (auto st = step_done(insert_gap, "gap"); !st) return st;
  }
  for (const auto& s : b.summaries) {
    auto ref = need_ref(s.key);
    if (!ref) return tl::unexpected(ref.error());
    const auto& m = s.metrics;
    auto& q = upsert_summary.reset();
    q.bind(*ref).bind(m.block_index).bind(s.computed_utc_ns).bind(m.mode).bind_u64(m.samples).bind(m.movement_time_s);
    for (double v : m.tracking_md_si) q.bind(v);
    for (double v : m.tracking_rmsd_si) q.bind(v);
    for (double v : m.min_si) q.bind(v);
    for (double v : m.max_si) q.bind(v);
    for (double v : m.rom_si) q.bind(v);
    q.bind(m.path_length_si)
        .bind(m.mean_speed_si)
        .bind(m.peak_speed_si)
        .bind(m.sparc)
        .bind(m.log_dimensionless_jerk)
        .bind(m.velocity_peaks)
        .bind(m.force_mean_N)
        .bind(m.force_peak_N)
        .bind(m.force_rms_N)
        .bind(m.torque_mean_Nm)
        .bind(m.torque_peak_Nm)
        .bind(m.repetitions_completed);
    if (auto st = step_done(q, "summary"); !st) return st;
  }
  if (b.run) {
    const auto& r = *b.run;
    upsert_run.reset()
        .bind(r.run_id)
        .bind(r.started_utc_ns)
        .bind(r.updated_utc_ns)
        .bind_opt_ns(r.stopped_utc_ns)
        .bind(r.host)
        .bind(r.pid)
        .bind_u64(r.samples_received)
        .bind_u64(r.samples_stored)
        .bind_u64(r.samples_dropped)
        .bind_u64(r.records_dropped)
        .bind_u64(r.samples_idle)
        .bind_u64(r.duplicates);
    if (auto st = step_done(upsert_run, "recorder run"); !st) return st;
  }
  return {};
}

// One block per session of the batch, in the order the samples came.
Status SqliteStore::Impl::write_blocks(const std::vector<StateSample>& samples) {
  if (samples.empty()) return {};
  struct Group {
    std::string_view device, session;
    std::vector<StateSample> samples;
  };
  std::vector<Group> groups;
  std::size_t last = 0;
  for (const auto& s : samples) {
    const auto dv = s.device_id.view(), sv = s.session_id.view();
    if (groups.empty() || groups[last].device != dv || groups[last].session != sv) {
      last = groups.size();
      for (std::size_t g = 0; g < groups.size(); ++g) {
        if (groups[g].device == dv && groups[g].session == sv) {
          last = g;
          break;
        }
      }
      if (last == groups.size()) groups.push_back({dv, sv, {}});
    }
    groups[last].samples.push_back(s);
  }
  int merges = 0;
  for (const auto& g : groups) {
    const SessionKey key{std::string(g.device), std::string(g.session)};
    auto ref = ref_of(key);
    if (!ref) return tl::unexpected(ref.error());
    if (*ref == 0) return error("session " + key.device_id + "/" + key.session_id + " is not in the database");
    auto model = model_of(g.device);
    if (!model) return tl::unexpected(model.error());
    auto data = encode_block(g.samples, sensor_policy(*model));
    if (!data) return tl::unexpected(data.error());
    if (auto st = insert_block(*ref, bounds_of(g.samples), g.samples.size(), *data); !st) return st;
    auto& run = runs[*ref];
    run.ids.push_back(sqlite3_last_insert_rowid(db));
    run.samples += g.samples.size();
    if (run.device.empty()) run.device = std::string(g.device);
    // Sessions started together reach the size together: a few merges per
    // commit, so that one commit does not take all of them at once (a run
    // twice the size is merged whatever).
    if (run.samples >= 2 * block_samples || (run.samples >= block_samples && merges < kMergesPerWrite)) {
      ++merges;
      if (auto st = merge_run(*ref); !st) return st;
    }
  }
  return {};
}

Status SqliteStore::Impl::insert_block(std::int64_t ref, const BlockBounds& b, std::size_t n, const std::string& data) {
  insert_sample_block.reset()
      .bind(ref)
      .bind(b.t_first_utc_ns)
      .bind(b.t_last_utc_ns)
      .bind_u64(b.first_sequence)
      .bind_u64(b.last_sequence)
      .bind(static_cast<std::int64_t>(n))
      .bind_blob(data);
  return step_done(insert_sample_block, "sample block");
}

// The run's blocks become one (inside the batch's transaction: all or nothing).
Status SqliteStore::Impl::merge_run(std::int64_t ref) {
  auto it = runs.find(ref);
  if (it == runs.end()) return {};
  Run run = std::move(it->second);
  runs.erase(it);
  if (run.ids.size() < 2) return {};
  std::vector<std::string> blocks;
  blocks.reserve(run.ids.size());
  for (const auto id : run.ids) {
    select_block.reset().bind(id);
    const int rc = select_block.step();
    if (rc != SQLITE_ROW) {
      select_block.reset();
      return error("merging sample blocks: block " + std::to_string(id) + " is gone");
    }
    blocks.push_back(select_block.blob(0));
    select_block.reset();
  }
  auto model = model_of(run.device);
  if (!model) return tl::unexpected(model.error());
  auto merged = merge_blocks(blocks, sensor_policy(*model), merge_scratch);
  if (!merged) return error("merging sample blocks: " + merged.error().message);
  for (const auto id : run.ids) {
    delete_block.reset().bind(id);
    if (auto st = step_done(delete_block, "sample block"); !st) return st;
  }
  return insert_block(ref, bounds_of(merge_scratch), merge_scratch.size(), *merged);
}

Status SqliteStore::Impl::merge_ended(const WriteBatch& b) {
  for (const auto& s : b.sessions) {
    if (s.end_reason == EndReason::kOpen && s.ended_utc_ns == 0) continue;
    auto ref = ref_of(s.key);
    if (!ref) return tl::unexpected(ref.error());
    if (*ref != 0) {
      if (auto st = merge_run(*ref); !st) return st;
    }
  }
  return {};
}

namespace {

// "file:" URI of a path (RFC 3986 escapes of what SQLite's URI parser treats specially).
std::string file_uri(const std::string& path) {
  std::string u = path.starts_with('/') ? "file://" : "file:";
  for (const char c : path) {
    if (c == '%' || c == '?' || c == '#') {
      char buf[4];
      std::snprintf(buf, sizeof buf, "%%%02X", static_cast<unsigned char>(c));
      u += buf;
    } else {
      u += c;
    }
  }
  return u;
}

// How a reader opens the file without writing anything beside it. SQLite
// in WAL mode creates <db>-wal and <db>-shm for any connection that can
// (even mode=ro), and cannot read without them in a read-only directory.
// A running writer keeps both: share them (mode=ro). Without them no writer
// holds the file and it contains every commit: read it as immutable (no
// locks, no -shm); a writer starting meanwhile can make this read fail,
// never damage the file. A non-empty -wal without its -shm holds commits
// that only a writer can recover.
Result<std::string> read_only_uri(const std::string& path) {
  std::error_code ec;
  const std::string wal = path + "-wal";
  const bool has_wal = std::filesystem::exists(wal, ec);
  const bool has_shm = std::filesystem::exists(path + "-shm", ec);
  if (has_wal && has_shm) return file_uri(path) + "?mode=ro";
  if (has_wal && std::filesystem::file_size(wal, ec) > 0 && !ec)
    return error(path + ": " + wal + " holds transactions but " + path +
                 "-shm is missing (a writer stopped uncleanly); open it once with rehab-recorder to recover them, "
                 "then read it again");
  return file_uri(path) + "?immutable=1";
}

}  // namespace

Result<std::unique_ptr<SqliteStore>> SqliteStore::open(const std::string& path, const SqliteOptions& o) {
  std::error_code ec;
  const bool exists = std::filesystem::exists(path, ec);
  if (ec) return error(ec, path + ": " + ec.message());
  if (!exists && (o.read_only || !o.create_if_missing)) return error(path + ": no database at this path");
  std::vector<std::string> restricted;
  // A reader opens a URI that creates nothing (read_only_uri); a writer a plain path.
  std::string target = path;
  int uri_flag = 0;
  if (exists) {
    if (std::filesystem::is_directory(path, ec)) return error(path + ": is a directory, not a database file");
    if (auto st = check_header(path); !st) return tl::unexpected(st.error());
    if (o.read_only) {
      auto uri = read_only_uri(path);
      if (!uri) return tl::unexpected(uri.error());
      target = *uri;
      uri_flag = SQLITE_OPEN_URI;
    }
  }
  if (!o.read_only) {
    // Patient data: 0600 when created, whatever the umask; never readable by every user.
    auto modes = files::prepare_private_database(path);
    if (!modes) return tl::unexpected(modes.error());
    restricted = std::move(*modes);
  }
  if (exists) {
    // Step 2: read-only inspection. Nothing is migrated before it passes.
    sqlite3* ro = nullptr;
    const int rc = sqlite3_open_v2(target.c_str(), &ro, SQLITE_OPEN_READONLY | uri_flag, nullptr);
    if (rc != SQLITE_OK) {
      std::string m = sqlite_message(ro);
      close_db(ro);
      return error(path + ": cannot open (" + m + "); left untouched");
    }
    sqlite3_busy_timeout(ro, o.busy_timeout_ms);
    auto info = inspect(ro, path, o.check);
    close_db(ro);
    if (!info) return tl::unexpected(info.error());
    if (o.read_only && info->user_version == 0) {
      return error(path + ": empty database (no RehabLink schema); nothing to read");
    }
  }

  const int flags = o.read_only ? SQLITE_OPEN_READONLY : (SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE);
  sqlite3* db = nullptr;
  if (sqlite3_open_v2(target.c_str(), &db, flags | uri_flag | SQLITE_OPEN_NOMUTEX, nullptr) != SQLITE_OK) {
    std::string m = sqlite_message(db);
    close_db(db);
    return error(path + ": cannot open (" + m + ")");
  }
  sqlite3_extended_result_codes(db, 1);
  sqlite3_busy_timeout(db, o.busy_timeout_ms);
  auto fail_with = [&](const std::string& what) -> tl::unexpected<Error> {
    std::string m = path + ": " + what;
    close_db(db);
    return error(m);
  };
  if (auto st = exec(db, "PRAGMA foreign_keys = ON"); !st) return fail_with(st.error().message);
  int version = 0;
  if (o.read_only) {
    if (auto st = exec(db, "PRAGMA query_only = ON"); !st) return fail_with(st.error().message);
    auto v = pragma_int(db, "PRAGMA user_version");
    if (!v) return fail_with(v.error().message);
    version = static_cast<int>(*v);
    // Older schemas are read as they are (version 1: samples in rows only);
    // only a writer migrates.
    if (version < 1) return fail_with("no RehabLink schema (version " + std::to_string(version) + "); nothing to read");
  } else {
    // WAL is persistent in the file; NORMAL sync is safe in WAL mode against process crashes.
    {
      Stmt wal(db, "PRAGMA journal_mode = WAL");
      if (!wal || wal.step() != SQLITE_ROW || wal.text(0) != "wal") {
        return fail_with("cannot switch to WAL journal mode (" + sqlite_message(db) + ")");
      }
    }
    if (auto st = exec(db, "PRAGMA synchronous = NORMAL"); !st) return fail_with(st.error().message);
    auto v = pragma_int(db, "PRAGMA user_version");
    if (!v) return fail_with(v.error().message);
    version = static_cast<int>(*v);
    for (int m = version; m < kMigrationCount; ++m) {
      if (auto st = exec(db, "BEGIN IMMEDIATE"); !st) return fail_with("migration: " + st.error().message);
      std::string sql = kMigrations[m];
      sql += "\nINSERT INTO schema_migrations (version, applied_utc_ns) VALUES (" + std::to_string(m + 1) + ", " +
             std::to_string(std::chrono::duration_cast<std::chrono::nanoseconds>(
                                std::chrono::system_clock::now().time_since_epoch())
                                .count()) +
             ");\nPRAGMA application_id = " + std::to_string(kSqliteApplicationId) +
             ";\nPRAGMA user_version = " + std::to_string(m + 1) + ";";
      if (auto st = exec(db, sql.c_str()); !st) {
        exec(db, "ROLLBACK");
        return fail_with("migration to schema version " + std::to_string(m + 1) + " failed: " + st.error().message);
      }
      if (auto st = exec(db, "COMMIT"); !st) {
        exec(db, "ROLLBACK");
        return fail_with("migration commit: " + st.error().message);
      }
      version = m + 1;
    }
  }
  std::unique_ptr<SqliteStore> store(new SqliteStore(path, db, version));
  store->restricted_modes_ = std::move(restricted);
  store->impl_->format = o.sample_format;
  store->impl_->block_samples = std::max<std::size_t>(1, o.block_samples);
  return store;
}

SqliteStore::SqliteStore(std::string path, sqlite3* db, int schema_version)
    : path_(std::move(path)), impl_(std::make_unique<Impl>()), schema_version_(schema_version) {
  impl_->db = db;
}

SqliteStore::~SqliteStore() = default;

Status SqliteStore::write(const WriteBatch& batch) {
  if (batch.empty()) return {};
  sqlite3* db = impl_->db;
  if (auto st = exec(db, "BEGIN IMMEDIATE"); !st) return error(path_ + ": begin: " + st.error().message);
  auto st = impl_->write(batch);
  if (st) {
    if (auto c = exec(db, "COMMIT"); !c) st = error("commit: " + c.error().message);
  }
  if (!st) {
    exec(db, "ROLLBACK");
    impl_->refs.clear();  // ids inserted in the rolled-back transaction are gone
    impl_->models.clear();
    impl_->runs.clear();  // their blocks stay as committed (small ones are never merged then)
    return error(path_ + ": write failed, batch not stored: " + st.error().message);
  }
  return {};
}

namespace {
constexpr const char* kSessionColumns =
    "s.device_id, s.session_id, s.patient_id, s.prescription_id, s.prescription_version, s.started_utc_ns, "
    "s.ended_utc_ns, s.end_reason, s.blocks_completed, s.samples_recorded, s.samples_lost, s.gaps, "
    "s.first_sequence, s.last_sequence, d.model";

SessionInfo read_session(const Stmt& q) {
  SessionInfo i;
  auto& r = i.record;
  r.key = {q.text(0), q.text(1)};
  r.patient_id = q.text(2);
  r.prescription_id = q.text(3);
  r.prescription_version = q.u32(4);
  r.started_utc_ns = q.i64(5);
  r.ended_utc_ns = q.i64(6);
  r.end_reason = static_cast<EndReason>(q.i32(7));
  r.blocks_completed = q.u32(8);
  r.samples_recorded = q.u64(9);
  r.samples_lost = q.u64(10);
  r.gaps = q.u32(11);
  r.first_sequence = q.u64(12);
  r.last_sequence = q.u64(13);
  i.model = static_cast<DeviceModel>(q.i32(14));
  return i;
}
}  // namespace

#define REHAB_QUERY(var, sql)                                      \
  Stmt var(impl_->db, sql);                                        \
  if (!var) return error(path_ + ": query: " + var.error())

#define REHAB_STEP_ERROR(rc) \
  if ((rc) != SQLITE_DONE) return error(path_ + ": read: " + sqlite_message(impl_->db))

Result<std::vector<SessionInfo>> SqliteStore::sessions(const SessionFilter& f) {
  std::string sql = std::string("SELECT ") + kSessionColumns +
                    " FROM sessions s LEFT JOIN devices d ON d.device_id = s.device_id WHERE 1";
  if (f.patient_id) sql += " AND s.patient_id = ?";
  if (f.device_id) sql += " AND s.device_id = ?";
  if (f.from_utc_ns) sql += " AND s.started_utc_ns >= ?";
  if (f.to_utc_ns) sql += " AND s.started_utc_ns < ?";
  sql += " ORDER BY s.started_utc_ns, s.id";
  REHAB_QUERY(q, sql.c_str());
  if (f.patient_id) q.bind(*f.patient_id);
  if (f.device_id) q.bind(*f.device_id);
  if (f.from_utc_ns) q.bind(*f.from_utc_ns);
  if (f.to_utc_ns) q.bind(*f.to_utc_ns);
  std::vector<SessionInfo> out;
  int rc;
  while ((rc = q.step()) == SQLITE_ROW) out.push_back(read_session(q));
  REHAB_STEP_ERROR(rc);
  return out;
}

Result<std::optional<SessionInfo>> SqliteStore::session(const SessionKey& key) {
  REHAB_QUERY(q, (std::string("SELECT ") + kSessionColumns +
                  " FROM sessions s LEFT JOIN devices d ON d.device_id = s.device_id "
                  "WHERE s.device_id = ? AND s.session_id = ?")
                     .c_str());
  q.bind(key.device_id).bind(key.session_id);
  const int rc = q.step();
  if (rc == SQLITE_ROW) return std::optional<SessionInfo>(read_session(q));
  REHAB_STEP_ERROR(rc);
  return std::optional<SessionInfo>();
}

Result<std::vector<SessionInfo>> SqliteStore::sessions_with_id(const std::string& session_id) {
  REHAB_QUERY(q, (std::string("SELECT ") + kSessionColumns +
                  " FROM sessions s LEFT JOIN devices d ON d.device_id = s.device_id WHERE s.session_id = ? "
                  "ORDER BY s.started_utc_ns")
                     .c_str());
  q.bind(session_id);
  std::vector<SessionInfo> out;
  int rc;
  while ((rc = q.step()) == SQLITE_ROW) out.push_back(read_session(q));
  REHAB_STEP_ERROR(rc);
  return out;
}

namespace {
constexpr const char* kRefWhere = " (SELECT id FROM sessions WHERE device_id = ? AND session_id = ?) ";
}

Result<std::vector<BlockRecord>> SqliteStore::blocks(const SessionKey& key) {
  REHAB_QUERY(q, (std::string("SELECT block_index, mode, started_utc_ns, ended_utc_ns, repetitions FROM blocks "
                              "WHERE session_ref = ") +
                  kRefWhere + "ORDER BY block_index")
                     .c_str());
  q.bind(key.device_id).bind(key.session_id);
  std::vector<BlockRecord> out;
  int rc;
  while ((rc = q.step()) == SQLITE_ROW) {
    BlockRecord b;
    b.key = key;
    b.block_index = q.u32(0);
    b.mode = q.i32(1);
    b.started_utc_ns = q.i64(2);
    b.ended_utc_ns = q.i64(3);
    b.repetitions = q.u32(4);
    out.push_back(b);
  }
  REHAB_STEP_ERROR(rc);
  return out;
}

Result<std::vector<SessionEventRecord>> SqliteStore::events(const SessionKey& key) {
  REHAB_QUERY(q, (std::string("SELECT device_id, event_sequence, t_utc_ns, kind, patient_id, prescription_id, "
                              "prescription_version, block_index, repetition, mode, state_sequence, detail "
                              "FROM events WHERE session_ref = ") +
                  kRefWhere + "ORDER BY t_utc_ns, id")
                     .c_str());
  q.bind(key.device_id).bind(key.session_id);
  std::vector<SessionEventRecord> out;
  int rc;
  while ((rc = q.step()) == SQLITE_ROW) {
    SessionEventRecord e;
    e.device_id = q.text(0);
    e.session_id = key.session_id;
    e.event_sequence = q.u64(1);
    e.t_utc_ns = q.i64(2);
    e.kind = static_cast<EventKind>(q.i32(3));
    e.patient_id = q.text(4);
    e.prescription_id = q.text(5);
    e.prescription_version = q.u32(6);
    e.block_index = q.u32(7);
    e.repetition = q.u32(8);
    e.mode = q.i32(9);
    e.state_sequence = q.u64(10);
    e.detail = q.text(11);
    out.push_back(std::move(e));
  }
  REHAB_STEP_ERROR(rc);
  return out;
}

Result<std::vector<FaultRecord>> SqliteStore::faults(const SessionKey& key) {
  REHAB_QUERY(q, (std::string("SELECT device_id, fault_sequence, t_utc_ns, code, severity, active, axis, measured_si, "
                              "limit_si, message FROM faults WHERE session_ref = ") +
                  kRefWhere + "ORDER BY t_utc_ns, id")
                     .c_str());
  q.bind(key.device_id).bind(key.session_id);
  std::vector<FaultRecord> out;
  int rc;
  while ((rc = q.step()) == SQLITE_ROW) {
    FaultRecord f;
    f.device_id = q.text(0);
    f.session_id = key.session_id;
    f.fault_sequence = q.u64(1);
    f.t_utc_ns = q.i64(2);
    f.code = q.i32(3);
    f.severity = q.i32(4);
    f.active = q.i64(5) != 0;
    f.axis = q.u32(6);
    f.measured_si = q.real(7);
    f.limit_si = q.real(8);
    f.message = q.text(9);
    out.push_back(std::move(f));
  }
  REHAB_STEP_ERROR(rc);
  return out;
}

Result<std::vector<GapRecord>> SqliteStore::gaps(const SessionKey& key) {
  REHAB_QUERY(q, (std::string("SELECT device_id, first_missing, count, before_utc_ns, after_utc_ns FROM gaps "
                              "WHERE session_ref = ") +
                  kRefWhere + "ORDER BY after_utc_ns, id")
                     .c_str());
  q.bind(key.device_id).bind(key.session_id);
  std::vector<GapRecord> out;
  int rc;
  while ((rc = q.step()) == SQLITE_ROW) {
    GapRecord g;
    g.device_id = q.text(0);
    g.session_id = key.session_id;
    g.first_missing = q.u64(1);
    g.count = q.u64(2);
    g.before_utc_ns = q.i64(3);
    g.after_utc_ns = q.i64(4);
    out.push_back(g);
  }
  REHAB_STEP_ERROR(rc);
  return out;
}

Result<std::vector<SummaryRecord>> SqliteStore::summaries(const SessionKey& key) {
  REHAB_QUERY(q, (std::string("SELECT block_index, computed_utc_ns, mode, samples, movement_time_s, md_0, md_1, md_2, "
                              "rmsd_0, rmsd_1, rmsd_2, min_0, min_1, min_2, max_0, max_1, max_2, rom_0, rom_1, rom_2, "
                              "path_length_si, mean_speed_si, peak_speed_si, sparc, ldlj, velocity_peaks, "
                              "force_mean_n, force_peak_n, force_rms_n, torque_mean_nm, torque_peak_nm, repetitions "
                              "FROM summaries WHERE session_ref = ") +
                  kRefWhere + "ORDER BY block_index")
                     .c_str());
  q.bind(key.device_id).bind(key.session_id);
  std::vector<SummaryRecord> out;
  int rc;
  while ((rc = q.step()) == SQLITE_ROW) {
    SummaryRecord s;
    s.key = key;
    auto& m = s.metrics;
    int c = 0;
    m.block_index = q.u32(c++);
    s.computed_utc_ns = q.i64(c++);
    m.mode = q.i32(c++);
    m.samples = q.u64(c++);
    m.movement_time_s = q.real(c++);
    for (auto* arr : {&m.tracking_md_si, &m.tracking_rmsd_si, &m.min_si, &m.max_si, &m.rom_si}) {
      for (double& v : *arr) v = q.real(c++);
    }
    m.path_length_si = q.real(c++);
    m.mean_speed_si = q.real(c++);
    m.peak_speed_si = q.real(c++);
    m.sparc = q.real(c++);
    m.log_dimensionless_jerk = q.real(c++);
    m.velocity_peaks = q.u32(c++);
    m.force_mean_N = q.real(c++);
    m.force_peak_N = q.real(c++);
    m.force_rms_N = q.real(c++);
    m.torque_mean_Nm = q.real(c++);
    m.torque_peak_Nm = q.real(c++);
    m.repetitions_completed = q.u32(c++);
    out.push_back(s);
  }
  REHAB_STEP_ERROR(rc);
  return out;
}

Result<std::optional<DeviceInfoRecord>> SqliteStore::device(const std::string& device_id) {
  REHAB_QUERY(q, "SELECT device_id, model, serial, software_version, hardware_backend, control_rate_hz, "
                 "state_rate_hz, calibration_version, started_utc_ns, detail_json FROM devices WHERE device_id = ?");
  q.bind(device_id);
  const int rc = q.step();
  if (rc == SQLITE_ROW) {
    DeviceInfoRecord d;
    d.device_id = q.text(0);
    d.model = static_cast<DeviceModel>(q.i32(1));
    d.serial = q.text(2);
    d.software_version = q.text(3);
    d.hardware_backend = q.text(4);
    d.control_rate_hz = q.real(5);
    d.state_rate_hz = q.real(6);
    d.calibration_version = q.u32(7);
    d.started_utc_ns = q.i64(8);
    d.detail_json = q.text(9);
    return std::optional<DeviceInfoRecord>(std::move(d));
  }
  REHAB_STEP_ERROR(rc);
  return std::optional<DeviceInfoRecord>();
}

Result<std::optional<DeviceProgress>> SqliteStore::progress(const std::string& device_id) {
  REHAB_QUERY(q, "SELECT last_sequence, last_seen_utc_ns FROM devices WHERE device_id = ? AND last_sequence IS NOT NULL");
  q.bind(device_id);
  const int rc = q.step();
  if (rc == SQLITE_ROW) return std::optional<DeviceProgress>(DeviceProgress{device_id, q.u64(0), q.i64(1)});
  REHAB_STEP_ERROR(rc);
  return std::optional<DeviceProgress>();
}

Result<std::vector<RunRecord>> SqliteStore::runs() {
  REHAB_QUERY(q, "SELECT run_id, started_utc_ns, updated_utc_ns, stopped_utc_ns, host, pid, samples_received, "
                 "samples_stored, samples_dropped, records_dropped, samples_idle, duplicates FROM recorder_runs "
                 "ORDER BY run_id");
  std::vector<RunRecord> out;
  int rc;
  while ((rc = q.step()) == SQLITE_ROW) {
    RunRecord r;
    r.run_id = q.i64(0);
    r.started_utc_ns = q.i64(1);
    r.updated_utc_ns = q.i64(2);
    r.stopped_utc_ns = q.i64(3);
    r.host = q.text(4);
    r.pid = q.i64(5);
    r.samples_received = q.u64(6);
    r.samples_stored = q.u64(7);
    r.samples_dropped = q.u64(8);
    r.records_dropped = q.u64(9);
    r.samples_idle = q.u64(10);
    r.duplicates = q.u64(11);
    out.push_back(r);
  }
  REHAB_STEP_ERROR(rc);
  return out;
}

namespace {

// Rows of state_samples (databases recorded before sample blocks).
class SqliteRows final : public detail::RowSource {
 public:
  explicit SqliteRows(Stmt& q) : q_(q) {}
  Result<bool> next(StateSample& s) override {
    const int rc = q_.step();
    if (rc == SQLITE_DONE) return false;
    if (rc != SQLITE_ROW) return error("read: " + q_.error_message());
    s.sequence = q_.u64(0);
    s.cycle = q_.u64(1);
    s.t_utc_ns = q_.i64(2);
    s.t_mono_ns = q_.i64(3);
    s.block_index = q_.u32(4);
    s.repetition = q_.u32(5);
    s.mode = q_.i32(6);
    s.safety = q_.i32(7);
    s.active_fault = q_.i32(8);
    s.joint_position_si = q_.axes(9);
    s.joint_velocity_si = q_.axes(10);
    s.joint_effort_si = q_.axes(11);
    s.joint_reference_si = q_.axes(12);
    s.task_position_si = q_.axes(13);
    s.task_velocity_si = q_.axes(14);
    s.task_reference_si = q_.axes(15);
    s.force_N = q_.axes(16);
    s.torque_Nm = q_.axes(17);
    s.condition_number = q_.real(18);
    s.loop_overruns = q_.u64(19);
    return true;
  }

 private:
  Stmt& q_;
};

class SqliteBlocks final : public detail::BlockSource {
 public:
  explicit SqliteBlocks(Stmt& q) : q_(q) {}
  Result<bool> next(detail::StoredBlock& b) override {
    const int rc = q_.step();
    if (rc == SQLITE_DONE) return false;
    if (rc != SQLITE_ROW) return error("read: " + q_.error_message());
    b.t_first_utc_ns = q_.i64(0);
    b.data = q_.blob(1);
    return true;
  }

 private:
  Stmt& q_;
};

}  // namespace

Status SqliteStore::for_each_sample(const SessionKey& key, const TimeRange& range,
                                    const std::function<bool(const StateSample&)>& visit) {
  REHAB_QUERY(rows, (std::string("SELECT seq, cycle, t_utc_ns, t_mono_ns, block_index, repetition, mode, safety, "
                                 "fault, joint_position, joint_velocity, joint_effort, joint_reference, task_position, "
                                 "task_velocity, task_reference, force, torque, condition_number, loop_overruns "
                                 "FROM state_samples WHERE session_ref = ") +
                     kRefWhere + "AND t_utc_ns BETWEEN ? AND ? ORDER BY t_utc_ns, seq")
                        .c_str());
  rows.bind(key.device_id).bind(key.session_id).bind(range.from_utc_ns).bind(range.to_utc_ns);
  SqliteRows row_source(rows);
  DeviceKey device;
  EntityKey session;
  device.assign(key.device_id);
  session.assign(key.session_id);
  Status st;
  if (schema_version_ >= 2) {
    REHAB_QUERY(blocks, (std::string("SELECT t_first_utc_ns, data FROM sample_blocks WHERE session_ref = ") +
                         kRefWhere + "AND t_last_utc_ns >= ? AND t_first_utc_ns <= ? ORDER BY t_first_utc_ns, id")
                            .c_str());
    blocks.bind(key.device_id).bind(key.session_id).bind(range.from_utc_ns).bind(range.to_utc_ns);
    SqliteBlocks block_source(blocks);
    st = detail::merge_samples(&row_source, &block_source, range, device, session, visit);
  } else {
    st = detail::merge_samples(&row_source, nullptr, range, device, session, visit);
  }
  if (!st) return error(path_ + ": " + st.error().message);
  return {};
}

}  // namespace rehab::recording
