#pragma once
// Values exchanged between the real-time controller and the non-real-time
// (DDS) side of the device service. The enums are the contract's C++ mirror
// of the IDL enums (idl/contract/enums.hpp, checked by idl/contract_check.cpp),
// so the RT code never includes DDS headers. Everything crossing a queue is trivially
// copyable; a Plan is built and freed off the RT thread and only read there.
#include <array>
#include <cstdint>
#include <memory>
#include <vector>

#include "idl/contract/enums.hpp"
#include "device/control/adl_profiles.hpp"
#include "device/hardware/types.hpp"
#include "device/kinematics/trajectory.hpp"

namespace rehab::control {

using hardware::FaultCode;

using Mode = contract::ExerciseMode;
std::string_view to_string(Mode m) noexcept;

using contract::CommandKind;
using contract::FaultSeverity;
using contract::SafetyStatus;
using contract::SessionEventKind;
using contract::TrajectoryKind;

struct AxisRange {
  double lower_si = 0.0;
  double upper_si = 0.0;
  bool set() const noexcept { return upper_si > lower_si; }
};

// Patient limits of a prescription (0 / empty range: not limited by it).
struct SafetyLimits {
  std::array<AxisRange, 3> rom{};     // task axes (SPINDLE rad, ULRR m)
  double max_angular_speed_rad_s = 0.0;
  double max_linear_speed_m_s = 0.0;
  double max_force_N = 0.0;
  double max_torque_Nm = 0.0;
};

// One exercise block (msg::ExerciseBlock).
struct BlockSpec {
  Mode mode = Mode::kHold;
  TrajectoryKind trajectory = TrajectoryKind::kNone;
  AdlTask adl_task = AdlTask::kNone;
  double path_size_m = 0.0;
  double path_speed_m_s = 0.0;
  double rotation_amplitude_rad = 0.0;
  double rotation_speed_rad_s = 0.0;
  double spring_stiffness_N_m = 0.0;
  double spring_stiffness_Nm_rad = 0.0;
  double admittance_mass_kg = 0.0;
  double admittance_damping_Ns_m = 0.0;
  double admittance_stiffness_N_m = 0.0;
  double admittance_inertia_kgm2 = 0.0;
  double admittance_damping_Nms_rad = 0.0;
  double admittance_stiffness_Nm_rad = 0.0;
  double assist_gain = 0.0;
  double assist_deadband_si = 0.0;
  std::uint32_t repetitions = 0;
  double duration_s = 0.0;
  double rest_s = 0.0;
};

// A block made ready for the RT thread (all allocation done).
struct PreparedBlock {
  BlockSpec spec;
  // Reference of one repetition: SPINDLE an ADL profile, ULRR a path (owned by the Plan).
  const kin::Trajectory* path = nullptr;
  AdlProfile adl{};
  double repetition_s = 0.0;    // duration of one reference repetition (0: none)
  AdmittanceParams admittance{};
  Axes spring_stiffness{};      // per task axis (Nm/rad or N/m)
  double expected_excursion_si = 0.0;  // for repetition counting in free modes
};

// Immutable once handed to the RT thread; freed by its owner after the RT
// thread retires it (ControllerOutputs::retired_plans).
struct Plan {
  std::uint64_t id = 0;
  std::vector<PreparedBlock> blocks;
  SafetyLimits limits{};
  std::vector<std::unique_ptr<kin::Trajectory>> storage;
};

// Non-RT -> RT.
struct ControlRequest {
  enum class Kind : std::uint8_t {
    kCommand,         // an ExerciseCommand (plan != null for SET_MODE: a one-block plan)
    kSetPrescription, // a new accepted prescription: plan with its limits and blocks
    kCalibration,     // apply encoder offsets (accepted or rolled back)
  };
  Kind kind = Kind::kCommand;
  CommandKind command = CommandKind::kNone;
  std::uint64_t command_sequence = 0;
  std::uint64_t session_number = 0;  // START_SESSION: the service's number for the session id
  const Plan* plan = nullptr;
  Axes offsets{};                    // kCalibration
  std::uint32_t calibration_version = 0;
};

// RT -> non-RT: one per published state sample.
struct StateSample {
  std::uint64_t sequence_number = 0;
  std::uint64_t cycle = 0;
  std::int64_t stamp_mono_ns = 0;
  std::int64_t stamp_utc_ns = 0;
  Axes joint_position_si{};
  Axes joint_velocity_si{};
  Axes joint_effort_si{};
  Axes joint_reference_si{};
  double pose_x = 0.0, pose_y = 0.0, pose_phi_rad = 0.0;
  std::array<double, 4> orientation_wxyz{1.0, 0.0, 0.0, 0.0};
  Axes angular_velocity_rad_s{};
  Axes position_m{};
  Axes linear_velocity_m_s{};
  Axes reference_task_si{};
  Axes task_si{};  // task coordinates (both devices), for displays
  std::array<double, 3> force_N{};
  std::array<double, 3> torque_Nm{};
  Mode mode = Mode::kIdle;
  SafetyStatus safety = SafetyStatus::kOk;
  FaultCode active_fault = FaultCode::kNone;
  std::uint64_t session_number = 0;  // 0: no session
  std::uint32_t block_index = 0;
  std::uint32_t repetition = 0;
  Axes tracking_md_si{};
  Axes tracking_rmsd_si{};
  double condition_number = 1.0;
  double fk_residual = 0.0;
  std::uint64_t loop_overruns = 0;
  std::int64_t loop_period_error_ns = 0;
  std::int64_t pushed_mono_ns = 0;  // CLOCK_MONOTONIC when the control thread queued it (not on the wire)
  bool in_rest = false;
  bool paused = false;
};

// RT -> non-RT: one per fault transition.
struct FaultRecord {
  std::uint64_t fault_sequence = 0;
  std::int64_t stamp_mono_ns = 0;
  std::int64_t stamp_utc_ns = 0;
  FaultCode code = FaultCode::kNone;
  FaultSeverity severity = FaultSeverity::kProtectiveStop;
  bool active = true;
  std::uint32_t axis = hardware::kNoAxis;
  double measured_si = 0.0;
  double limit_si = 0.0;
  std::uint32_t detail = 0;
};

// RT -> non-RT: one session event (msg::SessionEvent without its ids: the
// service names the session from its device id and session_number).
struct SessionEventRecord {
  std::uint64_t event_sequence = 0;
  std::int64_t stamp_mono_ns = 0;
  std::int64_t stamp_utc_ns = 0;
  SessionEventKind kind = SessionEventKind::kStart;
  std::uint64_t session_number = 0;
  std::uint64_t plan_id = 0;
  std::uint32_t block_index = 0;
  std::uint32_t repetition = 0;
  Mode mode = Mode::kIdle;
  std::uint64_t state_sequence_number = 0;
  FaultCode cause = FaultCode::kNone;  // ABORT / PAUSE by a fault
  // BLOCK_END: extremes per task axis during the block (ROM assessment).
  Axes range_min{};
  Axes range_max{};
  Axes tracking_md_si{};               // BLOCK_END: MD / RMSD of the block
  Axes tracking_rmsd_si{};
};

// RT -> non-RT: what happened to a command (accepted, or refused and why).
struct CommandAck {
  std::uint64_t command_sequence = 0;
  CommandKind command = CommandKind::kNone;
  bool accepted = false;
  enum class Reason : std::uint8_t {
    kNone,
    kNotArmed,          // a stop is active: re-arm first
    kCauseStillPresent, // re-arm refused: a fault's cause has not cleared
    kNoPrescription,    // START_SESSION without an accepted prescription
    kNoSession,         // PAUSE / RESUME / STOP without a session
    kBusy,              // calibration change refused while moving
    kBadRequest,
  } reason = Reason::kNone;
  FaultCode blocking_fault = FaultCode::kNone;
};

// A refusal's reason in words ("a stop is active: re-arm first"), for the
// device's notice and logs. Static strings; thread-safe.
std::string_view to_string(CommandAck::Reason r) noexcept;

}  // namespace rehab::control
