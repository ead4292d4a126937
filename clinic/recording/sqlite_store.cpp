// SqliteStore, opening: the schema and its migrations, the checks made
// before anything is written (header, application id, schema version,
// integrity), the read-only URI of a reader, and open() itself. Writing is in
// sqlite_write.cpp, reading in sqlite_read.cpp.
#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <cstdlib>
#include <filesystem>
#include <system_error>
#include <utility>
#include <vector>

#include "clinic/recording/sqlite_store_impl.hpp"
#include "device/core/file_mode.hpp"
#include "device/core/paths.hpp"

namespace rehab::recording {

std::string default_site_database() { return paths::site_database(); }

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

// The 100-byte header is read without SQLite (sqlite::check_header): anything
// that is not a database is refused before the library gets a chance to touch it.
Status check_file(const std::string& path) {
  if (auto st = sqlite::check_header(path); !st) return error(path + ": " + st.error().message + "; left untouched");
  return {};
}

Result<std::int64_t> pragma_int(sqlite3* db, const char* pragma) {
  Stmt s(db, pragma);
  if (!s) return error(s.failure().message);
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
    if (!s) return error(path + ": integrity check failed to run (" + s.failure().message + "); left untouched");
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


}  // namespace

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

// SqliteOptions::exclusive: an flock on <path>-recorder.lock, naming its
// holder inside. Returns the descriptor (kept open while the store lives).
Result<int> lock_recorder_file(const std::string& path) {
  const std::string lock_path = path + "-recorder.lock";
  const int fd = ::open(lock_path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0600);
  if (fd < 0) return error(lock_path + ": cannot open the recorder lock: " + std::strerror(errno));
  if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
    const int err = errno;
    std::string holder;
    char buf[512] = {};
    const ssize_t n = ::pread(fd, buf, sizeof buf - 1, 0);
    if (n > 0) holder.assign(buf, static_cast<std::size_t>(n));
    while (!holder.empty() && (holder.back() == '\n' || holder.back() == ' ')) holder.pop_back();
    ::close(fd);
    if (err != EWOULDBLOCK) return error(lock_path + ": cannot take the recorder lock: " + std::strerror(err));
    return error(path + ": another recorder already records this database (" +
                 (holder.empty() ? std::string("its holder is starting") : holder) + "; lock " + lock_path +
                 "); two recorders of one file would store every device twice: stop that one first");
  }
  char host[256] = {};
  if (gethostname(host, sizeof host - 1) != 0) std::snprintf(host, sizeof host, "unknown host");
  const auto now = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  char when[64] = {};
  std::tm tm{};
  gmtime_r(&now, &tm);
  std::strftime(when, sizeof when, "%Y-%m-%d %H:%M:%S UTC", &tm);
  const std::string me =
      "rehab-recorder on " + std::string(host) + " pid " + std::to_string(getpid()) + " since " + when + "\n";
  if (::ftruncate(fd, 0) != 0 || ::pwrite(fd, me.data(), me.size(), 0) != static_cast<ssize_t>(me.size())) {
    ::close(fd);
    return error(lock_path + ": cannot write the recorder lock: " + std::strerror(errno));
  }
  return fd;
}

}  // namespace

Result<std::unique_ptr<SqliteStore>> SqliteStore::open(const std::string& path, const SqliteOptions& o) {
  std::error_code ec;
  const bool exists = std::filesystem::exists(path, ec);
  if (ec) return error(ec, path + ": " + ec.message());
  if (!exists && (o.read_only || !o.create_if_missing)) return error(path + ": no database at this path");
  if (o.exclusive && o.read_only) return error(path + ": a reader cannot be the file's exclusive recorder");
  // Before anything is opened or migrated: a second recorder leaves the file alone.
  int lock_fd = -1;
  if (o.exclusive) {
    auto fd = lock_recorder_file(path);
    if (!fd) return tl::unexpected(fd.error());
    lock_fd = *fd;
  }
  struct LockGuard {
    int& fd;
    ~LockGuard() {
      if (fd >= 0) ::close(fd);
    }
  } lock_guard{lock_fd};
  std::vector<std::string> restricted;
  // A reader opens a URI that creates nothing (read_only_uri); a writer a plain path.
  std::string target = path;
  int uri_flag = 0;
  if (exists) {
    if (std::filesystem::is_directory(path, ec)) return error(path + ": is a directory, not a database file");
    if (auto st = check_file(path); !st) return tl::unexpected(st.error());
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
      sqlite3_close_v2(ro);
      return error(path + ": cannot open (" + m + "); left untouched");
    }
    sqlite3_busy_timeout(ro, o.busy_timeout_ms);
    auto info = inspect(ro, path, o.check);
    sqlite3_close_v2(ro);
    if (!info) return tl::unexpected(info.error());
    if (o.read_only && info->user_version == 0) {
      return error(path + ": empty database (no RehabLink schema); nothing to read");
    }
  }

  const int flags = o.read_only ? SQLITE_OPEN_READONLY : (SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE);
  sqlite3* db = nullptr;
  if (sqlite3_open_v2(target.c_str(), &db, flags | uri_flag | SQLITE_OPEN_NOMUTEX, nullptr) != SQLITE_OK) {
    std::string m = sqlite_message(db);
    sqlite3_close_v2(db);
    return error(path + ": cannot open (" + m + ")");
  }
  sqlite3_extended_result_codes(db, 1);
  sqlite3_busy_timeout(db, o.busy_timeout_ms);
  auto fail_with = [&](const std::string& what) -> tl::unexpected<Error> {
    std::string m = path + ": " + what;
    sqlite3_close_v2(db);
    return error(m);
  };
  if (auto st = sqlite::exec(db, "PRAGMA foreign_keys = ON"); !st) return fail_with(st.error().message);
  int version = 0;
  if (o.read_only) {
    if (auto st = sqlite::exec(db, "PRAGMA query_only = ON"); !st) return fail_with(st.error().message);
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
    if (auto st = sqlite::exec(db, "PRAGMA synchronous = NORMAL"); !st) return fail_with(st.error().message);
    auto v = pragma_int(db, "PRAGMA user_version");
    if (!v) return fail_with(v.error().message);
    version = static_cast<int>(*v);
    for (int m = version; m < kMigrationCount; ++m) {
      if (auto st = sqlite::exec(db, "BEGIN IMMEDIATE"); !st) return fail_with("migration: " + st.error().message);
      std::string sql = kMigrations[m];
      sql += "\nINSERT INTO schema_migrations (version, applied_utc_ns) VALUES (" + std::to_string(m + 1) + ", " +
             std::to_string(std::chrono::duration_cast<std::chrono::nanoseconds>(
                                std::chrono::system_clock::now().time_since_epoch())
                                .count()) +
             ");\nPRAGMA application_id = " + std::to_string(kSqliteApplicationId) +
             ";\nPRAGMA user_version = " + std::to_string(m + 1) + ";";
      if (auto st = sqlite::exec(db, sql.c_str()); !st) {
        sqlite::exec(db, "ROLLBACK");
        return fail_with("migration to schema version " + std::to_string(m + 1) + " failed: " + st.error().message);
      }
      if (auto st = sqlite::exec(db, "COMMIT"); !st) {
        sqlite::exec(db, "ROLLBACK");
        return fail_with("migration commit: " + st.error().message);
      }
      version = m + 1;
    }
  }
  std::unique_ptr<SqliteStore> store(new SqliteStore(path, db, version));
  store->restricted_modes_ = std::move(restricted);
  store->recorder_lock_fd_ = std::exchange(lock_fd, -1);
  store->impl_->format = o.sample_format;
  store->impl_->blocks.set_block_samples(o.block_samples);
  return store;
}

SqliteStore::SqliteStore(std::string path, sqlite3* db, int schema_version)
    : path_(std::move(path)), impl_(std::make_unique<Impl>()), schema_version_(schema_version) {
  impl_->db = db;
}

SqliteStore::~SqliteStore() {
  impl_.reset();  // the database closes before the lock is dropped
  if (recorder_lock_fd_ >= 0) ::close(recorder_lock_fd_);
}

}  // namespace rehab::recording
