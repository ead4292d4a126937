#include "clinic/recorder/convert.hpp"

#include <cmath>

#include <nlohmann/json.hpp>

namespace rehab::recorder {

using nlohmann::json;
using recording::Axes;

namespace {

Axes axes(const std::array<double, 3>& a) { return {a[0], a[1], a[2]}; }

json block_json(const msg::ExerciseBlock& b) {
  return {{"mode", static_cast<int>(b.mode())},
          {"trajectory", static_cast<int>(b.trajectory())},
          {"adl_task", static_cast<int>(b.adl_task())},
          {"path_size_m", b.path_size_m()},
          {"path_speed_m_s", b.path_speed_m_s()},
          {"rotation_amplitude_rad", b.rotation_amplitude_rad()},
          {"rotation_speed_rad_s", b.rotation_speed_rad_s()},
          {"spring_stiffness_N_m", b.spring_stiffness_N_m()},
          {"spring_stiffness_Nm_rad", b.spring_stiffness_Nm_rad()},
          {"admittance_mass_kg", b.admittance_mass_kg()},
          {"admittance_damping_Ns_m", b.admittance_damping_Ns_m()},
          {"admittance_stiffness_N_m", b.admittance_stiffness_N_m()},
          {"admittance_inertia_kgm2", b.admittance_inertia_kgm2()},
          {"admittance_damping_Nms_rad", b.admittance_damping_Nms_rad()},
          {"admittance_stiffness_Nm_rad", b.admittance_stiffness_Nm_rad()},
          {"assist_gain", b.assist_gain()},
          {"assist_deadband_si", b.assist_deadband_si()},
          {"repetitions", b.repetitions()},
          {"duration_s", b.duration_s()},
          {"rest_s", b.rest_s()}};
}

json range_json(const msg::AxisRange& r) { return {r.lower_si(), r.upper_si()}; }

// The fields a DeviceState and a DeviceStateBatch sample share (same names
// in the IDL): one copy for both streams. SPINDLE's task position is in
// task coordinates (a_x, a_y, phi), as its reference; the ULRR's is the
// handle point.
template <class Sample>
void copy_shared_fields(const Sample& s, bool spindle, recording::StateSample& r) {
  r.sequence = s.sequence_number();
  r.cycle = s.cycle();
  r.t_utc_ns = s.timestamp().utc_ns();
  r.t_mono_ns = s.timestamp().mono_ns();
  r.joint_position_si = axes(s.joint_position_si());
  r.joint_velocity_si = axes(s.joint_velocity_si());
  r.joint_effort_si = axes(s.joint_effort_si());
  r.joint_reference_si = axes(s.joint_reference_si());
  if (spindle) {
    r.task_position_si = spindle_task_from_pose(s.pose_x(), s.pose_y(), s.pose_phi_rad());
    r.task_velocity_si = axes(s.angular_velocity_rad_s());
  } else {
    r.task_position_si = axes(s.position_m());
    r.task_velocity_si = axes(s.linear_velocity_m_s());
  }
  r.task_reference_si = axes(s.reference_task_si());
  r.force_N = axes(s.force_N());
  r.torque_Nm = axes(s.torque_Nm());
  r.mode = static_cast<std::int32_t>(s.mode());
  r.safety = static_cast<std::int32_t>(s.safety());
  r.active_fault = static_cast<std::int32_t>(s.active_fault());
  r.block_index = s.block_index();
  r.repetition = s.repetition();
  r.condition_number = s.condition_number();
  r.loop_overruns = s.loop_overruns();
}

}  // namespace

Axes spindle_task_from_pose(double x, double y, double phi_rad) {
  // Z' = (x, y, z >= 0); tilt Psi = acos(z) about n = Z x Z' / |Z x Z'| =
  // (-y, x, 0) / sin(Psi); (a_x, a_y) = Psi n (device/control/task_space.hpp).
  const double s = std::hypot(x, y);
  if (s < 1e-12) return {-y, x, phi_rad};  // Psi / sin(Psi) -> 1
  const double psi = std::asin(std::min(1.0, s));
  return {-y * psi / s, x * psi / s, phi_rad};
}

std::optional<recording::StateSample> to_record(const msg::DeviceState& s, recording::DeviceModel model) {
  recording::StateSample r;
  if (!r.device_id.assign(s.device_id().to_string()) || !r.session_id.assign(s.session_id().to_string())) return std::nullopt;
  // One task layout per device: SPINDLE publishes its pose (x, y, phi), the
  // ULRR its handle point; a device of unknown model is told by its quaternion.
  const auto& q = s.orientation_wxyz();
  const bool spindle =
      model == recording::DeviceModel::kSpindle ||
      (model == recording::DeviceModel::kUnknown &&
       std::fabs(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3] - 1.0) < 1e-3);
  copy_shared_fields(s, spindle, r);
  return r;
}

bool to_records(const msg::DeviceStateBatch& b, recording::DeviceModel fallback,
                std::vector<recording::StateSample>& out) {
  out.clear();
  // The IDL bound (a conforming writer cannot exceed it).
  if (b.samples().size() > msg::STATE_BATCH_MAX_SAMPLES) return false;
  recording::StateSample r;  // the fields shared by every sample of the batch
  if (!r.device_id.assign(b.device_id().to_string()) || !r.session_id.assign(b.session_id().to_string())) return false;
  auto model = static_cast<recording::DeviceModel>(static_cast<std::int32_t>(b.model()));
  if (model != recording::DeviceModel::kSpindle && model != recording::DeviceModel::kUlrr) model = fallback;
  const bool spindle = model == recording::DeviceModel::kSpindle;
  for (const auto& s : b.samples()) {
    copy_shared_fields(s, spindle, r);
    out.push_back(r);
  }
  return true;
}

recording::SessionEventRecord to_record(const msg::SessionEvent& e) {
  recording::SessionEventRecord r;
  r.device_id = e.device_id();
  r.session_id = e.session_id();
  r.event_sequence = e.event_sequence();
  r.t_utc_ns = e.timestamp().utc_ns();
  r.kind = static_cast<recording::EventKind>(static_cast<std::int32_t>(e.kind()));
  r.patient_id = e.patient_id();
  r.prescription_id = e.prescription_id();
  r.prescription_version = e.prescription_version();
  r.block_index = e.block_index();
  r.repetition = e.repetition();
  r.mode = static_cast<std::int32_t>(e.mode());
  r.state_sequence = e.state_sequence_number();
  r.detail = e.detail();
  return r;
}

recording::FaultRecord to_record(const msg::FaultEvent& f) {
  recording::FaultRecord r;
  r.device_id = f.device_id();
  r.fault_sequence = f.fault_sequence();
  r.t_utc_ns = f.timestamp().utc_ns();
  r.code = static_cast<std::int32_t>(f.code());
  r.severity = static_cast<std::int32_t>(f.severity());
  r.active = f.active();
  r.axis = f.axis();
  r.measured_si = f.measured_si();
  r.limit_si = f.limit_si();
  r.message = f.message();
  return r;
}

recording::CommandRecord to_record(const msg::ExerciseCommand& c) {
  recording::CommandRecord r;
  r.device_id = c.device_id();
  r.session_id = c.session_id();
  r.command_sequence = c.command_sequence();
  r.t_utc_ns = c.timestamp().utc_ns();
  r.kind = static_cast<std::int32_t>(c.kind());
  r.issuer = c.issuer();
  if (c.kind() == msg::COMMAND_SET_MODE) r.block_json = block_json(c.block()).dump();
  r.calibration_version = c.calibration_version();
  return r;
}

recording::PrescriptionRecord to_record(const msg::Prescription& p, std::int64_t seen_utc_ns) {
  recording::PrescriptionRecord r;
  r.device_id = p.device_id();
  r.prescription_id = p.prescription_id();
  r.version = p.version();
  r.patient_id = p.patient_id();
  r.therapist_id = p.therapist_id();
  r.issued_utc_ns = p.issued().utc_ns();
  r.active = p.active();
  json body;
  const auto& l = p.limits();
  body["limits"] = {{"rom_si", {range_json(l.rom_si()[0]), range_json(l.rom_si()[1]), range_json(l.rom_si()[2])}},
                    {"max_angular_speed_rad_s", l.max_angular_speed_rad_s()},
                    {"max_linear_speed_m_s", l.max_linear_speed_m_s()},
                    {"max_force_N", l.max_force_N()},
                    {"max_torque_Nm", l.max_torque_Nm()}};
  const auto& s = p.session_schedule();
  body["schedule"] = {{"sessions_per_day", s.sessions_per_day()},
                      {"sessions_per_week", s.sessions_per_week()},
                      {"start_utc_ns", s.start_utc_ns()},
                      {"end_utc_ns", s.end_utc_ns()}};
  body["blocks"] = json::array();
  for (const auto& b : p.blocks()) body["blocks"].push_back(block_json(b));
  body["notes"] = p.notes();
  r.body_json = body.dump();
  r.seen_utc_ns = seen_utc_ns;
  return r;
}

recording::DeviceInfoRecord to_record(const msg::DeviceInfo& d) {
  recording::DeviceInfoRecord r;
  r.device_id = d.device_id();
  r.model = static_cast<recording::DeviceModel>(static_cast<std::int32_t>(d.model()));
  r.serial = d.serial();
  r.software_version = d.software_version();
  r.hardware_backend = d.hardware_backend();
  r.control_rate_hz = d.control_rate_hz();
  r.state_rate_hz = d.state_rate_hz();
  r.calibration_version = d.calibration_version();
  r.started_utc_ns = d.started().utc_ns();
  json j;
  j["spindle"] = {{"alpha1_rad", d.spindle().alpha1_rad()}, {"alpha2_rad", d.spindle().alpha2_rad()},
                  {"gamma1_rad", d.spindle().gamma1_rad()}, {"gamma2_rad", d.spindle().gamma2_rad()}};
  j["ulrr"] = {{"l1_m", d.ulrr().l1_m()}, {"l2_m", d.ulrr().l2_m()}, {"l3_m", d.ulrr().l3_m()},
               {"l4_m", d.ulrr().l4_m()}, {"lift_min_m", d.ulrr().lift_min_m()}, {"lift_max_m", d.ulrr().lift_max_m()}};
  j["joint_limits"] = json::array();
  for (const auto& jl : d.joint_limits()) {
    j["joint_limits"].push_back({{"position_si", range_json(jl.position_si())},
                                 {"max_velocity_si", jl.max_velocity_si()},
                                 {"max_effort_si", jl.max_effort_si()}});
  }
  j["max_handle_force_N"] = d.max_handle_force_N();
  j["max_handle_torque_Nm"] = d.max_handle_torque_Nm();
  j["singularity_condition_limit"] = d.singularity_condition_limit();
  j["calibration_offsets_si"] = d.calibration_offsets_si();
  r.detail_json = j.dump();
  return r;
}

msg::MovementMetrics to_msg(const metrics::MovementMetrics& m) {
  msg::MovementMetrics o;
  o.block_index(m.block_index);
  o.mode(static_cast<msg::ExerciseMode>(m.mode));
  o.samples(m.samples);
  o.movement_time_s(m.movement_time_s);
  for (std::size_t i = 0; i < 3; ++i) {
    o.tracking_md_si()[i] = m.tracking_md_si[i];
    o.tracking_rmsd_si()[i] = m.tracking_rmsd_si[i];
    o.range_si()[i].lower_si(m.min_si[i]);
    o.range_si()[i].upper_si(m.max_si[i]);
    o.rom_si()[i] = m.rom_si[i];
  }
  o.path_length_si(m.path_length_si);
  o.mean_speed_si(m.mean_speed_si);
  o.peak_speed_si(m.peak_speed_si);
  o.sparc(m.sparc);
  o.log_dimensionless_jerk(m.log_dimensionless_jerk);
  o.velocity_peaks(m.velocity_peaks);
  o.force_mean_N(m.force_mean_N);
  o.force_peak_N(m.force_peak_N);
  o.force_rms_N(m.force_rms_N);
  o.torque_mean_Nm(m.torque_mean_Nm);
  o.torque_peak_Nm(m.torque_peak_Nm);
  o.repetitions_completed(m.repetitions_completed);
  return o;
}

msg::SessionSummary to_summary(const recording::SessionInfo& s, const std::vector<recording::SummaryRecord>& rows,
                               std::uint32_t blocks_prescribed) {
  const auto& r = s.record;
  msg::SessionSummary o;
  o.session_id(r.key.session_id);
  o.device_id(r.key.device_id);
  o.patient_id(r.patient_id);
  o.prescription_id(r.prescription_id);
  o.prescription_version(r.prescription_version);
  o.started().utc_ns(r.started_utc_ns);
  o.ended().utc_ns(r.ended_utc_ns);
  o.blocks_completed(r.blocks_completed);
  o.blocks_prescribed(blocks_prescribed);
  o.completed(r.end_reason == recording::EndReason::kStopped &&
              (blocks_prescribed == 0 || r.blocks_completed >= blocks_prescribed));
  o.samples_recorded(r.samples_recorded);
  o.samples_lost(r.samples_lost);
  o.gaps(r.gaps);
  for (const auto& row : rows) {
    if (row.metrics.block_index == metrics::kWholeSession) {
      o.session_metrics(to_msg(row.metrics));
    } else if (o.block_metrics().size() < 32) {  // IDL bound
      o.block_metrics().push_back(to_msg(row.metrics));
    }
  }
  return o;
}

msg::RecordingProgress to_progress(const recording::StoredProgress& p, const std::string& recorder_id,
                                   std::int64_t now_utc_ns, std::int64_t now_mono_ns) {
  msg::RecordingProgress m;
  m.device_id(p.device_id);
  m.recorder_id(recorder_id.substr(0, 64));
  m.last_sequence(p.last_sequence);
  m.last_sample().utc_ns(p.last_seen_utc_ns);
  m.stored().utc_ns(p.stored_utc_ns);
  m.published().utc_ns(now_utc_ns);
  m.published().mono_ns(now_mono_ns);
  return m;
}

}  // namespace rehab::recorder
