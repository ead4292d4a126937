#pragma once
// The C++ mirror of the IDL enumerations (idl/common.idl, idl/device.idl,
// idl/session.idl, idl/calibration.idl, idl/calibration_progress.idl): same order, same values, so that the device's real-time
// code and the clinic's validation never include DDS headers and a
// conversion to or from rehab::msg is a static_cast. idl/contract_check.cpp
// static_asserts every enumerator against the generated types.
// Names are the IDL's without their prefix (EXERCISE_MODE_ADMITTANCE:
// ExerciseMode::kAdmittance). Plain values; thread-safe.
#include <cstddef>
#include <cstdint>

namespace rehab::contract {

// msg::ExerciseMode. Prescriptions use the five exercise modes; idle, hold
// and protective stop are device states, never prescribed.
enum class ExerciseMode : std::int32_t {
  kIdle = 0,
  kHold = 1,
  kPassiveTrajectory = 2,  // the device moves the patient along a path
  kCooperativeSpring = 3,  // F = K x
  kAdmittance = 4,         // M a + B v + K x = F, ADL object presets
  kAssistAsNeeded = 5,     // assistance only when the patient falls behind
  kRomAssessment = 6,      // free motion, extremes recorded
  kProtectiveStop = 7,     // decelerating to / holding after a safety stop
};
inline constexpr std::size_t kExerciseModeCount = 8;

// msg::TrajectoryKind.
enum class TrajectoryKind : std::int32_t {
  kNone = 0,
  kSquare = 1,             // ULRR section 4.1
  kCircle = 2,
  kArc = 3,
  kEight = 4,
  kCooperativeCircle = 5,
  kAdlProfile = 6,         // SPINDLE rotation profile of an ADL task
};
inline constexpr std::size_t kTrajectoryKindCount = 7;

// msg::AdlTask: the six ADL tasks of the SPINDLE paper.
enum class AdlTask : std::int32_t { kNone = 0, kJar, kLadle, kPitcher, kBook, kCup, kScrewdriver };
inline constexpr std::size_t kAdlTaskCount = 7;

// msg::SafetyStatus.
enum class SafetyStatus : std::int32_t { kOk = 0, kWarning, kProtectiveStop, kEmergencyStop, kFault };

// msg::FaultCode: named faults, in the manner of libfranka's reflexes.
enum class FaultCode : std::int32_t {
  kNone = 0,
  kJointPositionLimit,       // device range of a joint
  kRangeOfMotion,            // patient range of motion from the prescription
  kJointVelocityLimit,
  kJointTorqueLimit,
  kHandleForceLimit,         // force or torque at the handle
  kSpeedLimit,               // task-space speed from the prescription
  kSingularity,              // condition number beyond the margin
  kKinematicInconsistency,   // encoders disagree with the model (FK residual / failure)
  kClinicLinkLost,           // clinic heartbeat past its deadline
  kCommandDeadlineMissed,    // command stream past its deadline
  kLoopOverrunStreak,        // consecutive control-loop overruns
  kEmergencyStop,            // commanded emergency stop
  kProtectiveStopCommanded,  // commanded protective stop (patient's Stop button)
  kDriveFault,               // CiA 402 drive reports fault
  kDriveHeartbeatLost,       // CiA 301 heartbeat consumer timeout
  kDriveEmcy,                // CiA 301 emergency message
  kCanBusOff,
  kSensorFault,              // force/torque sensor or encoder failure
  kHardwareFault,            // any other backend failure
};
inline constexpr std::size_t kFaultCodeCount = static_cast<std::size_t>(FaultCode::kHardwareFault) + 1;

// msg::FaultSeverity.
enum class FaultSeverity : std::int32_t { kInfo = 0, kWarning, kProtectiveStop, kEmergencyStop };

// msg::SessionEventKind.
enum class SessionEventKind : std::int32_t {
  kStart = 0,
  kBlockStart,
  kRepetition,  // one repetition of the block completed
  kBlockEnd,
  kRestStart,
  kRestEnd,
  kPause,
  kResume,
  kStop,        // completed or stopped by the user
  kAbort,       // ended by a fault
};
inline constexpr std::size_t kSessionEventKindCount = 10;

// msg::CommandKind.
enum class CommandKind : std::int32_t {
  kNone = 0,
  kStartSession,
  kPause,
  kResume,
  kStopSession,
  kSetMode,
  kProtectiveStop,
  kEmergencyStop,
  kRearm,
  kAcceptCalibration,
  kRollbackCalibration,
  kHeartbeat,
};

// msg::CalibrationStatus: the outcome of a calibration's fit.
enum class CalibrationStatus : std::int32_t {
  kSucceeded = 0,
  kFailed,   // solver failure or bad data
  kRefused,  // parameters not identifiable from the data
};

// msg::CalibrationPhase: what the calibration service is doing with a request.
enum class CalibrationPhase : std::int32_t {
  kQueued = 0,  // another request is served first
  kPreparing,   // waiting for the device's DeviceInfo
  kCapturing,   // recording device state and motion capture
  kFitting,
  kDone,        // the result is published
};
inline constexpr std::size_t kCalibrationPhaseCount = 5;

}  // namespace rehab::contract
