// The contract's C++ mirror of the IDL enumerations (idl/contract/enums.hpp,
// idl/contract/device.hpp) against the types fastddsgen generates: every
// enumerator, value for value, so that converting with a static_cast (the
// device service, the clinic's DDS link, the recorder) is exact. A change on
// either side without the other fails the build here.
#include "calibration.h"
#include "calibration_progress.h"
#include "common.h"
#include "idl/contract/device.hpp"
#include "idl/contract/enums.hpp"
#include "device.h"
#include "session.h"

namespace rehab {
namespace {

template <auto C, auto M>
inline constexpr bool kSame = static_cast<long long>(C) == static_cast<long long>(M);

using namespace contract;

static_assert(kSame<DeviceModel::kUnknown, msg::DEVICE_MODEL_UNKNOWN>);
static_assert(kSame<DeviceModel::kSpindle, msg::DEVICE_MODEL_SPINDLE>);
static_assert(kSame<DeviceModel::kUlrr, msg::DEVICE_MODEL_ULRR>);

static_assert(kSame<ExerciseMode::kIdle, msg::EXERCISE_MODE_IDLE>);
static_assert(kSame<ExerciseMode::kHold, msg::EXERCISE_MODE_HOLD>);
static_assert(kSame<ExerciseMode::kPassiveTrajectory, msg::EXERCISE_MODE_PASSIVE_TRAJECTORY>);
static_assert(kSame<ExerciseMode::kCooperativeSpring, msg::EXERCISE_MODE_COOPERATIVE_SPRING>);
static_assert(kSame<ExerciseMode::kAdmittance, msg::EXERCISE_MODE_ADMITTANCE>);
static_assert(kSame<ExerciseMode::kAssistAsNeeded, msg::EXERCISE_MODE_ASSIST_AS_NEEDED>);
static_assert(kSame<ExerciseMode::kRomAssessment, msg::EXERCISE_MODE_ROM_ASSESSMENT>);
static_assert(kSame<ExerciseMode::kProtectiveStop, msg::EXERCISE_MODE_PROTECTIVE_STOP>);
static_assert(kExerciseModeCount == msg::EXERCISE_MODE_PROTECTIVE_STOP + 1u);

static_assert(kSame<TrajectoryKind::kNone, msg::TRAJECTORY_NONE>);
static_assert(kSame<TrajectoryKind::kSquare, msg::TRAJECTORY_SQUARE>);
static_assert(kSame<TrajectoryKind::kCircle, msg::TRAJECTORY_CIRCLE>);
static_assert(kSame<TrajectoryKind::kArc, msg::TRAJECTORY_ARC>);
static_assert(kSame<TrajectoryKind::kEight, msg::TRAJECTORY_EIGHT>);
static_assert(kSame<TrajectoryKind::kCooperativeCircle, msg::TRAJECTORY_COOPERATIVE_CIRCLE>);
static_assert(kSame<TrajectoryKind::kAdlProfile, msg::TRAJECTORY_ADL_PROFILE>);
static_assert(kTrajectoryKindCount == msg::TRAJECTORY_ADL_PROFILE + 1u);

static_assert(kSame<AdlTask::kNone, msg::ADL_NONE>);
static_assert(kSame<AdlTask::kJar, msg::ADL_JAR>);
static_assert(kSame<AdlTask::kLadle, msg::ADL_LADLE>);
static_assert(kSame<AdlTask::kPitcher, msg::ADL_PITCHER>);
static_assert(kSame<AdlTask::kBook, msg::ADL_BOOK>);
static_assert(kSame<AdlTask::kCup, msg::ADL_CUP>);
static_assert(kSame<AdlTask::kScrewdriver, msg::ADL_SCREWDRIVER>);
static_assert(kAdlTaskCount == msg::ADL_SCREWDRIVER + 1u);

static_assert(kSame<SafetyStatus::kOk, msg::SAFETY_OK>);
static_assert(kSame<SafetyStatus::kWarning, msg::SAFETY_WARNING>);
static_assert(kSame<SafetyStatus::kProtectiveStop, msg::SAFETY_PROTECTIVE_STOP>);
static_assert(kSame<SafetyStatus::kEmergencyStop, msg::SAFETY_EMERGENCY_STOP>);
static_assert(kSame<SafetyStatus::kFault, msg::SAFETY_FAULT>);

static_assert(kSame<FaultCode::kNone, msg::FAULT_NONE>);
static_assert(kSame<FaultCode::kJointPositionLimit, msg::FAULT_JOINT_POSITION_LIMIT>);
static_assert(kSame<FaultCode::kRangeOfMotion, msg::FAULT_RANGE_OF_MOTION>);
static_assert(kSame<FaultCode::kJointVelocityLimit, msg::FAULT_JOINT_VELOCITY_LIMIT>);
static_assert(kSame<FaultCode::kJointTorqueLimit, msg::FAULT_JOINT_TORQUE_LIMIT>);
static_assert(kSame<FaultCode::kHandleForceLimit, msg::FAULT_HANDLE_FORCE_LIMIT>);
static_assert(kSame<FaultCode::kSpeedLimit, msg::FAULT_SPEED_LIMIT>);
static_assert(kSame<FaultCode::kSingularity, msg::FAULT_SINGULARITY>);
static_assert(kSame<FaultCode::kKinematicInconsistency, msg::FAULT_KINEMATIC_INCONSISTENCY>);
static_assert(kSame<FaultCode::kClinicLinkLost, msg::FAULT_CLINIC_LINK_LOST>);
static_assert(kSame<FaultCode::kCommandDeadlineMissed, msg::FAULT_COMMAND_DEADLINE_MISSED>);
static_assert(kSame<FaultCode::kLoopOverrunStreak, msg::FAULT_LOOP_OVERRUN_STREAK>);
static_assert(kSame<FaultCode::kEmergencyStop, msg::FAULT_EMERGENCY_STOP>);
static_assert(kSame<FaultCode::kProtectiveStopCommanded, msg::FAULT_PROTECTIVE_STOP_COMMANDED>);
static_assert(kSame<FaultCode::kDriveFault, msg::FAULT_DRIVE_FAULT>);
static_assert(kSame<FaultCode::kDriveHeartbeatLost, msg::FAULT_DRIVE_HEARTBEAT_LOST>);
static_assert(kSame<FaultCode::kDriveEmcy, msg::FAULT_DRIVE_EMCY>);
static_assert(kSame<FaultCode::kCanBusOff, msg::FAULT_CAN_BUS_OFF>);
static_assert(kSame<FaultCode::kSensorFault, msg::FAULT_SENSOR_FAULT>);
static_assert(kSame<FaultCode::kHardwareFault, msg::FAULT_HARDWARE_FAULT>);
static_assert(kFaultCodeCount == msg::FAULT_HARDWARE_FAULT + 1u);

static_assert(kSame<FaultSeverity::kInfo, msg::FAULT_SEVERITY_INFO>);
static_assert(kSame<FaultSeverity::kWarning, msg::FAULT_SEVERITY_WARNING>);
static_assert(kSame<FaultSeverity::kProtectiveStop, msg::FAULT_SEVERITY_PROTECTIVE_STOP>);
static_assert(kSame<FaultSeverity::kEmergencyStop, msg::FAULT_SEVERITY_EMERGENCY_STOP>);

static_assert(kSame<SessionEventKind::kStart, msg::SESSION_EVENT_START>);
static_assert(kSame<SessionEventKind::kBlockStart, msg::SESSION_EVENT_BLOCK_START>);
static_assert(kSame<SessionEventKind::kRepetition, msg::SESSION_EVENT_REPETITION>);
static_assert(kSame<SessionEventKind::kBlockEnd, msg::SESSION_EVENT_BLOCK_END>);
static_assert(kSame<SessionEventKind::kRestStart, msg::SESSION_EVENT_REST_START>);
static_assert(kSame<SessionEventKind::kRestEnd, msg::SESSION_EVENT_REST_END>);
static_assert(kSame<SessionEventKind::kPause, msg::SESSION_EVENT_PAUSE>);
static_assert(kSame<SessionEventKind::kResume, msg::SESSION_EVENT_RESUME>);
static_assert(kSame<SessionEventKind::kStop, msg::SESSION_EVENT_STOP>);
static_assert(kSame<SessionEventKind::kAbort, msg::SESSION_EVENT_ABORT>);
static_assert(kSessionEventKindCount == msg::SESSION_EVENT_ABORT + 1u);

static_assert(kSame<CommandKind::kNone, msg::COMMAND_NONE>);
static_assert(kSame<CommandKind::kStartSession, msg::COMMAND_START_SESSION>);
static_assert(kSame<CommandKind::kPause, msg::COMMAND_PAUSE>);
static_assert(kSame<CommandKind::kResume, msg::COMMAND_RESUME>);
static_assert(kSame<CommandKind::kStopSession, msg::COMMAND_STOP_SESSION>);
static_assert(kSame<CommandKind::kSetMode, msg::COMMAND_SET_MODE>);
static_assert(kSame<CommandKind::kProtectiveStop, msg::COMMAND_PROTECTIVE_STOP>);
static_assert(kSame<CommandKind::kEmergencyStop, msg::COMMAND_EMERGENCY_STOP>);
static_assert(kSame<CommandKind::kRearm, msg::COMMAND_REARM>);
static_assert(kSame<CommandKind::kAcceptCalibration, msg::COMMAND_ACCEPT_CALIBRATION>);
static_assert(kSame<CommandKind::kRollbackCalibration, msg::COMMAND_ROLLBACK_CALIBRATION>);
static_assert(kSame<CommandKind::kHeartbeat, msg::COMMAND_HEARTBEAT>);

static_assert(kSame<CalibrationStatus::kSucceeded, msg::CALIBRATION_SUCCEEDED>);
static_assert(kSame<CalibrationStatus::kFailed, msg::CALIBRATION_FAILED>);
static_assert(kSame<CalibrationStatus::kRefused, msg::CALIBRATION_REFUSED>);

static_assert(kSame<CalibrationPhase::kQueued, msg::CALIBRATION_PHASE_QUEUED>);
static_assert(kSame<CalibrationPhase::kPreparing, msg::CALIBRATION_PHASE_PREPARING>);
static_assert(kSame<CalibrationPhase::kCapturing, msg::CALIBRATION_PHASE_CAPTURING>);
static_assert(kSame<CalibrationPhase::kFitting, msg::CALIBRATION_PHASE_FITTING>);
static_assert(kSame<CalibrationPhase::kDone, msg::CALIBRATION_PHASE_DONE>);
static_assert(kCalibrationPhaseCount == msg::CALIBRATION_PHASE_DONE + 1u);

}  // namespace
}  // namespace rehab
