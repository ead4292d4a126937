#pragma once
// rehab::prescription: the clinic's domain (patients, therapists, devices,
// prescriptions, sessions, audit), free of DDS and SQL.
//
// Units: SI inside (m, rad, s, N, Nm, kg); plan files and displays use mm,
// deg, N/mm ... (plan.hpp converts at the edge). Times are UTC nanoseconds
// since the Unix epoch (_utc_ns).
// Per-axis arrays follow idl/common.idl: SPINDLE task axes are rotations
// about base X, base Y and the handle axis Z' (rad); ULRR task axes are the
// handle position x, y (horizontal plane) and the lift height z (m).
//
// The device model, the exercise modes, trajectories and ADL tasks are the
// contract's (idl/contract/device.hpp, idl/contract/enums.hpp): the values of the IDL
// enums, so the DDS conversion is a cast (checked in idl/contract_check.cpp).
// Thread safety: plain values.
#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "idl/contract/device.hpp"
#include "idl/contract/enums.hpp"
#include "idl/contract/ids.hpp"

namespace rehab::prescription {

using contract::AdlTask;
using contract::DeviceModel;
using Mode = contract::ExerciseMode;
using Trajectory = contract::TrajectoryKind;

// Names used in plan files, the API and the consoles ("spindle", "ulrr";
// "passive_trajectory", ...; "square", ..., "coop_circle", "adl_profile";
// "jar", ...). parse_* return nullopt for an unknown name.
std::string_view to_string(DeviceModel m) noexcept;
std::string_view to_string(Mode m) noexcept;
std::string_view to_string(Trajectory t) noexcept;
std::string_view to_string(AdlTask t) noexcept;
std::optional<DeviceModel> parse_device_model(std::string_view s) noexcept;
std::optional<Mode> parse_mode(std::string_view s) noexcept;  // prescribable modes only
std::optional<Trajectory> parse_trajectory(std::string_view s) noexcept;
std::optional<AdlTask> parse_adl_task(std::string_view s) noexcept;

struct AxisRange {
  double lower_si = 0.0;  // rad or m
  double upper_si = 0.0;
  friend bool operator==(const AxisRange&, const AxisRange&) = default;
};

// One block of an exercise plan (msg::ExerciseBlock). Only the parameters of
// its mode and device model are meaningful; the others are zero.
struct Block {
  Mode mode = Mode::kIdle;
  Trajectory trajectory = Trajectory::kNone;
  AdlTask adl_task = AdlTask::kNone;
  double path_size_m = 0.0;             // ULRR: square side, circle diameter, eight length, arc radius
  double path_speed_m_s = 0.0;          // ULRR: speed along the path
  double rotation_amplitude_rad = 0.0;  // SPINDLE: peak rotation of the ADL profile
  double rotation_speed_rad_s = 0.0;    // SPINDLE: peak angular speed of the profile
  double spring_stiffness_N_m = 0.0;    // ULRR cooperative spring F = K x
  double spring_stiffness_Nm_rad = 0.0;  // SPINDLE analogue
  double admittance_mass_kg = 0.0;      // ULRR: M a + B v + K x = F
  double admittance_damping_Ns_m = 0.0;
  double admittance_stiffness_N_m = 0.0;
  double admittance_inertia_kgm2 = 0.0;  // SPINDLE
  double admittance_damping_Nms_rad = 0.0;
  double admittance_stiffness_Nm_rad = 0.0;
  double assist_gain = 0.0;         // 0..1
  double assist_deadband_si = 0.0;  // m (ULRR) or rad (SPINDLE)
  std::uint32_t repetitions = 0;    // 0: duration_s applies
  double duration_s = 0.0;          // 0: repetitions apply
  double rest_s = 0.0;
  friend bool operator==(const Block&, const Block&) = default;
};

// Per-patient limits (msg::SafetyLimits). The device enforces the tighter of
// these and its own. Quantities that do not apply to the model are zero:
// ULRR: max_angular_speed_rad_s and max_torque_Nm; SPINDLE: max_linear_speed_m_s.
struct SafetyLimits {
  std::array<AxisRange, 3> rom_si{};
  double max_angular_speed_rad_s = 0.0;
  double max_linear_speed_m_s = 0.0;
  double max_force_N = 0.0;
  double max_torque_Nm = 0.0;
  friend bool operator==(const SafetyLimits&, const SafetyLimits&) = default;
};

struct Schedule {
  std::uint32_t sessions_per_day = 0;
  std::uint32_t sessions_per_week = 0;
  std::int64_t start_utc_ns = 0;  // first day of the plan (00:00 UTC)
  std::int64_t end_utc_ns = 0;    // 0: open-ended; else the end of the last day (exclusive)
  friend bool operator==(const Schedule&, const Schedule&) = default;
};

// A validated plan in SI units, ready to be stored and sent.
struct Plan {
  DeviceModel model = DeviceModel::kUnknown;
  SafetyLimits limits;
  Schedule schedule;
  std::vector<Block> blocks;
  std::string notes;  // at most 512 bytes (msg::Prescription::notes)
  friend bool operator==(const Plan&, const Plan&) = default;
};

// ---------------------------------------------------------------- people

enum class Role : std::int32_t { kTherapist = 0, kAdmin = 1 };  // admin also manages therapists
std::string_view to_string(Role r) noexcept;
std::optional<Role> parse_role(std::string_view s) noexcept;

struct Therapist {
  std::string id;  // login name
  std::string name;
  Role role = Role::kTherapist;
  bool active = true;  // inactive therapists cannot log in
  std::int64_t created_utc_ns = 0;
  std::int64_t updated_utc_ns = 0;
  std::int64_t revision = 0;  // +1 per change (optimistic versioning)
};

// A patient is known to the platform by a pseudonymous id; nothing in this
// record should identify the person (alias: e.g. "left hemiparesis, ward 3").
// Who treats the patient: the responsible therapist and the care team
// (clinic/service/core.hpp has the access rule built on them).
struct Patient {
  std::string id;
  std::string alias;
  std::string therapist_id;  // responsible therapist, may be empty
  std::int64_t created_utc_ns = 0;
  std::int64_t updated_utc_ns = 0;
  std::int64_t revision = 0;
  std::vector<std::string> care_team;  // further treating therapists' ids, sorted, no duplicates
  // IANA time zone of the patient's home ("Australia/Brisbane"); "" uses the
  // clinic's. The patient's calendar days (adherence, sessions_per_day and
  // sessions_per_week) and the dates shown about them are in this zone.
  std::string time_zone;
  // BCP 47 tag of the language the patient's page at home speaks ("ar",
  // "zh-Hans"; contract::language_tag_problem); "" leaves it to the device's
  // display (its --language, else English). Sent with every prescription.
  std::string language;
};

// Identifying details, optional, stored apart from the pseudonymous record
// and returned only on explicit request (each read is audited).
struct PatientIdentity {
  std::string full_name;
  std::string birth_date;  // YYYY-MM-DD
  std::string record_number;
  std::string contact;
  std::int64_t updated_utc_ns = 0;
};

// ---------------------------------------------------------------- devices

struct JointLimit {
  AxisRange position_si;  // rad or m
  double max_velocity_si = 0.0;
  double max_effort_si = 0.0;
};

// What a device reported in its DeviceInfo (msg::DeviceInfo), SI.
struct DeviceReport {
  std::string software_version;
  std::string hardware_backend;
  std::array<double, 4> spindle_geometry_rad{};  // alpha1, alpha2, gamma1, gamma2
  std::array<double, 6> ulrr_geometry_m{};       // l1, l2, l3, l4, lift_min, lift_max
  std::array<JointLimit, 3> joint_limits{};
  double max_handle_force_N = 0.0;
  double max_handle_torque_Nm = 0.0;
  double control_rate_hz = 0.0;
  double state_rate_hz = 0.0;
  std::uint32_t calibration_version = 0;  // 0: uncalibrated
  std::int64_t started_utc_ns = 0;
};

struct Device {
  std::string id;
  DeviceModel model = DeviceModel::kUnknown;
  std::string serial;
  std::optional<DeviceReport> report;  // set once a DeviceInfo was received
  std::int64_t report_utc_ns = 0;      // when the last DeviceInfo was received
  std::int64_t last_seen_utc_ns = 0;   // last DeviceInfo or DeviceState (persisted every few seconds)
  std::string assigned_patient_id;     // empty: not assigned
  std::int64_t created_utc_ns = 0;
  std::int64_t updated_utc_ns = 0;
  std::int64_t revision = 0;
};

// ---------------------------------------------------------- prescriptions

// Delivery of one prescription version to its device.
enum class Delivery : std::int32_t {
  kPending = 0,     // stored, not yet written to DDS
  kPublished = 1,   // written to the prescription topic, no acknowledgement yet
  kAccepted = 2,    // the device acknowledged and applies it
  kRejected = 3,    // the device refused it (reason kept); the previous accepted version stays in force
  kSuperseded = 4,  // a later version was accepted (or issued before this one was ever accepted)
};
std::string_view to_string(Delivery d) noexcept;
std::optional<Delivery> parse_delivery(std::string_view s) noexcept;

// One immutable version of a prescription plus its (mutable) delivery state.
struct PrescriptionVersion {
  std::string id;  // prescription id, shared by its versions
  std::uint32_t version = 0;
  std::int64_t issue_seq = 0;  // global issue order (larger: issued later)
  std::string patient_id;
  std::string device_id;
  std::string therapist_id;  // who issued this version (or "local:<user>")
  std::int64_t issued_utc_ns = 0;
  bool active = true;  // false: this version revokes the prescription
  std::string revoke_reason;
  Plan plan;
  std::string source_format;  // "toml", "json" or "" (built by an API call)
  std::string source_text;    // the plan document as submitted
  // Delivery state.
  Delivery delivery = Delivery::kPending;
  std::string delivery_reason;  // the device's reject reason
  std::int64_t published_utc_ns = 0;
  std::int64_t acked_utc_ns = 0;
  // Not stored with the version: the patient's language as the clinic hands
  // the version to the DDS link (Deliveries fills it from the patient record,
  // so a changed language reaches the device with the version in force).
  std::string language;
};

// ----------------------------------------------------------- sessions, audit

// One exercise session as the recorder reported it to the clinic
// (msg::SessionSummary): what adherence counts.
struct SessionReport {
  contract::SessionIdentity session;
  std::string patient_id;
  std::string prescription_id;
  std::uint32_t prescription_version = 0;
  std::int64_t started_utc_ns = 0;
  std::int64_t ended_utc_ns = 0;
  bool completed = false;
  std::uint32_t blocks_completed = 0;
  std::uint32_t blocks_prescribed = 0;
  std::int64_t received_utc_ns = 0;
  friend bool operator==(const SessionReport&, const SessionReport&) = default;
};

struct AuditEntry {
  std::int64_t seq = 0;
  std::int64_t t_utc_ns = 0;
  std::string actor;  // "therapist:<id>", "local:<unix user>", "device:<id>", "system"
  std::string action;  // e.g. "patient.create", "prescription.issue", "login.failed"
  std::string entity_type;
  std::string entity_id;
  std::string detail;  // JSON object: what changed (never identifying details)
};

// A login session of a therapist. The store keeps only a hash of the token.
struct AuthSession {
  std::string token_hash;  // hex
  std::string therapist_id;
  std::int64_t created_utc_ns = 0;
  std::int64_t expires_utc_ns = 0;  // absolute expiry
  std::int64_t last_used_utc_ns = 0;
  std::int64_t idle_timeout_ns = 0;  // expires when unused this long
};

}  // namespace rehab::prescription
