#include "clinic/dds/idl_convert.hpp"

#include "device/core/clock.hpp"
#include "device/core/document_limits.hpp"

namespace rehab::clinic {

namespace {
// Strings from the bus are whatever a peer wrote: bytes that are not UTF-8
// would make every later JSON dump (the store's device report, the API's
// answers) throw. They are replaced here, where they enter the clinic.
template <class S>
std::string text(const S& s) {
  return doc::utf8_safe(s.to_string());
}
}  // namespace

// The domain enumerations are the contract's mirror of the IDL's
// (rx::Mode is contract::ExerciseMode, ...): value for value, checked against
// the generated types in idl/contract_check.cpp, so a cast converts them.

namespace {
msg::Stamp stamp(std::int64_t utc_ns) {
  msg::Stamp s;
  s.utc_ns(utc_ns);
  s.mono_ns(0);
  return s;
}
}  // namespace

msg::Prescription to_idl(const rx::PrescriptionVersion& v) {
  msg::Prescription p;
  p.device_id(v.device_id);
  p.prescription_id(v.id);
  p.version(v.version);
  p.patient_id(v.patient_id);
  p.therapist_id(v.therapist_id);
  p.issued(stamp(v.issued_utc_ns));
  p.active(v.active);
  msg::SafetyLimits lim;
  for (std::size_t a = 0; a < 3; ++a) {
    lim.rom_si()[a].lower_si(v.plan.limits.rom_si[a].lower_si);
    lim.rom_si()[a].upper_si(v.plan.limits.rom_si[a].upper_si);
  }
  lim.max_angular_speed_rad_s(v.plan.limits.max_angular_speed_rad_s);
  lim.max_linear_speed_m_s(v.plan.limits.max_linear_speed_m_s);
  lim.max_force_N(v.plan.limits.max_force_N);
  lim.max_torque_Nm(v.plan.limits.max_torque_Nm);
  p.limits(lim);
  msg::Schedule s;
  s.sessions_per_day(v.plan.schedule.sessions_per_day);
  s.sessions_per_week(v.plan.schedule.sessions_per_week);
  s.start_utc_ns(v.plan.schedule.start_utc_ns);
  s.end_utc_ns(v.plan.schedule.end_utc_ns);
  p.session_schedule(s);
  for (const rx::Block& b : v.plan.blocks) {
    msg::ExerciseBlock m;
    m.mode(static_cast<msg::ExerciseMode>(b.mode));
    m.trajectory(static_cast<msg::TrajectoryKind>(b.trajectory));
    m.adl_task(static_cast<msg::AdlTask>(b.adl_task));
    m.path_size_m(b.path_size_m);
    m.path_speed_m_s(b.path_speed_m_s);
    m.rotation_amplitude_rad(b.rotation_amplitude_rad);
    m.rotation_speed_rad_s(b.rotation_speed_rad_s);
    m.spring_stiffness_N_m(b.spring_stiffness_N_m);
    m.spring_stiffness_Nm_rad(b.spring_stiffness_Nm_rad);
    m.admittance_mass_kg(b.admittance_mass_kg);
    m.admittance_damping_Ns_m(b.admittance_damping_Ns_m);
    m.admittance_stiffness_N_m(b.admittance_stiffness_N_m);
    m.admittance_inertia_kgm2(b.admittance_inertia_kgm2);
    m.admittance_damping_Nms_rad(b.admittance_damping_Nms_rad);
    m.admittance_stiffness_Nm_rad(b.admittance_stiffness_Nm_rad);
    m.assist_gain(b.assist_gain);
    m.assist_deadband_si(b.assist_deadband_si);
    m.repetitions(b.repetitions);
    m.duration_s(b.duration_s);
    m.rest_s(b.rest_s);
    p.blocks().push_back(m);
  }
  p.notes(v.plan.notes);
  p.language(v.language);  // checked (contract::language_tag_problem, <= 35) when the patient record took it
  return p;
}

Result<rx::Plan> plan_from_idl(const msg::Prescription& p, rx::DeviceModel model) {
  rx::Plan plan;
  plan.model = model;
  for (std::size_t a = 0; a < 3; ++a)
    plan.limits.rom_si[a] = {p.limits().rom_si()[a].lower_si(), p.limits().rom_si()[a].upper_si()};
  plan.limits.max_angular_speed_rad_s = p.limits().max_angular_speed_rad_s();
  plan.limits.max_linear_speed_m_s = p.limits().max_linear_speed_m_s();
  plan.limits.max_force_N = p.limits().max_force_N();
  plan.limits.max_torque_Nm = p.limits().max_torque_Nm();
  plan.schedule = {p.session_schedule().sessions_per_day(), p.session_schedule().sessions_per_week(),
                   p.session_schedule().start_utc_ns(), p.session_schedule().end_utc_ns()};
  for (const auto& m : p.blocks()) {
    if (m.mode() > msg::EXERCISE_MODE_PROTECTIVE_STOP || m.trajectory() > msg::TRAJECTORY_ADL_PROFILE ||
        m.adl_task() > msg::ADL_SCREWDRIVER)
      return error("prescription " + text(p.prescription_id()) + " has a block with an unknown enumeration value");
    rx::Block b;
    b.mode = static_cast<rx::Mode>(m.mode());
    b.trajectory = static_cast<rx::Trajectory>(m.trajectory());
    b.adl_task = static_cast<rx::AdlTask>(m.adl_task());
    b.path_size_m = m.path_size_m();
    b.path_speed_m_s = m.path_speed_m_s();
    b.rotation_amplitude_rad = m.rotation_amplitude_rad();
    b.rotation_speed_rad_s = m.rotation_speed_rad_s();
    b.spring_stiffness_N_m = m.spring_stiffness_N_m();
    b.spring_stiffness_Nm_rad = m.spring_stiffness_Nm_rad();
    b.admittance_mass_kg = m.admittance_mass_kg();
    b.admittance_damping_Ns_m = m.admittance_damping_Ns_m();
    b.admittance_stiffness_N_m = m.admittance_stiffness_N_m();
    b.admittance_inertia_kgm2 = m.admittance_inertia_kgm2();
    b.admittance_damping_Nms_rad = m.admittance_damping_Nms_rad();
    b.admittance_stiffness_Nm_rad = m.admittance_stiffness_Nm_rad();
    b.assist_gain = m.assist_gain();
    b.assist_deadband_si = m.assist_deadband_si();
    b.repetitions = m.repetitions();
    b.duration_s = m.duration_s();
    b.rest_s = m.rest_s();
    plan.blocks.push_back(b);
  }
  plan.notes = text(p.notes());
  return plan;
}

rx::DeviceInfoUpdate from_idl(const msg::DeviceInfo& m, std::int64_t received_utc_ns) {
  rx::DeviceInfoUpdate u;
  u.id = text(m.device_id());
  u.model = m.model() <= msg::DEVICE_MODEL_ULRR ? static_cast<rx::DeviceModel>(m.model()) : rx::DeviceModel::kUnknown;
  u.serial = text(m.serial());
  rx::DeviceReport& r = u.report;
  r.software_version = text(m.software_version());
  r.hardware_backend = text(m.hardware_backend());
  r.spindle_geometry_rad = {m.spindle().alpha1_rad(), m.spindle().alpha2_rad(), m.spindle().gamma1_rad(),
                            m.spindle().gamma2_rad()};
  r.ulrr_geometry_m = {m.ulrr().l1_m(), m.ulrr().l2_m(), m.ulrr().l3_m(), m.ulrr().l4_m(), m.ulrr().lift_min_m(),
                       m.ulrr().lift_max_m()};
  for (std::size_t i = 0; i < 3; ++i) {
    const auto& j = m.joint_limits()[i];
    r.joint_limits[i].position_si = {j.position_si().lower_si(), j.position_si().upper_si()};
    r.joint_limits[i].max_velocity_si = j.max_velocity_si();
    r.joint_limits[i].max_effort_si = j.max_effort_si();
  }
  r.max_handle_force_N = m.max_handle_force_N();
  r.max_handle_torque_Nm = m.max_handle_torque_Nm();
  r.control_rate_hz = m.control_rate_hz();
  r.state_rate_hz = m.state_rate_hz();
  r.calibration_version = m.calibration_version();
  r.started_utc_ns = m.started().utc_ns();
  u.received_utc_ns = received_utc_ns;
  return u;
}

LiveState from_idl(const msg::DeviceStatus& m, std::int64_t received_utc_ns) {
  LiveState s;
  s.received_utc_ns = received_utc_ns;
  s.sequence = m.state_sequence_number();
  s.mode = static_cast<std::int32_t>(m.mode());
  s.safety = static_cast<std::int32_t>(m.safety());
  s.fault = static_cast<std::int32_t>(m.active_fault());
  s.session_id = text(m.session_id());
  s.block_index = m.block_index();
  s.repetition = m.repetition();
  return s;
}

Ack from_idl(const msg::PrescriptionAck& m) {
  Ack a;
  a.device_id = text(m.device_id());
  a.prescription_id = text(m.prescription_id());
  a.version = m.version();
  a.accepted = m.status() == msg::ACK_ACCEPTED;
  a.reason = text(m.reject_reason());
  a.t_utc_ns = m.timestamp().utc_ns();
  return a;
}

rx::SessionReport from_idl(const msg::SessionSummary& m, std::int64_t received_utc_ns) {
  rx::SessionReport r;
  r.session = {text(m.device_id()), text(m.session_id())};
  r.patient_id = text(m.patient_id());
  r.prescription_id = text(m.prescription_id());
  r.prescription_version = m.prescription_version();
  r.started_utc_ns = m.started().utc_ns();
  r.ended_utc_ns = m.ended().utc_ns();
  r.completed = m.completed();
  r.blocks_completed = m.blocks_completed();
  r.blocks_prescribed = m.blocks_prescribed();
  r.received_utc_ns = received_utc_ns;
  return r;
}

RecordingView from_idl(const msg::RecordingProgress& m) {
  RecordingView r;
  r.recorder_id = text(m.recorder_id());
  r.last_sequence = m.last_sequence();
  r.last_sample_utc_ns = m.last_sample().utc_ns();
  r.stored_utc_ns = m.stored().utc_ns();
  return r;
}

CalibrationProgressView from_idl(const msg::CalibrationProgress& m) {
  CalibrationProgressView v;
  v.request_id = text(m.request_id());
  v.phase = static_cast<contract::CalibrationPhase>(m.phase());
  v.seconds_captured = m.seconds_captured();
  v.seconds_needed = m.seconds_needed();
  v.excitation_running = m.excitation_running();
  v.device_samples = m.device_samples();
  v.mocap_samples = m.mocap_samples();
  return v;
}

CalibrationResultView from_idl(const msg::CalibrationResult& m) {
  CalibrationResultView r;
  r.request_id = text(m.request_id());
  r.version = m.calibration_version();
  r.status = static_cast<contract::CalibrationStatus>(m.status());
  r.message = text(m.message());
  for (std::size_t k = 0; k < 3; ++k) {
    r.offsets_si[k] = m.offsets_si()[k];
    r.offsets_stddev_si[k] = m.offsets_stddev_si()[k];
    r.rms_before_si[k] = m.rms_before_si()[k];
    r.rms_after_si[k] = m.rms_after_si()[k];
  }
  r.samples = m.samples();
  r.outliers = m.outliers();
  r.iterations = m.iterations();
  r.termination = text(m.termination());
  return r;
}

namespace {
msg::Stamp stamp_now() {
  msg::Stamp s;
  s.utc_ns(utc_ns());
  s.mono_ns(mono_ns());
  return s;
}
}  // namespace

msg::CalibrationRequest calibration_request_to_idl(const CalibrationOutgoing& o) {
  msg::CalibrationRequest q;
  q.device_id(o.device_id);
  q.request_id(o.request_id);
  q.timestamp(stamp_now());
  q.requested_by(o.requested_by.substr(0, 32));
  q.model(static_cast<msg::DeviceModel>(o.model));
  q.capture_duration_s(o.params.capture_duration_s);
  q.run_excitation(o.params.run_excitation);
  q.fit_time_offset(o.params.fit_time_offset);
  q.fit_geometry(false);
  return q;
}

msg::ExerciseCommand calibration_accept_to_idl(const CalibrationOutgoing& o) {
  msg::ExerciseCommand c;
  c.device_id(o.device_id);
  c.command_sequence(static_cast<unsigned long long>(utc_ns()));
  c.timestamp(stamp_now());
  c.kind(msg::COMMAND_ACCEPT_CALIBRATION);
  c.issuer(o.requested_by.substr(0, 32));
  c.calibration_version(o.version);
  return c;
}

}  // namespace rehab::clinic
