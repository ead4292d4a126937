// PgStore, opening: the schema and its migrations, the prepared statements
// (written and read), and open() itself. Writing is in pg_write.cpp, reading
// in pg_read.cpp.
#include <unistd.h>

#include <algorithm>
#include <utility>

#include "clinic/recording/pg_store_impl.hpp"

namespace rehab::recording {

using pg::kSchema;

namespace {

// Never edit a released migration: add a new one.
constexpr pgsql::Migration kMigrations[] = {
    {1, "devices, sessions, blocks, samples, events, faults, commands, prescriptions, gaps, summaries, runs", R"sql(
CREATE TABLE devices (
  site_id TEXT NOT NULL,
  device_id TEXT NOT NULL,
  model INTEGER NOT NULL DEFAULT 0,
  serial TEXT NOT NULL DEFAULT '',
  software_version TEXT NOT NULL DEFAULT '',
  hardware_backend TEXT NOT NULL DEFAULT '',
  control_rate_hz DOUBLE PRECISION,
  state_rate_hz DOUBLE PRECISION,
  calibration_version BIGINT NOT NULL DEFAULT 0,
  started_utc_ns BIGINT,
  detail_json TEXT NOT NULL DEFAULT '',
  last_sequence BIGINT,
  last_seen_utc_ns BIGINT,
  PRIMARY KEY (site_id, device_id)
);
CREATE TABLE sessions (
  id BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
  site_id TEXT NOT NULL,
  device_id TEXT NOT NULL,
  session_id TEXT NOT NULL,
  patient_id TEXT NOT NULL DEFAULT '',
  prescription_id TEXT NOT NULL DEFAULT '',
  prescription_version BIGINT NOT NULL DEFAULT 0,
  started_utc_ns BIGINT NOT NULL,
  ended_utc_ns BIGINT,
  end_reason INTEGER NOT NULL DEFAULT 0,
  blocks_completed BIGINT NOT NULL DEFAULT 0,
  samples_recorded BIGINT NOT NULL DEFAULT 0,
  samples_lost BIGINT NOT NULL DEFAULT 0,
  gaps BIGINT NOT NULL DEFAULT 0,
  first_sequence BIGINT NOT NULL DEFAULT 0,
  last_sequence BIGINT NOT NULL DEFAULT 0,
  UNIQUE (site_id, device_id, session_id),
  FOREIGN KEY (site_id, device_id) REFERENCES devices (site_id, device_id)
);
CREATE INDEX sessions_by_patient ON sessions (site_id, patient_id, started_utc_ns);
CREATE INDEX sessions_by_device ON sessions (site_id, device_id, started_utc_ns);
CREATE INDEX sessions_by_time ON sessions (site_id, started_utc_ns);
CREATE INDEX sessions_by_session_id ON sessions (site_id, session_id);
CREATE TABLE blocks (
  session_ref BIGINT NOT NULL REFERENCES sessions (id),
  block_index BIGINT NOT NULL,
  mode INTEGER NOT NULL DEFAULT 0,
  started_utc_ns BIGINT NOT NULL,
  ended_utc_ns BIGINT,
  repetitions BIGINT NOT NULL DEFAULT 0,
  PRIMARY KEY (session_ref, block_index)
);
CREATE TABLE state_samples (
  session_ref BIGINT NOT NULL REFERENCES sessions (id),
  seq BIGINT NOT NULL,
  cycle BIGINT NOT NULL,
  t_utc_ns BIGINT NOT NULL,
  t_mono_ns BIGINT NOT NULL,
  block_index BIGINT NOT NULL,
  repetition BIGINT NOT NULL,
  mode INTEGER NOT NULL,
  safety INTEGER NOT NULL,
  fault INTEGER NOT NULL,
  joint_position DOUBLE PRECISION[] NOT NULL,
  joint_velocity DOUBLE PRECISION[] NOT NULL,
  joint_effort DOUBLE PRECISION[] NOT NULL,
  joint_reference DOUBLE PRECISION[] NOT NULL,
  task_position DOUBLE PRECISION[] NOT NULL,
  task_velocity DOUBLE PRECISION[] NOT NULL,
  task_reference DOUBLE PRECISION[] NOT NULL,
  force DOUBLE PRECISION[] NOT NULL,
  torque DOUBLE PRECISION[] NOT NULL,
  condition_number DOUBLE PRECISION,
  loop_overruns BIGINT NOT NULL
);
CREATE INDEX state_samples_by_session_time ON state_samples (session_ref, t_utc_ns);
CREATE TABLE events (
  id BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
  site_id TEXT NOT NULL,
  device_id TEXT NOT NULL,
  session_ref BIGINT REFERENCES sessions (id),
  event_sequence BIGINT NOT NULL,
  t_utc_ns BIGINT NOT NULL,
  kind INTEGER NOT NULL,
  patient_id TEXT NOT NULL DEFAULT '',
  prescription_id TEXT NOT NULL DEFAULT '',
  prescription_version BIGINT NOT NULL DEFAULT 0,
  block_index BIGINT NOT NULL DEFAULT 0,
  repetition BIGINT NOT NULL DEFAULT 0,
  mode INTEGER NOT NULL DEFAULT 0,
  state_sequence BIGINT NOT NULL DEFAULT 0,
  detail TEXT NOT NULL DEFAULT '',
  UNIQUE (site_id, device_id, event_sequence, t_utc_ns, kind)
);
CREATE INDEX events_by_session ON events (session_ref, t_utc_ns);
CREATE INDEX events_by_device ON events (site_id, device_id, t_utc_ns);
CREATE TABLE faults (
  id BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
  site_id TEXT NOT NULL,
  device_id TEXT NOT NULL,
  session_ref BIGINT REFERENCES sessions (id),
  fault_sequence BIGINT NOT NULL,
  t_utc_ns BIGINT NOT NULL,
  code INTEGER NOT NULL,
  severity INTEGER NOT NULL,
  active BOOLEAN NOT NULL,
  axis BIGINT NOT NULL,
  measured_si DOUBLE PRECISION,
  limit_si DOUBLE PRECISION,
  message TEXT NOT NULL DEFAULT '',
  UNIQUE (site_id, device_id, fault_sequence, t_utc_ns)
);
CREATE INDEX faults_by_session ON faults (session_ref, t_utc_ns);
CREATE INDEX faults_by_device ON faults (site_id, device_id, t_utc_ns);
CREATE TABLE commands (
  id BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
  site_id TEXT NOT NULL,
  device_id TEXT NOT NULL,
  session_id TEXT NOT NULL DEFAULT '',
  command_sequence BIGINT NOT NULL,
  t_utc_ns BIGINT NOT NULL,
  kind INTEGER NOT NULL,
  issuer TEXT NOT NULL DEFAULT '',
  block_json TEXT NOT NULL DEFAULT '',
  calibration_version BIGINT NOT NULL DEFAULT 0,
  UNIQUE (site_id, device_id, command_sequence, t_utc_ns)
);
CREATE INDEX commands_by_device ON commands (site_id, device_id, t_utc_ns);
CREATE TABLE prescriptions (
  id BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
  site_id TEXT NOT NULL,
  device_id TEXT NOT NULL,
  prescription_id TEXT NOT NULL,
  version BIGINT NOT NULL,
  patient_id TEXT NOT NULL DEFAULT '',
  therapist_id TEXT NOT NULL DEFAULT '',
  issued_utc_ns BIGINT NOT NULL,
  active BOOLEAN NOT NULL,
  body_json TEXT NOT NULL DEFAULT '',
  first_seen_utc_ns BIGINT NOT NULL,
  UNIQUE (site_id, device_id, prescription_id, version, active)
);
CREATE INDEX prescriptions_by_patient ON prescriptions (site_id, patient_id, issued_utc_ns);
CREATE TABLE gaps (
  id BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
  site_id TEXT NOT NULL,
  device_id TEXT NOT NULL,
  session_ref BIGINT REFERENCES sessions (id),
  first_missing BIGINT NOT NULL,
  count BIGINT NOT NULL,
  before_utc_ns BIGINT NOT NULL,
  after_utc_ns BIGINT NOT NULL
);
CREATE INDEX gaps_by_session ON gaps (session_ref);
CREATE INDEX gaps_by_device ON gaps (site_id, device_id, after_utc_ns);
CREATE TABLE summaries (
  session_ref BIGINT NOT NULL REFERENCES sessions (id),
  block_index BIGINT NOT NULL,
  computed_utc_ns BIGINT NOT NULL,
  mode INTEGER, samples BIGINT, movement_time_s DOUBLE PRECISION,
  md DOUBLE PRECISION[], rmsd DOUBLE PRECISION[], min_si DOUBLE PRECISION[], max_si DOUBLE PRECISION[],
  rom DOUBLE PRECISION[],
  path_length_si DOUBLE PRECISION, mean_speed_si DOUBLE PRECISION, peak_speed_si DOUBLE PRECISION,
  sparc DOUBLE PRECISION, ldlj DOUBLE PRECISION, velocity_peaks BIGINT, force_mean_n DOUBLE PRECISION,
  force_peak_n DOUBLE PRECISION, force_rms_n DOUBLE PRECISION, torque_mean_nm DOUBLE PRECISION,
  torque_peak_nm DOUBLE PRECISION, repetitions BIGINT,
  PRIMARY KEY (session_ref, block_index)
);
CREATE TABLE recorder_runs (
  site_id TEXT NOT NULL,
  run_id BIGINT NOT NULL,
  started_utc_ns BIGINT NOT NULL,
  updated_utc_ns BIGINT NOT NULL,
  stopped_utc_ns BIGINT,
  host TEXT NOT NULL DEFAULT '',
  pid BIGINT NOT NULL DEFAULT 0,
  samples_received BIGINT NOT NULL DEFAULT 0,
  samples_stored BIGINT NOT NULL DEFAULT 0,
  samples_dropped BIGINT NOT NULL DEFAULT 0,
  records_dropped BIGINT NOT NULL DEFAULT 0,
  samples_idle BIGINT NOT NULL DEFAULT 0,
  duplicates BIGINT NOT NULL DEFAULT 0,
  PRIMARY KEY (site_id, run_id)
);
)sql"},
    // Samples in compressed blocks (sample_block.hpp), one row per commit and
    // session; rows of state_samples written before stay and are read too.
    {2, "sample blocks", R"sql(
CREATE TABLE sample_blocks (
  id BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
  session_ref BIGINT NOT NULL REFERENCES sessions (id),
  t_first_utc_ns BIGINT NOT NULL,
  t_last_utc_ns BIGINT NOT NULL,
  first_seq BIGINT NOT NULL,
  last_seq BIGINT NOT NULL,
  samples INTEGER NOT NULL,
  data BYTEA NOT NULL
);
CREATE INDEX sample_blocks_by_session_time ON sample_blocks (session_ref, t_first_utc_ns);
)sql"},
    // Several recorders of one site (PgOptions::group): their leases. A
    // member is live while its heartbeat is within its lease and the
    // session advisory lock lock_key is held (by its connection).
    {3, "recorder members", R"sql(
CREATE TABLE recorder_members (
  site_id TEXT NOT NULL,
  member_id TEXT NOT NULL,
  lock_key BIGINT NOT NULL,
  host TEXT NOT NULL DEFAULT '',
  pid BIGINT NOT NULL DEFAULT 0,
  lease_ms BIGINT NOT NULL,
  joined TIMESTAMPTZ NOT NULL,
  heartbeat TIMESTAMPTZ NOT NULL,
  PRIMARY KEY (site_id, member_id)
);
)sql"},
};
static_assert(std::size(kMigrations) == static_cast<std::size_t>(kPgSchemaVersion));

struct Prepared {
  const char* name;
  const char* sql;
};

// $1 is the site id, except for rows keyed by a session ref (already per site).
constexpr Prepared kStatements[] = {
    {"lock_site", "SELECT pg_advisory_xact_lock(hashtext('rehablink-recording:' || $1))"},
    {"upsert_device_info",
     "INSERT INTO devices (site_id, device_id, model, serial, software_version, hardware_backend, control_rate_hz, "
     "state_rate_hz, calibration_version, started_utc_ns, detail_json) VALUES ($1,$2,$3,$4,$5,$6,$7,$8,$9,$10,$11) "
     "ON CONFLICT (site_id, device_id) DO UPDATE SET model = excluded.model, serial = excluded.serial, "
     "software_version = excluded.software_version, hardware_backend = excluded.hardware_backend, "
     "control_rate_hz = excluded.control_rate_hz, state_rate_hz = excluded.state_rate_hz, "
     "calibration_version = excluded.calibration_version, started_utc_ns = excluded.started_utc_ns, "
     "detail_json = excluded.detail_json"},
    {"upsert_progress",
     "INSERT INTO devices (site_id, device_id, last_sequence, last_seen_utc_ns) VALUES ($1,$2,$3,$4) "
     "ON CONFLICT (site_id, device_id) DO UPDATE SET last_sequence = excluded.last_sequence, "
     "last_seen_utc_ns = excluded.last_seen_utc_ns"},
    {"ensure_device", "INSERT INTO devices (site_id, device_id) VALUES ($1,$2) ON CONFLICT DO NOTHING"},
    // Monotonic merge, as in SqliteStore: a snapshot adds to what is stored, never erases it.
    {"upsert_session",
     "INSERT INTO sessions AS s (site_id, device_id, session_id, patient_id, prescription_id, prescription_version, "
     "started_utc_ns, ended_utc_ns, end_reason, blocks_completed, samples_recorded, samples_lost, gaps, "
     "first_sequence, last_sequence) VALUES ($1,$2,$3,$4,$5,$6,$7,$8,$9,$10,$11,$12,$13,$14,$15) "
     "ON CONFLICT (site_id, device_id, session_id) DO UPDATE SET "
     "patient_id = CASE WHEN excluded.patient_id <> '' THEN excluded.patient_id ELSE s.patient_id END, "
     "prescription_id = CASE WHEN excluded.prescription_id <> '' THEN excluded.prescription_id "
     "ELSE s.prescription_id END, "
     "prescription_version = GREATEST(s.prescription_version, excluded.prescription_version), "
     "started_utc_ns = LEAST(s.started_utc_ns, excluded.started_utc_ns), "
     "ended_utc_ns = COALESCE(excluded.ended_utc_ns, s.ended_utc_ns), "
     "end_reason = CASE WHEN excluded.end_reason <> 0 THEN excluded.end_reason ELSE s.end_reason END, "
     "blocks_completed = GREATEST(s.blocks_completed, excluded.blocks_completed), "
     "samples_recorded = GREATEST(s.samples_recorded, excluded.samples_recorded), "
     "samples_lost = GREATEST(s.samples_lost, excluded.samples_lost), gaps = GREATEST(s.gaps, excluded.gaps), "
     "first_sequence = CASE WHEN s.first_sequence = 0 THEN excluded.first_sequence ELSE s.first_sequence END, "
     "last_sequence = excluded.last_sequence"},
    {"session_ref", "SELECT id FROM sessions WHERE site_id = $1 AND device_id = $2 AND session_id = $3"},
    {"upsert_block",
     "INSERT INTO blocks AS b (session_ref, block_index, mode, started_utc_ns, ended_utc_ns, repetitions) "
     "VALUES ($1,$2,$3,$4,$5,$6) ON CONFLICT (session_ref, block_index) DO UPDATE SET mode = excluded.mode, "
     "started_utc_ns = excluded.started_utc_ns, ended_utc_ns = COALESCE(excluded.ended_utc_ns, b.ended_utc_ns), "
     "repetitions = GREATEST(b.repetitions, excluded.repetitions)"},
    {"insert_event",
     "INSERT INTO events (site_id, device_id, session_ref, event_sequence, t_utc_ns, kind, patient_id, "
     "prescription_id, prescription_version, block_index, repetition, mode, state_sequence, detail) "
     "VALUES ($1,$2,$3,$4,$5,$6,$7,$8,$9,$10,$11,$12,$13,$14) ON CONFLICT DO NOTHING"},
    {"insert_fault",
     "INSERT INTO faults (site_id, device_id, session_ref, fault_sequence, t_utc_ns, code, severity, active, axis, "
     "measured_si, limit_si, message) VALUES ($1,$2,$3,$4,$5,$6,$7,$8,$9,$10,$11,$12) ON CONFLICT DO NOTHING"},
    {"insert_command",
     "INSERT INTO commands (site_id, device_id, session_id, command_sequence, t_utc_ns, kind, issuer, block_json, "
     "calibration_version) VALUES ($1,$2,$3,$4,$5,$6,$7,$8,$9) ON CONFLICT DO NOTHING"},
    {"insert_prescription",
     "INSERT INTO prescriptions (site_id, device_id, prescription_id, version, patient_id, therapist_id, "
     "issued_utc_ns, active, body_json, first_seen_utc_ns) VALUES ($1,$2,$3,$4,$5,$6,$7,$8,$9,$10) "
     "ON CONFLICT DO NOTHING"},
    {"insert_gap",
     "INSERT INTO gaps (site_id, device_id, session_ref, first_missing, count, before_utc_ns, after_utc_ns) "
     "VALUES ($1,$2,$3,$4,$5,$6,$7)"},
    {"upsert_summary",
     "INSERT INTO summaries (session_ref, block_index, computed_utc_ns, mode, samples, movement_time_s, md, rmsd, "
     "min_si, max_si, rom, path_length_si, mean_speed_si, peak_speed_si, sparc, ldlj, velocity_peaks, "
     "force_mean_n, force_peak_n, force_rms_n, torque_mean_nm, torque_peak_nm, repetitions) "
     "VALUES ($1,$2,$3,$4,$5,$6,$7,$8,$9,$10,$11,$12,$13,$14,$15,$16,$17,$18,$19,$20,$21,$22,$23) "
     "ON CONFLICT (session_ref, block_index) DO UPDATE SET "
     "computed_utc_ns = excluded.computed_utc_ns, mode = excluded.mode, samples = excluded.samples, "
     "movement_time_s = excluded.movement_time_s, md = excluded.md, rmsd = excluded.rmsd, "
     "min_si = excluded.min_si, max_si = excluded.max_si, rom = excluded.rom, "
     "path_length_si = excluded.path_length_si, mean_speed_si = excluded.mean_speed_si, "
     "peak_speed_si = excluded.peak_speed_si, sparc = excluded.sparc, ldlj = excluded.ldlj, "
     "velocity_peaks = excluded.velocity_peaks, force_mean_n = excluded.force_mean_n, "
     "force_peak_n = excluded.force_peak_n, force_rms_n = excluded.force_rms_n, "
     "torque_mean_nm = excluded.torque_mean_nm, torque_peak_nm = excluded.torque_peak_nm, "
     "repetitions = excluded.repetitions"},
    {"upsert_run",
     "INSERT INTO recorder_runs (site_id, run_id, started_utc_ns, updated_utc_ns, stopped_utc_ns, host, pid, "
     "samples_received, samples_stored, samples_dropped, records_dropped, samples_idle, duplicates) "
     "VALUES ($1,$2,$3,$4,$5,$6,$7,$8,$9,$10,$11,$12,$13) ON CONFLICT (site_id, run_id) DO UPDATE SET "
     "updated_utc_ns = excluded.updated_utc_ns, stopped_utc_ns = excluded.stopped_utc_ns, "
     "samples_received = excluded.samples_received, samples_stored = excluded.samples_stored, "
     "samples_dropped = excluded.samples_dropped, records_dropped = excluded.records_dropped, "
     "samples_idle = excluded.samples_idle, duplicates = excluded.duplicates"},
    // --- reading
    {"sessions",
     "SELECT s.device_id, s.session_id, s.patient_id, s.prescription_id, s.prescription_version, s.started_utc_ns, "
     "COALESCE(s.ended_utc_ns, 0), s.end_reason, s.blocks_completed, s.samples_recorded, s.samples_lost, s.gaps, "
     "s.first_sequence, s.last_sequence, COALESCE(d.model, 0) FROM sessions s "
     "LEFT JOIN devices d ON d.site_id = s.site_id AND d.device_id = s.device_id WHERE s.site_id = $1 "
     "AND ($2::text IS NULL OR s.patient_id = $2) AND ($3::text IS NULL OR s.device_id = $3) "
     "AND ($4::bigint IS NULL OR s.started_utc_ns >= $4) AND ($5::bigint IS NULL OR s.started_utc_ns < $5) "
     "AND ($6::text IS NULL OR s.session_id = $6) ORDER BY s.started_utc_ns, s.id"},
    {"blocks",
     "SELECT b.block_index, b.mode, b.started_utc_ns, COALESCE(b.ended_utc_ns, 0), b.repetitions FROM blocks b "
     "JOIN sessions s ON s.id = b.session_ref WHERE s.site_id = $1 AND s.device_id = $2 AND s.session_id = $3 "
     "ORDER BY b.block_index"},
    {"events",
     "SELECT e.device_id, e.event_sequence, e.t_utc_ns, e.kind, e.patient_id, e.prescription_id, "
     "e.prescription_version, e.block_index, e.repetition, e.mode, e.state_sequence, e.detail FROM events e "
     "JOIN sessions s ON s.id = e.session_ref WHERE s.site_id = $1 AND s.device_id = $2 AND s.session_id = $3 "
     "ORDER BY e.t_utc_ns, e.id"},
    {"faults",
     "SELECT f.device_id, f.fault_sequence, f.t_utc_ns, f.code, f.severity, f.active, f.axis, f.measured_si, "
     "f.limit_si, f.message FROM faults f JOIN sessions s ON s.id = f.session_ref WHERE s.site_id = $1 "
     "AND s.device_id = $2 AND s.session_id = $3 ORDER BY f.t_utc_ns, f.id"},
    {"gaps",
     "SELECT g.device_id, g.first_missing, g.count, g.before_utc_ns, g.after_utc_ns FROM gaps g "
     "JOIN sessions s ON s.id = g.session_ref WHERE s.site_id = $1 AND s.device_id = $2 AND s.session_id = $3 "
     "ORDER BY g.after_utc_ns, g.id"},
    {"summaries",
     "SELECT m.block_index, m.computed_utc_ns, m.mode, m.samples, m.movement_time_s, m.md, m.rmsd, m.min_si, "
     "m.max_si, m.rom, m.path_length_si, m.mean_speed_si, m.peak_speed_si, m.sparc, m.ldlj, m.velocity_peaks, "
     "m.force_mean_n, m.force_peak_n, m.force_rms_n, m.torque_mean_nm, m.torque_peak_nm, m.repetitions "
     "FROM summaries m JOIN sessions s ON s.id = m.session_ref WHERE s.site_id = $1 AND s.device_id = $2 "
     "AND s.session_id = $3 ORDER BY m.block_index"},
    {"device",
     "SELECT device_id, model, serial, software_version, hardware_backend, control_rate_hz, state_rate_hz, "
     "calibration_version, started_utc_ns, detail_json FROM devices WHERE site_id = $1 AND device_id = $2"},
    {"last_sequence",
     "SELECT last_sequence, last_seen_utc_ns FROM devices WHERE site_id = $1 AND device_id = $2 AND "
     "last_sequence IS NOT NULL"},
    {"runs",
     "SELECT run_id, started_utc_ns, updated_utc_ns, COALESCE(stopped_utc_ns, 0), host, pid, samples_received, "
     "samples_stored, samples_dropped, records_dropped, samples_idle, duplicates FROM recorder_runs "
     "WHERE site_id = $1 ORDER BY run_id"},
    {"insert_sample_block",
     "INSERT INTO sample_blocks (session_ref, t_first_utc_ns, t_last_utc_ns, first_seq, last_seq, samples, data) "
     "VALUES ($1,$2,$3,$4,$5,$6,$7) RETURNING id"},
    {"select_sample_block", "SELECT data FROM sample_blocks WHERE id = $1"},
    {"delete_sample_block", "DELETE FROM sample_blocks WHERE id = $1"},
    {"device_model", "SELECT model FROM devices WHERE site_id = $1 AND device_id = $2"},
    // Keyset pages of (t_first_utc_ns, id) of the blocks that may hold samples of [$3, $4].
    {"sample_blocks",
     "SELECT t_first_utc_ns, id, data FROM sample_blocks WHERE session_ref = $1 AND (t_first_utc_ns, id) > ($2, $5) "
     "AND t_last_utc_ns >= $3 AND t_first_utc_ns <= $4 ORDER BY t_first_utc_ns, id LIMIT $6"},
    // Keyset pages of (t_utc_ns, seq): memory stays bounded for sessions of millions of samples.
    {"samples",
     "SELECT seq, cycle, t_utc_ns, t_mono_ns, block_index, repetition, mode, safety, fault, joint_position, "
     "joint_velocity, joint_effort, joint_reference, task_position, task_velocity, task_reference, force, torque, "
     "condition_number, loop_overruns FROM state_samples WHERE session_ref = $1 "
     "AND (t_utc_ns, seq) > ($2, $3) AND t_utc_ns <= $4 ORDER BY t_utc_ns, seq LIMIT $5"},
};

// The site's recorder lock (PgOptions::exclusive, PgGroupOptions) and who
// holds it: the backends holding the advisory lock, named by the
// application_name each holder set when it took the lock (visible to every
// role; its start and address only to the same role or pg_read_all_stats:
// NULL otherwise, and then not shown).
constexpr const char* kRecorderLockHoldersSql =
    "SELECT l.mode, COALESCE(a.application_name, ''), l.pid, COALESCE(to_char(a.backend_start, "
    "'YYYY-MM-DD HH24:MI:SS TZ'), ''), COALESCE(host(a.client_addr), 'a local socket') FROM pg_locks l "
    "LEFT JOIN pg_stat_activity a ON a.pid = l.pid WHERE l.locktype = 'advisory' AND l.granted AND l.objsubid = 1 "
    "AND l.database = (SELECT oid FROM pg_database WHERE datname = current_database()) "
    "AND l.classid = ((hashtextextended($1, 0) >> 32) & 4294967295)::oid "
    "AND l.objid = (hashtextextended($1, 0) & 4294967295)::oid AND l.pid <> pg_backend_pid() ORDER BY l.pid";

std::string recorder_lock(const std::string& site) { return "rehablink-recorder-site:" + site; }

std::string this_host() {
  char buf[256] = {};
  if (gethostname(buf, sizeof buf - 1) != 0) return "unknown host";
  return buf;
}

// libpqxx 6 reconnects a broken connection on its own at the next
// transaction, silently without the session's state (search path, advisory
// locks): a group member would write devices whose locks it lost. This store
// reconnects itself (Impl::ensure), re-establishing that state first.
void no_silent_reconnect(pqxx::connection& c) {
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wdeprecated-declarations"
  c.inhibit_reactivation(true);
#pragma GCC diagnostic pop
}

// A cut network (packets dropped, no RST) must not leave the recorder
// waiting on a dead TCP connection for the kernel's default (~15 min of
// retransmissions; two hours before keepalives), nor the server holding a
// dead recorder's backend and locks as long: both sides give up after 20 s
// with data unanswered (tcp_user_timeout: keepalives do not run then) or
// 10 + 3 x 5 s idle (keepalives), and a connection attempt after 10 s.
// Parameters the URI sets win; libpq and the server ignore them on a Unix socket.
std::string with_timeouts(std::string conninfo) {
  for (const char* kv : {"keepalives_idle=10", "keepalives_interval=5", "keepalives_count=3",
                         "tcp_user_timeout=20000", "connect_timeout=10"}) {
    const std::string key = std::string(kv).substr(0, std::string(kv).find('=') + 1);
    const auto q = conninfo.find('?');
    if (q != std::string::npos && (conninfo.find("?" + key, q) != std::string::npos ||
                                   conninfo.find("&" + key, q) != std::string::npos))
      continue;
    conninfo += (q == std::string::npos ? "?" : "&");
    conninfo += kv;
  }
  return conninfo;
}

Status session_timeouts(pqxx::connection& c) {
  try {
    pqxx::nontransaction n(c);
    n.exec("SET tcp_keepalives_idle = 10; SET tcp_keepalives_interval = 5; SET tcp_keepalives_count = 3");
    // The server's side of an answer the recorder never acknowledges (its
    // COMMIT's, when the link died under a write): without it the backend,
    // and the site's and devices' locks with it, outlive the cut by up to
    // the server's next retransmission (2 min) or ~15 min. PostgreSQL 12+.
    n.exec("SELECT set_config('tcp_user_timeout', '20000', false) "
           "WHERE current_setting('server_version_num')::int >= 120000");
    return {};
  } catch (const std::exception& e) {
    return error("cannot set the connection's keepalives: " + pgsql::describe(e).message);
  }
}

Status prepare_all(pqxx::connection& c, const std::string& shown) {
  try {
    for (const auto& p : kStatements) c.prepare(p.name, p.sql);
    return {};
  } catch (const std::exception& e) {
    return error("PostgreSQL " + shown + ": cannot prepare statements: " + pgsql::describe(e).message);
  }
}

}  // namespace

PgStore::PgStore() : impl_(std::make_unique<Impl>()) {}
WriterGroup* PgStore::group() noexcept { return impl_->group.get(); }
PgStore::~PgStore() = default;
std::uint64_t PgStore::reconnects() const noexcept { return impl_->reconnects; }
int PgStore::backend_pid() const noexcept {
  return impl_->conn && !impl_->broken && impl_->conn->is_open() ? impl_->conn->backendpid() : 0;
}

std::vector<std::string> PgStore::take_lost_devices() {
  std::vector<std::string> out;
  out.swap(impl_->lost);
  return out;
}

bool PgStore::Impl::lost_connection(const pgsql::Failure& f) {
  if (!f.connection && conn && conn->is_open()) return false;
  if (!broken) {
    broken = true;
    last_failure = f.message;
    // The first attempt after reconnect_min too: a restarting server is not
    // asked again at once by every call.
    backoff = options.reconnect_min;
    next_attempt = std::chrono::steady_clock::now() + backoff;
  }
  return true;
}

Status PgStore::Impl::ensure() {
  if (!broken && conn && conn->is_open()) return {};
  if (!broken) {
    broken = true;
    last_failure = "the connection is closed";
    next_attempt = std::chrono::steady_clock::now();
  }
  const auto now = std::chrono::steady_clock::now();
  const std::string where = "PostgreSQL " + shown + " site " + site + ": connection lost (" + last_failure + ")";
  if (now < next_attempt) {
    const auto ms = std::chrono::duration_cast<std::chrono::milliseconds>(next_attempt - now).count();
    return error(where + "; reconnecting in " + std::to_string(ms) + " ms");
  }
  auto st = connect_again();
  if (!st) {
    conn.reset();  // whatever it took (locks) goes with it: all or nothing
    backoff = backoff.count() == 0 ? options.reconnect_min : std::min(backoff * 2, options.reconnect_max);
    if (backoff < options.reconnect_min) backoff = options.reconnect_min;
    next_attempt = now + backoff;
    return error(where + "; reconnecting failed: " + st.error().message + "; next attempt in " +
                 std::to_string(backoff.count()) + " ms");
  }
  broken = false;
  backoff = std::chrono::milliseconds(0);
  ++reconnects;
  return {};
}

Status PgStore::Impl::connect_again() {
  conn.reset();  // its locks went with its backend (or go once the server notices it is gone)
  auto c = pgsql::connect(target, "rehab-recording", kSchema);
  if (!c) return tl::unexpected(c.error());
  conn = std::move(*c);
  no_silent_reconnect(*conn);
  if (auto st = session_timeouts(*conn); !st) return st;
  if (auto st = prepare_all(*conn, shown); !st) return st;
  refs.clear();
  models.clear();
  blocks.forget();
  try {
    if (options.read_only) {
      pqxx::nontransaction n(*conn);
      n.exec("SET default_transaction_read_only = on");
    }
    if (doubt_xid) {
      // Did the write whose COMMIT went unanswered commit? (NULL: too old to know; never here.)
      pqxx::nontransaction n(*conn);
      const auto r = n.exec_params1("SELECT txid_status($1)", *doubt_xid)[0];
      const std::string status = r.is_null() ? "" : r.as<std::string>();
      if (status == "in progress") return error("a write of the lost connection is still being committed");
      doubt_xid.reset();
      if (status == "committed") {
        dedupe_next = true;
        for (const auto& [d, p] : doubt_progress) {
          committed[d] = p;
          skip_progress[d] = p;
        }
        skip_gaps.insert(skip_gaps.end(), doubt_gaps.begin(), doubt_gaps.end());
      }
      doubt_progress.clear();
      doubt_gaps.clear();
    }
  } catch (const std::exception& e) {
    return error("cannot resolve the last write: " + pgsql::describe(e).message);
  }
  if (options.exclusive) {
    if (auto st = take_recorder_lock(false); !st) return st;
    std::vector<std::string> devices;
    for (const auto& [d, p] : committed) devices.push_back(d);
    auto others = written_by_others(devices);
    if (!others) return tl::unexpected(others.error());
    for (const auto& d : *others) {
      committed.erase(d);
      lost.push_back(d);
    }
  }
  if (group) {
    if (auto st = group->rejoin(); !st) return st;
  }
  return {};
}

Status PgStore::Impl::take_recorder_lock(bool shared, const std::string& member_id) {
  const std::string key = recorder_lock(site);
  try {
    pqxx::nontransaction n(*conn);
    const bool got = n.exec_params1(shared ? "SELECT pg_try_advisory_lock_shared(hashtextextended($1, 0))"
                                           : "SELECT pg_try_advisory_lock(hashtextextended($1, 0))",
                                    key)[0]
                         .as<bool>();
    if (got) {
      // What another recorder's refusal names (pg_stat_activity).
      std::string name = "rehab-recorder";
      if (!member_id.empty()) name += " '" + member_id + "'";
      name += " on " + this_host() + " pid " + std::to_string(getpid());
      n.exec_params("SELECT set_config('application_name', $1, false)", name.substr(0, 63));
      return {};
    }
    std::string holders;
    bool exclusive_holder = false;
    for (const auto& row : n.exec_params(kRecorderLockHoldersSql, key)) {
      if (row[0].as<std::string>() == "ExclusiveLock") exclusive_holder = true;
      if (!holders.empty()) holders += ", ";
      holders += "'" + row[1].as<std::string>() + "' (server process " + row[2].as<std::string>();
      if (const auto since = row[3].as<std::string>(); !since.empty())
        holders += ", connected since " + since + " from " + row[4].as<std::string>();
      holders += ")";
    }
    if (holders.empty()) holders = "a connection that has just closed; try again";
    const std::string where = "PostgreSQL " + shown + " site " + site + ": ";
    if (!shared && exclusive_holder)
      return error(where + "another recorder already records this site: " + holders +
                   "; two recorders of one site would store every device twice (stop that one first, or run every "
                   "recorder of the site with --share-devices)");
    if (!shared)
      return error(where + "recorders sharing its devices (--share-devices) record this site: " + holders +
                   "; a recorder without --share-devices would store their devices a second time (start it with "
                   "--share-devices too)");
    return error(where + "a recorder without --share-devices records this site: " + holders +
                 "; a recorder sharing the devices would store them a second time (stop that one, or restart it "
                 "with --share-devices)");
  } catch (const std::exception& e) {
    return error("PostgreSQL " + shown + " site " + site + ": cannot take the site's recorder lock: " +
                 pgsql::describe(e).message);
  }
}

Result<std::vector<std::string>> PgStore::Impl::written_by_others(const std::vector<std::string>& devices) {
  std::vector<std::string> out;
  try {
    pqxx::read_transaction tx(*conn);
    for (const auto& d : devices) {
      auto it = committed.find(d);
      if (it == committed.end()) continue;
      const auto r = tx.exec_prepared("last_sequence", site, d);
      if (r.empty() || static_cast<std::uint64_t>(pg::i64(r[0][0])) != it->second.last_sequence ||
          pg::i64(r[0][1]) != it->second.last_seen_utc_ns)
        out.push_back(d);
    }
  } catch (const std::exception& e) {
    return error("cannot read the devices' progress: " + pgsql::describe(e).message);
  }
  return out;
}

Result<std::unique_ptr<PgStore>> PgStore::open(const std::string& uri, const PgOptions& options) {
  auto target = pgsql::parse_target(uri);
  if (!target) return tl::unexpected(target.error());
  target->conninfo = with_timeouts(target->conninfo);
  auto conn = pgsql::connect(*target, "rehab-recording", kSchema);
  if (!conn) return tl::unexpected(conn.error());
  std::unique_ptr<PgStore> st(new PgStore());
  st->impl_->conn = std::move(*conn);
  no_silent_reconnect(*st->impl_->conn);
  if (auto k = session_timeouts(*st->impl_->conn); !k)
    return error("PostgreSQL " + target->shown + ": " + k.error().message);
  st->impl_->site = target->site;
  st->impl_->shown = target->shown;
  st->impl_->target = *target;
  st->impl_->options = options;
  st->impl_->format = options.sample_format;
  st->impl_->blocks.set_block_samples(options.block_samples);
  st->site_ = target->site;
  st->shown_ = target->shown;
  if (options.exclusive && (options.read_only || options.group))
    return error("PostgreSQL " + st->shown_ + ": only a writer outside a group can be the site's exclusive recorder");
  if (options.read_only) {
    try {
      {
        pqxx::read_transaction tx(*st->impl_->conn);
        if (tx.exec_params1("SELECT to_regclass($1) IS NULL", std::string(kSchema) + ".schema_version")[0].as<bool>())
          return error("PostgreSQL " + st->shown_ + ": no RehabLink recording schema (" + kSchema + "); nothing to read");
        st->schema_version_ = tx.exec1("SELECT COALESCE(MAX(version), 0) FROM schema_version")[0].as<int>();
        // Older versions are read as they are (1: samples in rows only); only a writer migrates.
        if (st->schema_version_ < 1 || st->schema_version_ > kPgSchemaVersion)
          return error("PostgreSQL " + st->shown_ + " schema " + kSchema + " has version " +
                       std::to_string(st->schema_version_) + ", this build reads 1 to " +
                       std::to_string(kPgSchemaVersion));
      }
      pqxx::nontransaction n(*st->impl_->conn);
      n.exec("SET default_transaction_read_only = on");
    } catch (const std::exception& e) {
      return error("PostgreSQL " + st->shown_ + ": " + pgsql::describe(e).message);
    }
  } else {
    auto v = pgsql::migrate(*st->impl_->conn, kSchema, kMigrations, kPgSchemaVersion, st->shown_);
    if (!v) return tl::unexpected(v.error());
    st->schema_version_ = *v;
  }
  if (auto p = prepare_all(*st->impl_->conn, st->shown_); !p) return tl::unexpected(p.error());
  if (options.exclusive) {
    if (auto l = st->impl_->take_recorder_lock(false); !l) return tl::unexpected(l.error());
  }
  if (options.group) {
    if (options.read_only) return error("PostgreSQL " + st->shown_ + ": a reader cannot join a group of writers");
    auto g = Impl::Group::join(*st->impl_, *options.group, st->shown_);
    if (!g) return tl::unexpected(g.error());
    st->impl_->group = std::move(*g);
  }
  return st;
}

}  // namespace rehab::recording
