// SqliteStore, reading: sessions and their records, the device's progress,
// recorder runs and a session's samples (rows and blocks merged in time
// order by sample_stream.hpp). Records are built by record_columns.hpp,
// shared with PgStore.
#include <string>
#include <utility>
#include <vector>

#include "clinic/recording/record_columns.hpp"
#include "clinic/recording/sample_stream.hpp"
#include "clinic/recording/sqlite_store_impl.hpp"

namespace rehab::recording {

namespace {

constexpr const char* kSessionColumns =
    "s.device_id, s.session_id, s.patient_id, s.prescription_id, s.prescription_version, s.started_utc_ns, "
    "s.ended_utc_ns, s.end_reason, s.blocks_completed, s.samples_recorded, s.samples_lost, s.gaps, "
    "s.first_sequence, s.last_sequence, d.model";
constexpr const char* kSessionFrom = " FROM sessions s LEFT JOIN devices d ON d.device_id = s.device_id ";
constexpr const char* kRefWhere = " (SELECT id FROM sessions WHERE device_id = ? AND session_id = ?) ";

// A query's rows as records; errors name the database.
class Reader {
 public:
  Reader(sqlite3* db, const std::string& path) : db_(db), path_(path) {}
  Stmt query(const std::string& sql) const { return Stmt(db_, sql); }
  template <class Read>
  auto all(Stmt& q, Read&& read) const {
    return sqlite::all(
        q, [&](const Stmt& s) { return read(SqliteCols(s)); }, [&](const sqlite::Failure& f) { return fail(q, f); });
  }
  template <class Read>
  auto first(Stmt& q, Read&& read) const {
    return sqlite::first(
        q, [&](const Stmt& s) { return read(SqliteCols(s)); }, [&](const sqlite::Failure& f) { return fail(q, f); });
  }

 private:
  tl::unexpected<Error> fail(const Stmt& q, const sqlite::Failure& f) const {
    return error(path_ + (q ? ": read: " : ": query: ") + f.message);
  }
  sqlite3* db_;
  const std::string& path_;
};

}  // namespace

Result<std::vector<SessionInfo>> SqliteStore::sessions(const SessionFilter& f) {
  std::string sql = std::string("SELECT ") + kSessionColumns + kSessionFrom + "WHERE 1";
  if (f.patient_id) sql += " AND s.patient_id = ?";
  if (f.device_id) sql += " AND s.device_id = ?";
  if (f.from_utc_ns) sql += " AND s.started_utc_ns >= ?";
  if (f.to_utc_ns) sql += " AND s.started_utc_ns < ?";
  sql += " ORDER BY s.started_utc_ns, s.id";
  const Reader r(impl_->db, path_);
  auto q = r.query(sql);
  if (f.patient_id) q.bind(*f.patient_id);
  if (f.device_id) q.bind(*f.device_id);
  if (f.from_utc_ns) q.bind(*f.from_utc_ns);
  if (f.to_utc_ns) q.bind(*f.to_utc_ns);
  return r.all(q, detail::session_info<SqliteCols>);
}

Result<std::optional<SessionInfo>> SqliteStore::session(const SessionIdentity& key) {
  const Reader r(impl_->db, path_);
  auto q = r.query(std::string("SELECT ") + kSessionColumns + kSessionFrom +
                   "WHERE s.device_id = ? AND s.session_id = ?");
  q.bind(key.device_id).bind(key.session_id);
  return r.first(q, detail::session_info<SqliteCols>);
}

Result<std::vector<SessionInfo>> SqliteStore::sessions_with_id(const std::string& session_id) {
  const Reader r(impl_->db, path_);
  auto q = r.query(std::string("SELECT ") + kSessionColumns + kSessionFrom +
                   "WHERE s.session_id = ? ORDER BY s.started_utc_ns");
  q.bind(session_id);
  return r.all(q, detail::session_info<SqliteCols>);
}

Result<std::vector<BlockRecord>> SqliteStore::blocks(const SessionIdentity& key) {
  const Reader r(impl_->db, path_);
  auto q = r.query(std::string("SELECT block_index, mode, started_utc_ns, ended_utc_ns, repetitions FROM blocks "
                               "WHERE session_ref = ") +
                   kRefWhere + "ORDER BY block_index");
  q.bind(key.device_id).bind(key.session_id);
  return r.all(q, [&](SqliteCols c) { return detail::block_record(c, key); });
}

Result<std::vector<SessionEventRecord>> SqliteStore::events(const SessionIdentity& key) {
  const Reader r(impl_->db, path_);
  auto q = r.query(std::string("SELECT device_id, event_sequence, t_utc_ns, kind, patient_id, prescription_id, "
                               "prescription_version, block_index, repetition, mode, state_sequence, detail "
                               "FROM events WHERE session_ref = ") +
                   kRefWhere + "ORDER BY t_utc_ns, id");
  q.bind(key.device_id).bind(key.session_id);
  return r.all(q, [&](SqliteCols c) { return detail::event_record(c, key); });
}

Result<std::vector<FaultRecord>> SqliteStore::faults(const SessionIdentity& key) {
  const Reader r(impl_->db, path_);
  auto q = r.query(std::string("SELECT device_id, fault_sequence, t_utc_ns, code, severity, active, axis, "
                               "measured_si, limit_si, message FROM faults WHERE session_ref = ") +
                   kRefWhere + "ORDER BY t_utc_ns, id");
  q.bind(key.device_id).bind(key.session_id);
  return r.all(q, [&](SqliteCols c) { return detail::fault_record(c, key); });
}

Result<std::vector<GapRecord>> SqliteStore::gaps(const SessionIdentity& key) {
  const Reader r(impl_->db, path_);
  auto q = r.query(std::string("SELECT device_id, first_missing, count, before_utc_ns, after_utc_ns FROM gaps "
                               "WHERE session_ref = ") +
                   kRefWhere + "ORDER BY after_utc_ns, id");
  q.bind(key.device_id).bind(key.session_id);
  return r.all(q, [&](SqliteCols c) { return detail::gap_record(c, key); });
}

Result<std::vector<SummaryRecord>> SqliteStore::summaries(const SessionIdentity& key) {
  const Reader r(impl_->db, path_);
  auto q = r.query(std::string("SELECT block_index, computed_utc_ns, mode, samples, movement_time_s, md_0, md_1, "
                               "md_2, rmsd_0, rmsd_1, rmsd_2, min_0, min_1, min_2, max_0, max_1, max_2, rom_0, rom_1, "
                               "rom_2, path_length_si, mean_speed_si, peak_speed_si, sparc, ldlj, velocity_peaks, "
                               "force_mean_n, force_peak_n, force_rms_n, torque_mean_nm, torque_peak_nm, repetitions "
                               "FROM summaries WHERE session_ref = ") +
                   kRefWhere + "ORDER BY block_index");
  q.bind(key.device_id).bind(key.session_id);
  return r.all(q, [&](SqliteCols c) { return detail::summary_record(c, key); });
}

Result<std::optional<DeviceInfoRecord>> SqliteStore::device(const std::string& device_id) {
  const Reader r(impl_->db, path_);
  auto q = r.query("SELECT device_id, model, serial, software_version, hardware_backend, control_rate_hz, "
                   "state_rate_hz, calibration_version, started_utc_ns, detail_json FROM devices WHERE device_id = ?");
  q.bind(device_id);
  return r.first(q, detail::device_record<SqliteCols>);
}

Result<std::optional<DeviceProgress>> SqliteStore::progress(const std::string& device_id) {
  const Reader r(impl_->db, path_);
  auto q = r.query("SELECT last_sequence, last_seen_utc_ns FROM devices WHERE device_id = ? AND "
                   "last_sequence IS NOT NULL");
  q.bind(device_id);
  return r.first(q, [&](SqliteCols c) {
    DeviceProgress p{device_id, 0, 0};
    p.last_sequence = c.u64();
    p.last_seen_utc_ns = c.i64();
    return p;
  });
}

Result<std::vector<RunRecord>> SqliteStore::runs() {
  const Reader r(impl_->db, path_);
  auto q = r.query("SELECT run_id, started_utc_ns, updated_utc_ns, stopped_utc_ns, host, pid, samples_received, "
                   "samples_stored, samples_dropped, records_dropped, samples_idle, duplicates FROM recorder_runs "
                   "ORDER BY run_id");
  return r.all(q, detail::run_record<SqliteCols>);
}

namespace {

// Rows of state_samples (databases recorded before sample blocks).
class SqliteRows final : public detail::RowSource {
 public:
  SqliteRows(Stmt& q, sqlite3* db) : q_(q), db_(db) {}
  Result<bool> next(StateSample& s) override {
    const int rc = q_.step();
    if (rc == SQLITE_DONE) return false;
    if (rc != SQLITE_ROW) return error("read: " + sqlite_message(db_));
    detail::read_sample_row(SqliteCols(q_), s);
    return true;
  }

 private:
  Stmt& q_;
  sqlite3* db_;
};

class SqliteBlocks final : public detail::BlockSource {
 public:
  SqliteBlocks(Stmt& q, sqlite3* db) : q_(q), db_(db) {}
  Result<bool> next(detail::StoredBlock& b) override {
    const int rc = q_.step();
    if (rc == SQLITE_DONE) return false;
    if (rc != SQLITE_ROW) return error("read: " + sqlite_message(db_));
    b.t_first_utc_ns = q_.i64(0);
    std::size_t n = 0;
    const void* p = q_.blob(1, n);
    if (p != nullptr) {
      b.data.assign(static_cast<const char*>(p), n);
    } else {
      b.data.clear();
    }
    return true;
  }

 private:
  Stmt& q_;
  sqlite3* db_;
};

}  // namespace

Status SqliteStore::for_each_sample(const SessionIdentity& key, const TimeRange& range,
                                    const std::function<bool(const StateSample&)>& visit) {
  Stmt rows(impl_->db, std::string("SELECT seq, cycle, t_utc_ns, t_mono_ns, block_index, repetition, mode, safety, "
                                   "fault, joint_position, joint_velocity, joint_effort, joint_reference, "
                                   "task_position, task_velocity, task_reference, force, torque, condition_number, "
                                   "loop_overruns FROM state_samples WHERE session_ref = ") +
                           kRefWhere + "AND t_utc_ns BETWEEN ? AND ? ORDER BY t_utc_ns, seq");
  if (!rows) return error(path_ + ": query: " + rows.failure().message);
  rows.bind(key.device_id).bind(key.session_id).bind(range.from_utc_ns).bind(range.to_utc_ns);
  SqliteRows row_source(rows, impl_->db);
  DeviceKey device;
  EntityKey session;
  device.assign(key.device_id);
  session.assign(key.session_id);
  Status st;
  if (schema_version_ >= 2) {
    Stmt blocks(impl_->db, std::string("SELECT t_first_utc_ns, data FROM sample_blocks WHERE session_ref = ") +
                               kRefWhere +
                               "AND t_last_utc_ns >= ? AND t_first_utc_ns <= ? ORDER BY t_first_utc_ns, id");
    if (!blocks) return error(path_ + ": query: " + blocks.failure().message);
    blocks.bind(key.device_id).bind(key.session_id).bind(range.from_utc_ns).bind(range.to_utc_ns);
    SqliteBlocks block_source(blocks, impl_->db);
    st = detail::merge_samples(&row_source, &block_source, range, device, session, visit);
  } else {
    st = detail::merge_samples(&row_source, nullptr, range, device, session, visit);
  }
  if (!st) return error(path_ + ": " + st.error().message);
  return {};
}

}  // namespace rehab::recording
