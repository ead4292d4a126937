#include "clinic/recording/pg_store.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <optional>
#include <utility>
#include <vector>

#include "clinic/pgsql/pg.hpp"
#include "clinic/recording/sample_block.hpp"
#include "clinic/recording/sample_stream.hpp"

namespace rehab::recording {

namespace {

using pgsql::num;
using Opt = std::optional<std::string>;

constexpr const char* kSchema = "rehab_recording";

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
};
static_assert(std::size(kMigrations) == static_cast<std::size_t>(kPgSchemaVersion));

// Unsigned counters are stored as BIGINT, bit-cast like SqliteStore does.
std::int64_t s64(std::uint64_t v) { return static_cast<std::int64_t>(v); }
// NaN (an undefined value) is NULL; everything else exact text.
Opt real(double v) { return std::isnan(v) ? Opt() : Opt(num(v)); }
Opt opt_ns(std::int64_t v) { return v ? Opt(std::to_string(v)) : Opt(); }
// {a,b,c}: a double precision[] literal (array elements may be NaN).
std::string arr(const Axes& a) { return "{" + num(a[0]) + "," + num(a[1]) + "," + num(a[2]) + "}"; }

Axes read_arr(const pqxx::field& f) {
  Axes a;
  a.fill(std::numeric_limits<double>::quiet_NaN());
  if (f.is_null()) return a;
  const char* p = f.c_str();
  if (*p == '{') ++p;
  for (double& v : a) {
    char* end = nullptr;
    v = std::strtod(p, &end);
    if (end == p) {
      a.fill(std::numeric_limits<double>::quiet_NaN());  // damaged: NaNs, never garbage
      return a;
    }
    p = end;
    if (*p == ',') ++p;
  }
  return a;
}

double rd(const pqxx::field& f) { return f.is_null() ? std::numeric_limits<double>::quiet_NaN() : pgsql::parse_num(f.c_str()); }
std::int64_t i64(const pqxx::field& f) { return f.is_null() ? 0 : f.as<std::int64_t>(); }
std::uint64_t u64(const pqxx::field& f) { return static_cast<std::uint64_t>(i64(f)); }
std::uint32_t u32(const pqxx::field& f) { return static_cast<std::uint32_t>(i64(f)); }
std::int32_t i32(const pqxx::field& f) { return static_cast<std::int32_t>(i64(f)); }
std::string txt(const pqxx::field& f) { return f.is_null() ? std::string() : f.as<std::string>(); }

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

constexpr std::int64_t kSamplePage = 8192;
constexpr std::int64_t kBlockPage = 256;

SessionInfo read_session(const pqxx::row& q) {
  SessionInfo i;
  auto& r = i.record;
  r.key = {txt(q[0]), txt(q[1])};
  r.patient_id = txt(q[2]);
  r.prescription_id = txt(q[3]);
  r.prescription_version = u32(q[4]);
  r.started_utc_ns = i64(q[5]);
  r.ended_utc_ns = i64(q[6]);
  r.end_reason = static_cast<EndReason>(i32(q[7]));
  r.blocks_completed = u32(q[8]);
  r.samples_recorded = u64(q[9]);
  r.samples_lost = u64(q[10]);
  r.gaps = u32(q[11]);
  r.first_sequence = u64(q[12]);
  r.last_sequence = u64(q[13]);
  i.model = static_cast<DeviceModel>(i32(q[14]));
  return i;
}

}  // namespace

struct PgStore::Impl {
  std::unique_ptr<pqxx::connection> conn;
  std::map<SessionKey, std::int64_t> refs;  // session key -> sessions.id
  std::map<std::string, DeviceModel, std::less<>> models;  // device id -> model, for the block policy
  std::string site;
  SampleFormat format = SampleFormat::kBlocks;
  // Per session ref: the small blocks this connection wrote since the
  // session's last merge, merged at block_samples or at the session's end.
  struct Run {
    std::vector<std::int64_t> ids;
    std::size_t samples = 0;
    std::string device;
  };
  std::map<std::int64_t, Run> runs;
  std::size_t block_samples = 2000;
  std::vector<StateSample> merge_scratch;

  Result<std::int64_t> ref_of(pqxx::transaction_base& tx, const SessionKey& k);
  DeviceModel model_of(pqxx::transaction_base& tx, std::string_view device_id);
  Status write_blocks(const std::vector<StateSample>& samples, pqxx::transaction_base& tx);
  std::int64_t insert_block(pqxx::transaction_base& tx, std::int64_t ref, std::span<const StateSample> samples,
                            const std::string& data);
  Status merge_run(pqxx::transaction_base& tx, std::int64_t ref);
  Status merge_ended(pqxx::transaction_base& tx, const WriteBatch& b);
  Status write_rows(const WriteBatch& b, pqxx::transaction_base& tx);
};

PgStore::PgStore() : impl_(std::make_unique<Impl>()) {}
PgStore::~PgStore() = default;

Result<std::unique_ptr<PgStore>> PgStore::open(const std::string& uri, const PgOptions& options) {
  auto target = pgsql::parse_target(uri);
  if (!target) return tl::unexpected(target.error());
  auto conn = pgsql::connect(*target, "rehab-recording", kSchema);
  if (!conn) return tl::unexpected(conn.error());
  std::unique_ptr<PgStore> st(new PgStore());
  st->impl_->conn = std::move(*conn);
  st->impl_->site = target->site;
  st->impl_->format = options.sample_format;
  st->impl_->block_samples = std::max<std::size_t>(1, options.block_samples);
  st->site_ = target->site;
  st->shown_ = target->shown;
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
  try {
    for (const auto& p : kStatements) st->impl_->conn->prepare(p.name, p.sql);
  } catch (const std::exception& e) {
    return error("PostgreSQL " + st->shown_ + ": cannot prepare statements: " + pgsql::describe(e).message);
  }
  return st;
}

Result<std::int64_t> PgStore::Impl::ref_of(pqxx::transaction_base& tx, const SessionKey& k) {
  if (auto it = refs.find(k); it != refs.end()) return it->second;
  const auto r = tx.exec_prepared("session_ref", site, k.device_id, k.session_id);
  if (r.empty()) return std::int64_t{0};
  const auto id = r[0][0].as<std::int64_t>();
  refs.emplace(k, id);
  return id;
}

DeviceModel PgStore::Impl::model_of(pqxx::transaction_base& tx, std::string_view device_id) {
  if (auto it = models.find(device_id); it != models.end()) return it->second;
  const auto r = tx.exec_prepared("device_model", site, std::string(device_id));
  const auto m = r.empty() ? DeviceModel::kUnknown : static_cast<DeviceModel>(i32(r[0][0]));
  models.emplace(std::string(device_id), m);
  return m;
}

// One block per session of the batch, in the order the samples came.
Status PgStore::Impl::write_blocks(const std::vector<StateSample>& samples, pqxx::transaction_base& tx) {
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
    auto ref = ref_of(tx, key);
    if (!ref) return tl::unexpected(ref.error());
    if (*ref == 0) return error("session " + key.device_id + "/" + key.session_id + " is not in the database");
    auto data = encode_block(g.samples, sensor_policy(model_of(tx, g.device)));
    if (!data) return tl::unexpected(data.error());
    auto& run = runs[*ref];
    run.ids.push_back(insert_block(tx, *ref, g.samples, *data));
    run.samples += g.samples.size();
    if (run.device.empty()) run.device = std::string(g.device);
    // A few merges per commit (SqliteStore::Impl::write_blocks).
    if (run.samples >= 2 * block_samples || (run.samples >= block_samples && merges < kMergesPerWrite)) {
      ++merges;
      if (auto st = merge_run(tx, *ref); !st) return st;
    }
  }
  return {};
}

std::int64_t PgStore::Impl::insert_block(pqxx::transaction_base& tx, std::int64_t ref,
                                         std::span<const StateSample> samples, const std::string& data) {
  const auto b = bounds_of(samples);
  return tx
      .exec_prepared1("insert_sample_block", ref, b.t_first_utc_ns, b.t_last_utc_ns, s64(b.first_sequence),
                      s64(b.last_sequence), static_cast<std::int64_t>(samples.size()),
                      pqxx::binarystring(data.data(), data.size()))[0]
      .as<std::int64_t>();
}

// The run's blocks become one (inside the batch's transaction: all or nothing).
Status PgStore::Impl::merge_run(pqxx::transaction_base& tx, std::int64_t ref) {
  auto it = runs.find(ref);
  if (it == runs.end()) return {};
  Run run = std::move(it->second);
  runs.erase(it);
  if (run.ids.size() < 2) return {};
  std::vector<std::string> blocks;
  blocks.reserve(run.ids.size());
  for (const auto id : run.ids) {
    const auto r = tx.exec_prepared("select_sample_block", id);
    if (r.empty()) return error("merging sample blocks: block " + std::to_string(id) + " is gone");
    const pqxx::binarystring data(r[0][0]);
    blocks.emplace_back(data.get(), data.size());
  }
  auto merged = merge_blocks(blocks, sensor_policy(model_of(tx, run.device)), merge_scratch);
  if (!merged) return error("merging sample blocks: " + merged.error().message);
  for (const auto id : run.ids) tx.exec_prepared("delete_sample_block", id);
  (void)insert_block(tx, ref, merge_scratch, *merged);
  return {};
}

Status PgStore::Impl::merge_ended(pqxx::transaction_base& tx, const WriteBatch& b) {
  for (const auto& s : b.sessions) {
    if (s.end_reason == EndReason::kOpen && s.ended_utc_ns == 0) continue;
    auto ref = ref_of(tx, s.key);
    if (!ref) return tl::unexpected(ref.error());
    if (*ref != 0) {
      if (auto st = merge_run(tx, *ref); !st) return st;
    }
  }
  return {};
}

Status PgStore::Impl::write_rows(const WriteBatch& b, pqxx::transaction_base& tx) {
  for (const auto& d : b.device_infos) {
    tx.exec_prepared("upsert_device_info", site, d.device_id, static_cast<std::int32_t>(d.model), d.serial,
                     d.software_version, d.hardware_backend, real(d.control_rate_hz), real(d.state_rate_hz),
                     static_cast<std::int64_t>(d.calibration_version), d.started_utc_ns, d.detail_json);
    models[d.device_id] = d.model;
  }
  for (const auto& p : b.device_progress) {
    tx.exec_prepared("upsert_progress", site, p.device_id, s64(p.last_sequence), p.last_seen_utc_ns);
  }
  for (const auto& s : b.sessions) {
    tx.exec_prepared("ensure_device", site, s.key.device_id);
    tx.exec_prepared("upsert_session", site, s.key.device_id, s.key.session_id, s.patient_id, s.prescription_id,
                     static_cast<std::int64_t>(s.prescription_version), s.started_utc_ns, opt_ns(s.ended_utc_ns),
                     static_cast<std::int32_t>(s.end_reason), static_cast<std::int64_t>(s.blocks_completed),
                     s64(s.samples_recorded), s64(s.samples_lost), static_cast<std::int64_t>(s.gaps),
                     s64(s.first_sequence), s64(s.last_sequence));
  }
  auto need_ref = [&](const SessionKey& k) -> Result<std::int64_t> {
    auto r = ref_of(tx, k);
    if (!r) return r;
    if (*r == 0) return error("session " + k.device_id + "/" + k.session_id + " is not in the database");
    return r;
  };
  auto opt_ref = [&](const std::string& device, const std::string& session) -> Result<Opt> {
    if (session.empty()) return Opt();
    auto r = ref_of(tx, {device, session});
    if (!r) return tl::unexpected(r.error());
    return *r ? Opt(std::to_string(*r)) : Opt();
  };
  for (const auto& blk : b.blocks) {
    auto ref = need_ref(blk.key);
    if (!ref) return tl::unexpected(ref.error());
    tx.exec_prepared("upsert_block", *ref, static_cast<std::int64_t>(blk.block_index), blk.mode,
                     blk.started_utc_ns, opt_ns(blk.ended_utc_ns), static_cast<std::int64_t>(blk.repetitions));
  }
  if (format == SampleFormat::kBlocks) {
    if (auto st = write_blocks(b.samples, tx); !st) return st;
    if (auto st = merge_ended(tx, b); !st) return st;
  } else if (!b.samples.empty()) {
    // COPY: one round trip for the whole batch, inside the batch's transaction.
    // Session refs are resolved first so that the COPY is not interleaved with queries.
    std::vector<std::int64_t> sample_refs(b.samples.size());
    SessionKey last_key;
    std::int64_t last_ref = 0;
    for (std::size_t i = 0; i < b.samples.size(); ++i) {
      const auto& s = b.samples[i];
      if (last_ref == 0 || s.device_id.view() != last_key.device_id || s.session_id.view() != last_key.session_id) {
        last_key = {s.device_id.str(), s.session_id.str()};
        auto ref = need_ref(last_key);
        if (!ref) return tl::unexpected(ref.error());
        last_ref = *ref;
      }
      sample_refs[i] = last_ref;
    }
    static const std::vector<std::string> cols = {
        "session_ref",    "seq",           "cycle",          "t_utc_ns",         "t_mono_ns",     "block_index",
        "repetition",     "mode",          "safety",         "fault",            "joint_position", "joint_velocity",
        "joint_effort",   "joint_reference", "task_position", "task_velocity",   "task_reference", "force",
        "torque",         "condition_number", "loop_overruns"};
    pqxx::stream_to copy(tx, "state_samples", cols);
    for (std::size_t i = 0; i < b.samples.size(); ++i) {
      const auto& s = b.samples[i];
      copy << std::make_tuple(sample_refs[i], s64(s.sequence), s64(s.cycle), s.t_utc_ns, s.t_mono_ns,
                              static_cast<std::int64_t>(s.block_index), static_cast<std::int64_t>(s.repetition),
                              s.mode, s.safety, s.active_fault, arr(s.joint_position_si), arr(s.joint_velocity_si),
                              arr(s.joint_effort_si), arr(s.joint_reference_si), arr(s.task_position_si),
                              arr(s.task_velocity_si), arr(s.task_reference_si), arr(s.force_N), arr(s.torque_Nm),
                              real(s.condition_number), s64(s.loop_overruns));
    }
    copy.complete();
  }
  for (const auto& e : b.events) {
    auto ref = opt_ref(e.device_id, e.session_id);
    if (!ref) return tl::unexpected(ref.error());
    tx.exec_prepared("insert_event", site, e.device_id, *ref, s64(e.event_sequence), e.t_utc_ns,
                     static_cast<std::int32_t>(e.kind), e.patient_id, e.prescription_id,
                     static_cast<std::int64_t>(e.prescription_version), static_cast<std::int64_t>(e.block_index),
                     static_cast<std::int64_t>(e.repetition), e.mode, s64(e.state_sequence), e.detail);
  }
  for (const auto& f : b.faults) {
    auto ref = opt_ref(f.device_id, f.session_id);
    if (!ref) return tl::unexpected(ref.error());
    tx.exec_prepared("insert_fault", site, f.device_id, *ref, s64(f.fault_sequence), f.t_utc_ns, f.code, f.severity,
                     f.active, static_cast<std::int64_t>(f.axis), real(f.measured_si), real(f.limit_si), f.message);
  }
  for (const auto& c : b.commands) {
    tx.exec_prepared("insert_command", site, c.device_id, c.session_id, s64(c.command_sequence), c.t_utc_ns, c.kind,
                     c.issuer, c.block_json, static_cast<std::int64_t>(c.calibration_version));
  }
  for (const auto& p : b.prescriptions) {
    tx.exec_prepared("insert_prescription", site, p.device_id, p.prescription_id, static_cast<std::int64_t>(p.version),
                     p.patient_id, p.therapist_id, p.issued_utc_ns, p.active, p.body_json, p.seen_utc_ns);
  }
  for (const auto& g : b.gaps) {
    auto ref = opt_ref(g.device_id, g.session_id);
    if (!ref) return tl::unexpected(ref.error());
    tx.exec_prepared("insert_gap", site, g.device_id, *ref, s64(g.first_missing), s64(g.count), g.before_utc_ns,
                     g.after_utc_ns);
  }
  for (const auto& s : b.summaries) {
    auto ref = need_ref(s.key);
    if (!ref) return tl::unexpected(ref.error());
    const auto& m = s.metrics;
    auto marr = [](const Axes& a) { return arr(a); };
    tx.exec_prepared("upsert_summary", *ref, static_cast<std::int64_t>(m.block_index), s.computed_utc_ns,
                     m.mode, s64(m.samples), real(m.movement_time_s), marr(m.tracking_md_si), marr(m.tracking_rmsd_si),
                     marr(m.min_si), marr(m.max_si), marr(m.rom_si), real(m.path_length_si), real(m.mean_speed_si),
                     real(m.peak_speed_si), real(m.sparc), real(m.log_dimensionless_jerk),
                     static_cast<std::int64_t>(m.velocity_peaks), real(m.force_mean_N), real(m.force_peak_N),
                     real(m.force_rms_N), real(m.torque_mean_Nm), real(m.torque_peak_Nm),
                     static_cast<std::int64_t>(m.repetitions_completed));
  }
  if (b.run) {
    const auto& r = *b.run;
    tx.exec_prepared("upsert_run", site, r.run_id, r.started_utc_ns, r.updated_utc_ns, opt_ns(r.stopped_utc_ns),
                     r.host, r.pid, s64(r.samples_received), s64(r.samples_stored), s64(r.samples_dropped),
                     s64(r.records_dropped), s64(r.samples_idle), s64(r.duplicates));
  }
  return {};
}

Status PgStore::write(const WriteBatch& batch) {
  if (batch.empty()) return {};
  Status st;
  try {
    pqxx::work tx(*impl_->conn);
    tx.exec_prepared("lock_site", site_);
    st = impl_->write_rows(batch, tx);
    if (st) tx.commit();  // else the destructor rolls back
  } catch (const std::exception& e) {
    st = error(pgsql::describe(e).message);
  }
  if (!st) {
    impl_->refs.clear();  // ids inserted in the rolled-back transaction are gone
    impl_->models.clear();
    impl_->runs.clear();  // their blocks stay as committed (small ones are never merged then)
    return error("PostgreSQL " + shown_ + " site " + site_ + ": write failed, batch not stored: " + st.error().message);
  }
  return {};
}

// Runs a read in its own read-only transaction; exceptions become errors naming the store.
#define REHAB_PG_READ(body)                                                         \
  try {                                                                             \
    pqxx::read_transaction tx(*impl_->conn);                                              \
    body                                                                            \
  } catch (const std::exception& e) {                                               \
    return error("PostgreSQL " + shown_ + " site " + site_ + ": read: " + pgsql::describe(e).message); \
  }

Result<std::vector<SessionInfo>> PgStore::sessions(const SessionFilter& f) {
  REHAB_PG_READ({
    const auto r = tx.exec_prepared("sessions", site_, f.patient_id, f.device_id, f.from_utc_ns, f.to_utc_ns, Opt());
    std::vector<SessionInfo> out;
    for (const auto& row : r) out.push_back(read_session(row));
    return out;
  })
}

Result<std::optional<SessionInfo>> PgStore::session(const SessionKey& key) {
  REHAB_PG_READ({
    const auto r = tx.exec_prepared("sessions", site_, Opt(), key.device_id, Opt(), Opt(), key.session_id);
    if (r.empty()) return std::optional<SessionInfo>();
    return std::optional<SessionInfo>(read_session(r[0]));
  })
}

Result<std::vector<SessionInfo>> PgStore::sessions_with_id(const std::string& session_id) {
  REHAB_PG_READ({
    const auto r = tx.exec_prepared("sessions", site_, Opt(), Opt(), Opt(), Opt(), session_id);
    std::vector<SessionInfo> out;
    for (const auto& row : r) out.push_back(read_session(row));
    return out;
  })
}

Result<std::vector<BlockRecord>> PgStore::blocks(const SessionKey& key) {
  REHAB_PG_READ({
    std::vector<BlockRecord> out;
    for (const auto& q : tx.exec_prepared("blocks", site_, key.device_id, key.session_id)) {
      BlockRecord b;
      b.key = key;
      b.block_index = u32(q[0]);
      b.mode = i32(q[1]);
      b.started_utc_ns = i64(q[2]);
      b.ended_utc_ns = i64(q[3]);
      b.repetitions = u32(q[4]);
      out.push_back(b);
    }
    return out;
  })
}

Result<std::vector<SessionEventRecord>> PgStore::events(const SessionKey& key) {
  REHAB_PG_READ({
    std::vector<SessionEventRecord> out;
    for (const auto& q : tx.exec_prepared("events", site_, key.device_id, key.session_id)) {
      SessionEventRecord e;
      e.device_id = txt(q[0]);
      e.session_id = key.session_id;
      e.event_sequence = u64(q[1]);
      e.t_utc_ns = i64(q[2]);
      e.kind = static_cast<EventKind>(i32(q[3]));
      e.patient_id = txt(q[4]);
      e.prescription_id = txt(q[5]);
      e.prescription_version = u32(q[6]);
      e.block_index = u32(q[7]);
      e.repetition = u32(q[8]);
      e.mode = i32(q[9]);
      e.state_sequence = u64(q[10]);
      e.detail = txt(q[11]);
      out.push_back(std::move(e));
    }
    return out;
  })
}

Result<std::vector<FaultRecord>> PgStore::faults(const SessionKey& key) {
  REHAB_PG_READ({
    std::vector<FaultRecord> out;
    for (const auto& q : tx.exec_prepared("faults", site_, key.device_id, key.session_id)) {
      FaultRecord f;
      f.device_id = txt(q[0]);
      f.session_id = key.session_id;
      f.fault_sequence = u64(q[1]);
      f.t_utc_ns = i64(q[2]);
      f.code = i32(q[3]);
      f.severity = i32(q[4]);
      f.active = q[5].as<bool>();
      f.axis = u32(q[6]);
      f.measured_si = rd(q[7]);
      f.limit_si = rd(q[8]);
      f.message = txt(q[9]);
      out.push_back(std::move(f));
    }
    return out;
  })
}

Result<std::vector<GapRecord>> PgStore::gaps(const SessionKey& key) {
  REHAB_PG_READ({
    std::vector<GapRecord> out;
    for (const auto& q : tx.exec_prepared("gaps", site_, key.device_id, key.session_id)) {
      GapRecord g;
      g.device_id = txt(q[0]);
      g.session_id = key.session_id;
      g.first_missing = u64(q[1]);
      g.count = u64(q[2]);
      g.before_utc_ns = i64(q[3]);
      g.after_utc_ns = i64(q[4]);
      out.push_back(g);
    }
    return out;
  })
}

Result<std::vector<SummaryRecord>> PgStore::summaries(const SessionKey& key) {
  REHAB_PG_READ({
    std::vector<SummaryRecord> out;
    for (const auto& q : tx.exec_prepared("summaries", site_, key.device_id, key.session_id)) {
      SummaryRecord s;
      s.key = key;
      auto& m = s.metrics;
      int c = 0;
      m.block_index = u32(q[c++]);
      s.computed_utc_ns = i64(q[c++]);
      m.mode = i32(q[c++]);
      m.samples = u64(q[c++]);
      m.movement_time_s = rd(q[c++]);
      for (auto* a : {&m.tracking_md_si, &m.tracking_rmsd_si, &m.min_si, &m.max_si, &m.rom_si}) *a = read_arr(q[c++]);
      m.path_length_si = rd(q[c++]);
      m.mean_speed_si = rd(q[c++]);
      m.peak_speed_si = rd(q[c++]);
      m.sparc = rd(q[c++]);
      m.log_dimensionless_jerk = rd(q[c++]);
      m.velocity_peaks = u32(q[c++]);
      m.force_mean_N = rd(q[c++]);
      m.force_peak_N = rd(q[c++]);
      m.force_rms_N = rd(q[c++]);
      m.torque_mean_Nm = rd(q[c++]);
      m.torque_peak_Nm = rd(q[c++]);
      m.repetitions_completed = u32(q[c++]);
      out.push_back(s);
    }
    return out;
  })
}

Result<std::optional<DeviceInfoRecord>> PgStore::device(const std::string& device_id) {
  REHAB_PG_READ({
    const auto r = tx.exec_prepared("device", site_, device_id);
    if (r.empty()) return std::optional<DeviceInfoRecord>();
    const auto q = r[0];
    DeviceInfoRecord d;
    d.device_id = txt(q[0]);
    d.model = static_cast<DeviceModel>(i32(q[1]));
    d.serial = txt(q[2]);
    d.software_version = txt(q[3]);
    d.hardware_backend = txt(q[4]);
    d.control_rate_hz = rd(q[5]);
    d.state_rate_hz = rd(q[6]);
    d.calibration_version = u32(q[7]);
    d.started_utc_ns = i64(q[8]);
    d.detail_json = txt(q[9]);
    return std::optional<DeviceInfoRecord>(std::move(d));
  })
}

Result<std::optional<DeviceProgress>> PgStore::progress(const std::string& device_id) {
  REHAB_PG_READ({
    const auto r = tx.exec_prepared("last_sequence", site_, device_id);
    if (r.empty()) return std::optional<DeviceProgress>();
    return std::optional<DeviceProgress>(DeviceProgress{device_id, u64(r[0][0]), r[0][1].is_null() ? 0 : i64(r[0][1])});
  })
}

Result<std::vector<RunRecord>> PgStore::runs() {
  REHAB_PG_READ({
    std::vector<RunRecord> out;
    for (const auto& q : tx.exec_prepared("runs", site_)) {
      RunRecord r;
      r.run_id = i64(q[0]);
      r.started_utc_ns = i64(q[1]);
      r.updated_utc_ns = i64(q[2]);
      r.stopped_utc_ns = i64(q[3]);
      r.host = txt(q[4]);
      r.pid = i64(q[5]);
      r.samples_received = u64(q[6]);
      r.samples_stored = u64(q[7]);
      r.samples_dropped = u64(q[8]);
      r.records_dropped = u64(q[9]);
      r.samples_idle = u64(q[10]);
      r.duplicates = u64(q[11]);
      out.push_back(r);
    }
    return out;
  })
}

namespace {

// Rows of state_samples (recorded before sample blocks), in keyset pages.
class PgRows final : public detail::RowSource {
 public:
  PgRows(pqxx::transaction_base& tx, std::int64_t ref, const TimeRange& range)
      : tx_(tx), ref_(ref), after_t_(range.from_utc_ns), to_(range.to_utc_ns) {}
  Result<bool> next(StateSample& s) override {
    if (i_ >= page_.size()) {
      if (done_) return false;
      page_ = tx_.exec_prepared("samples", ref_, after_t_, after_seq_, to_, kSamplePage);
      i_ = 0;
      done_ = static_cast<std::int64_t>(page_.size()) < kSamplePage;
      if (page_.empty()) return false;
    }
    const auto q = page_[static_cast<pqxx::result::size_type>(i_++)];
    s.sequence = u64(q[0]);
    s.cycle = u64(q[1]);
    s.t_utc_ns = i64(q[2]);
    s.t_mono_ns = i64(q[3]);
    s.block_index = u32(q[4]);
    s.repetition = u32(q[5]);
    s.mode = i32(q[6]);
    s.safety = i32(q[7]);
    s.active_fault = i32(q[8]);
    s.joint_position_si = read_arr(q[9]);
    s.joint_velocity_si = read_arr(q[10]);
    s.joint_effort_si = read_arr(q[11]);
    s.joint_reference_si = read_arr(q[12]);
    s.task_position_si = read_arr(q[13]);
    s.task_velocity_si = read_arr(q[14]);
    s.task_reference_si = read_arr(q[15]);
    s.force_N = read_arr(q[16]);
    s.torque_Nm = read_arr(q[17]);
    s.condition_number = rd(q[18]);
    s.loop_overruns = u64(q[19]);
    after_t_ = s.t_utc_ns;
    after_seq_ = s64(s.sequence);
    return true;
  }

 private:
  pqxx::transaction_base& tx_;
  std::int64_t ref_;
  // (t, seq) strictly after the cursor: start just before the range.
  std::int64_t after_t_, after_seq_ = std::numeric_limits<std::int64_t>::min(), to_;
  pqxx::result page_;
  std::size_t i_ = 0;
  bool done_ = false;
};

class PgBlocks final : public detail::BlockSource {
 public:
  PgBlocks(pqxx::transaction_base& tx, std::int64_t ref, const TimeRange& range)
      : tx_(tx), ref_(ref), range_(range), after_t_(std::numeric_limits<std::int64_t>::min()) {}
  Result<bool> next(detail::StoredBlock& b) override {
    if (i_ >= page_.size()) {
      if (done_) return false;
      page_ = tx_.exec_prepared("sample_blocks", ref_, after_t_, range_.from_utc_ns, range_.to_utc_ns, after_id_,
                                kBlockPage);
      i_ = 0;
      done_ = static_cast<std::int64_t>(page_.size()) < kBlockPage;
      if (page_.empty()) return false;
    }
    const auto q = page_[static_cast<pqxx::result::size_type>(i_++)];
    b.t_first_utc_ns = i64(q[0]);
    after_t_ = b.t_first_utc_ns;
    after_id_ = i64(q[1]);
    const pqxx::binarystring data(q[2]);
    b.data.assign(data.get(), data.size());
    return true;
  }

 private:
  pqxx::transaction_base& tx_;
  std::int64_t ref_;
  TimeRange range_;
  std::int64_t after_t_, after_id_ = std::numeric_limits<std::int64_t>::min();
  pqxx::result page_;
  std::size_t i_ = 0;
  bool done_ = false;
};

}  // namespace

Status PgStore::for_each_sample(const SessionKey& key, const TimeRange& range,
                                const std::function<bool(const StateSample&)>& visit) {
  REHAB_PG_READ({
    const auto ref = tx.exec_prepared("session_ref", site_, key.device_id, key.session_id);
    if (ref.empty()) return {};
    const auto session_ref = ref[0][0].as<std::int64_t>();
    DeviceKey device;
    EntityKey session;
    device.assign(key.device_id);
    session.assign(key.session_id);
    PgRows rows(tx, session_ref, range);
    PgBlocks blocks(tx, session_ref, range);
    auto st = detail::merge_samples(&rows, schema_version_ >= 2 ? &blocks : nullptr, range, device, session, visit);
    if (!st) return error("PostgreSQL " + shown_ + " site " + site_ + ": " + st.error().message);
    return {};
  })
}

}  // namespace rehab::recording
