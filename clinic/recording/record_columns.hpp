#pragma once
// Internal to the session stores (SqliteStore, PgStore; included by their
// .cpp files only): the records read back from a result row, written once
// for both. Both stores select the same columns in the same order; a store
// hands over a column cursor over one row, which reads its columns in turn:
//   text(), i64(), u64(), u32(), i32(), boolean(), real() (NULL reads as NaN),
//   metric_axes()  a summary's per-axis metric (three columns in SQLite, one array in PostgreSQL),
//   sample_axes()  a stored sample's axes (a blob in SQLite, an array in PostgreSQL);
// a NULL integer reads as 0 (an open session's end, a run still running).
#include "clinic/recording/records.hpp"
#include "clinic/recording/store.hpp"

namespace rehab::recording::detail {

// s.device_id, s.session_id, s.patient_id, s.prescription_id, s.prescription_version, s.started_utc_ns,
// s.ended_utc_ns, s.end_reason, s.blocks_completed, s.samples_recorded, s.samples_lost, s.gaps,
// s.first_sequence, s.last_sequence, d.model
template <class Cols>
SessionInfo session_info(Cols c) {
  SessionInfo i;
  auto& r = i.record;
  r.key.device_id = c.text();
  r.key.session_id = c.text();
  r.patient_id = c.text();
  r.prescription_id = c.text();
  r.prescription_version = c.u32();
  r.started_utc_ns = c.i64();
  r.ended_utc_ns = c.i64();
  r.end_reason = static_cast<EndReason>(c.i32());
  r.blocks_completed = c.u32();
  r.samples_recorded = c.u64();
  r.samples_lost = c.u64();
  r.gaps = c.u32();
  r.first_sequence = c.u64();
  r.last_sequence = c.u64();
  i.model = static_cast<DeviceModel>(c.i32());
  return i;
}

// block_index, mode, started_utc_ns, ended_utc_ns, repetitions
template <class Cols>
BlockRecord block_record(Cols c, const SessionIdentity& key) {
  BlockRecord b;
  b.key = key;
  b.block_index = c.u32();
  b.mode = c.i32();
  b.started_utc_ns = c.i64();
  b.ended_utc_ns = c.i64();
  b.repetitions = c.u32();
  return b;
}

// device_id, event_sequence, t_utc_ns, kind, patient_id, prescription_id, prescription_version,
// block_index, repetition, mode, state_sequence, detail
template <class Cols>
SessionEventRecord event_record(Cols c, const SessionIdentity& key) {
  SessionEventRecord e;
  e.device_id = c.text();
  e.session_id = key.session_id;
  e.event_sequence = c.u64();
  e.t_utc_ns = c.i64();
  e.kind = static_cast<EventKind>(c.i32());
  e.patient_id = c.text();
  e.prescription_id = c.text();
  e.prescription_version = c.u32();
  e.block_index = c.u32();
  e.repetition = c.u32();
  e.mode = c.i32();
  e.state_sequence = c.u64();
  e.detail = c.text();
  return e;
}

// device_id, fault_sequence, t_utc_ns, code, severity, active, axis, measured_si, limit_si, message
template <class Cols>
FaultRecord fault_record(Cols c, const SessionIdentity& key) {
  FaultRecord f;
  f.device_id = c.text();
  f.session_id = key.session_id;
  f.fault_sequence = c.u64();
  f.t_utc_ns = c.i64();
  f.code = c.i32();
  f.severity = c.i32();
  f.active = c.boolean();
  f.axis = c.u32();
  f.measured_si = c.real();
  f.limit_si = c.real();
  f.message = c.text();
  return f;
}

// device_id, first_missing, count, before_utc_ns, after_utc_ns
template <class Cols>
GapRecord gap_record(Cols c, const SessionIdentity& key) {
  GapRecord g;
  g.device_id = c.text();
  g.session_id = key.session_id;
  g.first_missing = c.u64();
  g.count = c.u64();
  g.before_utc_ns = c.i64();
  g.after_utc_ns = c.i64();
  return g;
}

// block_index, computed_utc_ns, mode, samples, movement_time_s, md, rmsd, min, max, rom (per axis),
// path_length_si, mean_speed_si, peak_speed_si, sparc, ldlj, velocity_peaks, force_mean_n, force_peak_n,
// force_rms_n, torque_mean_nm, torque_peak_nm, repetitions
template <class Cols>
SummaryRecord summary_record(Cols c, const SessionIdentity& key) {
  SummaryRecord s;
  s.key = key;
  auto& m = s.metrics;
  m.block_index = c.u32();
  s.computed_utc_ns = c.i64();
  m.mode = c.i32();
  m.samples = c.u64();
  m.movement_time_s = c.real();
  for (auto* a : {&m.tracking_md_si, &m.tracking_rmsd_si, &m.min_si, &m.max_si, &m.rom_si}) *a = c.metric_axes();
  m.path_length_si = c.real();
  m.mean_speed_si = c.real();
  m.peak_speed_si = c.real();
  m.sparc = c.real();
  m.log_dimensionless_jerk = c.real();
  m.velocity_peaks = c.u32();
  m.force_mean_N = c.real();
  m.force_peak_N = c.real();
  m.force_rms_N = c.real();
  m.torque_mean_Nm = c.real();
  m.torque_peak_Nm = c.real();
  m.repetitions_completed = c.u32();
  return s;
}

// device_id, model, serial, software_version, hardware_backend, control_rate_hz, state_rate_hz,
// calibration_version, started_utc_ns, detail_json
template <class Cols>
DeviceInfoRecord device_record(Cols c) {
  DeviceInfoRecord d;
  d.device_id = c.text();
  d.model = static_cast<DeviceModel>(c.i32());
  d.serial = c.text();
  d.software_version = c.text();
  d.hardware_backend = c.text();
  d.control_rate_hz = c.real();
  d.state_rate_hz = c.real();
  d.calibration_version = c.u32();
  d.started_utc_ns = c.i64();
  d.detail_json = c.text();
  return d;
}

// run_id, started_utc_ns, updated_utc_ns, stopped_utc_ns, host, pid, samples_received, samples_stored,
// samples_dropped, records_dropped, samples_idle, duplicates
template <class Cols>
RunRecord run_record(Cols c) {
  RunRecord r;
  r.run_id = c.i64();
  r.started_utc_ns = c.i64();
  r.updated_utc_ns = c.i64();
  r.stopped_utc_ns = c.i64();
  r.host = c.text();
  r.pid = c.i64();
  r.samples_received = c.u64();
  r.samples_stored = c.u64();
  r.samples_dropped = c.u64();
  r.records_dropped = c.u64();
  r.samples_idle = c.u64();
  r.duplicates = c.u64();
  return r;
}

// A row of state_samples (databases recorded before sample blocks), into s
// (its device and session ids are left as they are): seq, cycle, t_utc_ns,
// t_mono_ns, block_index, repetition, mode, safety, fault, joint_position,
// joint_velocity, joint_effort, joint_reference, task_position,
// task_velocity, task_reference, force, torque, condition_number, loop_overruns
template <class Cols>
void read_sample_row(Cols c, StateSample& s) {
  s.sequence = c.u64();
  s.cycle = c.u64();
  s.t_utc_ns = c.i64();
  s.t_mono_ns = c.i64();
  s.block_index = c.u32();
  s.repetition = c.u32();
  s.mode = c.i32();
  s.safety = c.i32();
  s.active_fault = c.i32();
  for (auto* a : {&s.joint_position_si, &s.joint_velocity_si, &s.joint_effort_si, &s.joint_reference_si,
                  &s.task_position_si, &s.task_velocity_si, &s.task_reference_si, &s.force_N, &s.torque_Nm}) {
    *a = c.sample_axes();
  }
  s.condition_number = c.real();
  s.loop_overruns = c.u64();
}

}  // namespace rehab::recording::detail
