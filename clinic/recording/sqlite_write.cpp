// SqliteStore, writing: a batch in one BEGIN IMMEDIATE transaction, with
// the write statements prepared once per connection; samples as blocks
// (through detail::BlockWriter, whose row operations are here) or as rows.
#include <bit>
#include <utility>
#include <vector>

#include "clinic/recording/sqlite_store_impl.hpp"

namespace rehab::recording {

static_assert(std::endian::native == std::endian::little,
              "sample arrays are stored as little-endian doubles; add byte swapping for this target");

Status SqliteStore::Impl::prepare() {
  if (prepared) return {};
  auto p = [&](Stmt& s, const char* sql) {
    s = Stmt(db, sql, SQLITE_PREPARE_PERSISTENT);
    if (!s && prepare_error.empty()) prepare_error = s.failure().message;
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
  p(session_ref_q, "SELECT id FROM sessions WHERE device_id = ? AND session_id = ?");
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

Status SqliteStore::Impl::step_done(Stmt& s, const char* what) {
  const int rc = s.step();
  s.reset();
  if (rc != SQLITE_DONE) return error(std::string(what) + ": " + sqlite_message(db));
  return {};
}

// sessions.id of a key, or 0 when the session is not stored.
Result<std::int64_t> SqliteStore::Impl::session_ref(const SessionIdentity& k) {
  if (auto it = refs.find(k); it != refs.end()) return it->second;
  session_ref_q.reset().bind(k.device_id).bind(k.session_id);
  const int rc = session_ref_q.step();
  if (rc == SQLITE_ROW) {
    const auto id = session_ref_q.i64(0);
    session_ref_q.reset();
    refs.emplace(k, id);
    return id;
  }
  session_ref_q.reset();
  if (rc != SQLITE_DONE) return error(sqlite_message(db));
  return std::int64_t{0};
}

// The device's model (its stored DeviceInfo), which picks the block policy.
Result<DeviceModel> SqliteStore::Impl::model(std::string_view device_id) {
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

Result<std::int64_t> SqliteStore::Impl::insert(std::int64_t ref, const BlockBounds& b, std::size_t n,
                                               const std::string& data) {
  insert_sample_block.reset()
      .bind(ref)
      .bind(b.t_first_utc_ns)
      .bind(b.t_last_utc_ns)
      .bind(b.first_sequence)
      .bind(b.last_sequence)
      .bind(static_cast<std::int64_t>(n))
      .bind_blob(data.data(), data.size());
  if (auto st = step_done(insert_sample_block, "sample block"); !st) return tl::unexpected(st.error());
  return static_cast<std::int64_t>(sqlite3_last_insert_rowid(db));
}

Result<std::optional<std::string>> SqliteStore::Impl::data(std::int64_t id) {
  select_block.reset().bind(id);
  const int rc = select_block.step();
  std::optional<std::string> out;
  if (rc == SQLITE_ROW) {
    std::size_t n = 0;
    const void* p = select_block.blob(0, n);
    out.emplace(p != nullptr ? static_cast<const char*>(p) : "", p != nullptr ? n : 0);
  }
  select_block.reset();
  return out;
}

Status SqliteStore::Impl::remove(std::int64_t id) {
  delete_block.reset().bind(id);
  return step_done(delete_block, "sample block");
}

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
    upsert_progress.reset().bind(p.device_id).bind(p.last_sequence).bind(p.last_seen_utc_ns);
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
        .bind(opt_ns(s.ended_utc_ns))
        .bind(static_cast<std::int32_t>(s.end_reason))
        .bind(s.blocks_completed)
        .bind(s.samples_recorded)
        .bind(s.samples_lost)
        .bind(s.gaps)
        .bind(s.first_sequence)
        .bind(s.last_sequence);
    if (auto st = step_done(upsert_session, "session"); !st) return st;
  }
  auto need_ref = [&](const SessionIdentity& k) -> Result<std::int64_t> {
    auto r = session_ref(k);
    if (!r) return r;
    if (*r == 0) return tl::unexpected(detail::session_not_stored(k));
    return r;
  };
  // The session's ref for a row that may belong to none (NULL: no session, or one not stored).
  auto opt_ref = [&](const std::string& device, const std::string& session) -> Result<std::optional<std::int64_t>> {
    if (session.empty()) return std::optional<std::int64_t>();
    auto r = session_ref({device, session});
    if (!r) return tl::unexpected(r.error());
    return *r != 0 ? std::optional<std::int64_t>(*r) : std::nullopt;
  };
  for (const auto& blk : b.blocks) {
    auto ref = need_ref(blk.key);
    if (!ref) return tl::unexpected(ref.error());
    upsert_block.reset()
        .bind(*ref)
        .bind(blk.block_index)
        .bind(blk.mode)
        .bind(blk.started_utc_ns)
        .bind(opt_ns(blk.ended_utc_ns))
        .bind(blk.repetitions);
    if (auto st = step_done(upsert_block, "block"); !st) return st;
  }
  if (format == SampleFormat::kBlocks) {
    if (auto st = blocks.write(b.samples, *this); !st) return st;
    if (auto st = blocks.merge_ended(b, *this); !st) return st;
  } else {
    SessionIdentity last_key;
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
          .bind(s.sequence)
          .bind(s.cycle)
          .bind(s.t_utc_ns)
          .bind(s.t_mono_ns)
          .bind(s.block_index)
          .bind(s.repetition)
          .bind(s.mode)
          .bind(s.safety)
          .bind(s.active_fault);
      // Little-endian doubles, bound without a copy (the sample outlives the step).
      for (const Axes* a : {&s.joint_position_si, &s.joint_velocity_si, &s.joint_effort_si, &s.joint_reference_si,
                            &s.task_position_si, &s.task_velocity_si, &s.task_reference_si, &s.force_N, &s.torque_Nm}) {
        insert_sample.bind_blob(a->data(), sizeof(Axes), false);
      }
      insert_sample.bind(s.condition_number).bind(s.loop_overruns);
      if (auto st = step_done(insert_sample, "state sample"); !st) return st;
    }
  }
  for (const auto& e : b.events) {
    auto ref = opt_ref(e.device_id, e.session_id);
    if (!ref) return tl::unexpected(ref.error());
    insert_event.reset()
        .bind(e.device_id)
        .bind(*ref)
        .bind(e.event_sequence)
        .bind(e.t_utc_ns)
        .bind(static_cast<std::int32_t>(e.kind))
        .bind(e.patient_id)
        .bind(e.prescription_id)
        .bind(e.prescription_version)
        .bind(e.block_index)
        .bind(e.repetition)
        .bind(e.mode)
        .bind(e.state_sequence)
        .bind(e.detail);
    if (auto st = step_done(insert_event, "event"); !st) return st;
  }
  for (const auto& f : b.faults) {
    auto ref = opt_ref(f.device_id, f.session_id);
    if (!ref) return tl::unexpected(ref.error());
    insert_fault.reset()
        .bind(f.device_id)
        .bind(*ref)
        .bind(f.fault_sequence)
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
        .bind(c.command_sequence)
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
    insert_gap.reset()
        .bind(g.device_id)
        .bind(*ref)
        .bind(g.first_missing).bind(g.count).bind(g.before_utc_ns).bind(g.after_utc_ns);
    if (auto st = step_done(insert_gap, "gap"); !st) return st;
  }
  for (const auto& s : b.summaries) {
    auto ref = need_ref(s.key);
    if (!ref) return tl::unexpected(ref.error());
    const auto& m = s.metrics;
    auto& q = upsert_summary.reset();
    q.bind(*ref).bind(m.block_index).bind(s.computed_utc_ns).bind(m.mode).bind(m.samples).bind(m.movement_time_s);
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
        .bind(opt_ns(r.stopped_utc_ns))
        .bind(r.host)
        .bind(r.pid)
        .bind(r.samples_received)
        .bind(r.samples_stored)
        .bind(r.samples_dropped)
        .bind(r.records_dropped)
        .bind(r.samples_idle)
        .bind(r.duplicates);
    if (auto st = step_done(upsert_run, "recorder run"); !st) return st;
  }
  return {};
}

Status SqliteStore::write(const WriteBatch& batch) {
  if (batch.empty()) return {};
  sqlite3* db = impl_->db;
  if (auto st = sqlite::exec(db, "BEGIN IMMEDIATE"); !st) return error(path_ + ": begin: " + st.error().message);
  auto st = impl_->write(batch);
  if (st) {
    if (auto c = sqlite::exec(db, "COMMIT"); !c) st = error("commit: " + c.error().message);
  }
  if (!st) {
    sqlite::exec(db, "ROLLBACK");
    impl_->refs.clear();  // ids inserted in the rolled-back transaction are gone
    impl_->models.clear();
    impl_->blocks.forget();  // their blocks stay as committed (small ones are never merged then)
    return error(path_ + ": write failed, batch not stored: " + st.error().message);
  }
  return {};
}

}  // namespace rehab::recording
