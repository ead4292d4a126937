#pragma once
// DeviceController: the body of the real-time loop of one robot, composed
// of stages (each in its own file):
//
//   sensing    SensingStage (sensing.hpp): hardware read(), encoder offsets
//              (theta = theta_encoder + delta), forward kinematics, F/T tare,
//              task force and its filter;
//   safety     SafetySupervisor (safety.hpp) on the measured state: a new
//              fault switches to the stop generator at once;
//   requests   commands, prescriptions and calibration from the non-RT side;
//   session    SessionSequencer (session.hpp): blocks, repetitions, rests,
//              pause / resume, end and abort, block metrics;
//   mode       the active ExerciseMode (modes/, one file per mode, built by
//              the registry modes/registry.hpp) turns the sensed state into a
//              Setpoint (setpoint.hpp);
//   output     OutputStage (output.hpp): servo and feed-forward, task force
//              through J_task^T, bumpless blending after a switch, the stop
//              generator (stop_generator.hpp), saturation; the supervisor on
//              the command (torque limit), then write();
//   publish    state sample / fault / session records to the non-RT side (SPSC);
//              a state sample also wakes the publisher thread (WakeSignal).
// No allocation, lock, log or blocking call anywhere in cycle(); the only
// system call is that wake-up (a non-blocking futex wake, made only while
// the publisher thread sleeps).
//
// Modes (ExerciseMode):
//   idle        torque-free (axes with a holding brake, e.g. the ULRR lift, held)
//   hold        holds the pose reached by a smooth deceleration
//   passive     approach, then the block's reference (ULRR path / SPINDLE ADL
//               profile) tracked by the joint servo; MD and RMSD online
//   spring      q_ref = anchor + f / K (ULRR eq. 13), anchor set so q_ref
//               starts at the current pose; tracked by the servo
//   admittance  M qdd + B qd + K (q - q_eq) = f integrated exactly (ZOH) from
//               the current state; tracked by the servo; ROM as virtual walls
//   assist      transparent, plus an assisting task force only when the
//               patient lags the reference by more than the deadband, scaled
//               by the gain
//   rom         transparent (friction compensated); extremes per axis recorded
//   protective_stop  the output stage's stop generator: joint-space
//               deceleration to rest within the configured deceleration, then
//               hold (emergency stop: then torque-free except braked axes);
//               after position-type faults a slow retreat into the allowed
//               range so that the cause can clear.
// Switches re-initialise the reference from the current state and blend the
// torque from the old to the new mode over blend_s (no step); a protective
// stop switches immediately.
#include <array>
#include <atomic>
#include <cstdint>
#include <memory>

#include "device/control/control_config.hpp"
#include "device/control/modes/exercise_mode.hpp"
#include "device/control/modes/registry.hpp"
#include "device/control/output.hpp"
#include "device/control/rt_loop.hpp"
#include "device/control/safety.hpp"
#include "device/control/sensing.hpp"
#include "device/control/session.hpp"
#include "device/control/setpoint.hpp"
#include "device/control/task_space.hpp"
#include "device/control/types.hpp"
#include "device/control/values.hpp"
#include "device/core/spsc_queue.hpp"
#include "device/core/wake_signal.hpp"
#include "device/hardware/config_reader.hpp"
#include "device/hardware/system.hpp"

namespace rehab::control {

// The queues and atomics between the RT controller and the service.
struct ControllerLink {
  SpscQueue<ControlRequest> requests{64};
  SpscQueue<StateSample> state{8192};
  SpscQueue<FaultRecord> faults{512};
  SpscQueue<SessionEventRecord> sessions{512};
  SpscQueue<CommandAck> acks{128};
  SpscQueue<const Plan*> retired{128};
  std::atomic<std::int64_t> last_heartbeat_ns{0};  // CLOCK_MONOTONIC of the last clinic Heartbeat
  std::atomic<std::int64_t> last_command_ns{0};    // of the last ExerciseCommand for this device
  std::atomic<bool> shutdown_requested{false};
  std::atomic<bool> publish_state{true};           // benchmarks: state samples off
  // Notified after each state sample pushed (RT-safe): the publisher thread
  // writes it at once instead of at its next polling pass.
  WakeSignal state_ready;
};

class DeviceController final : private FaultSink, private SessionHost {
 public:
  DeviceController(hardware::HardwareSystem& hw, std::unique_ptr<TaskModel> model, const ControlConfig& cfg,
                   ControllerLink& link);
  ~DeviceController();

  // The calibration in force at start-up (what the service persisted):
  // offsets added to the encoder readings (rad; m for the ULRR lift). Set-up,
  // not real-time: call before prepare(), so that the first reading, the
  // kinematics and every reference already use it (no first cycles on the
  // uncalibrated angles, then a shift).
  void set_startup_calibration(const Axes& offsets, std::uint32_t version) noexcept {
    sensing_.set_offsets(JointPositions(offsets), version);
  }
  // Set-up, not real-time: configures and activates the hardware if needed,
  // reads it once, synchronises the kinematics (cold FK). Call before the
  // first cycle().
  Status prepare();
  // The RT cycle. Returns false when a requested shutdown has completed.
  bool cycle(const CycleInfo& ci) noexcept;

  // ---- for tests and tools (same thread as cycle(), or with it stopped)
  Mode mode() const noexcept { return mode_; }
  SafetyStatus safety_status() const noexcept { return sup_.status(); }
  const SafetySupervisor& supervisor() const noexcept { return sup_; }
  const SensedState& sensed() const noexcept { return sensing_.state(); }
  const Setpoint& setpoint() const noexcept { return sp_; }
  const SessionSequencer& sequencer() const noexcept { return seq_; }
  const TaskState& task_state() const noexcept { return sensing_.state().task; }
  const Axes& theta() const noexcept { return sensing_.state().theta.axes(); }
  const Axes& theta_dot() const noexcept { return sensing_.state().theta_dot.axes(); }
  const Axes& task_reference() const noexcept { return sp_.q_ref.axes(); }
  bool has_task_reference() const noexcept { return sp_.has_task_ref; }
  // What the patient display shows (task coordinates): the guide in the
  // cooperative modes, else the reference, else the measured pose.
  const Axes& displayed_target() const noexcept { return sp_.displayed_target(sensing_.state()).axes(); }
  const Axes& effort_command() const noexcept { return output_.command().axes(); }
  const hardware::Wrench& wrench() const noexcept { return sensing_.state().wrench; }
  const Axes& task_force() const noexcept { return sensing_.state().force.axes(); }  // measured, task axes
  const Axes& task_force_command() const noexcept { return sp_.force.axes(); }      // assistance
  bool in_session() const noexcept { return seq_.in_session(); }
  bool paused() const noexcept { return seq_.paused(); }
  bool resting() const noexcept { return seq_.resting(); }
  std::uint32_t block_index() const noexcept { return seq_.block_index(); }
  std::uint32_t repetition() const noexcept { return seq_.repetition(); }
  Axes tracking_md() const noexcept { return seq_.metrics().md().axes(); }
  Axes tracking_rmsd() const noexcept { return seq_.metrics().rmsd().axes(); }
  const Axes& rom_min() const noexcept { return seq_.metrics().range_min().axes(); }
  const Axes& rom_max() const noexcept { return seq_.metrics().range_max().axes(); }
  std::uint64_t cycles() const noexcept { return cycle_; }
  // Time of the first cycle at rest (all |theta_dot| below the threshold)
  // after the last protective stop began, and when it began (mono ns).
  std::int64_t stop_started_ns() const noexcept { return output_.stop().started_ns(); }
  std::int64_t stop_rest_ns() const noexcept { return output_.stop().rest_ns(); }
  const Plan* prescription() const noexcept { return seq_.prescription(); }
  const ControlConfig& config() const noexcept { return cfg_; }
  bool tared() const noexcept { return sensing_.state().tared; }
  std::uint64_t state_sequence() const noexcept { return state_seq_; }
  std::uint64_t commands_refused() const noexcept { return commands_refused_; }

 private:
  // FaultSink
  void emit(const FaultRecord& r) noexcept override;
  // SessionHost: mode switches of the sequencer are ignored while a stop is latched.
  void enter_mode(Mode m, const PreparedBlock* block) noexcept override;
  void emit_session_event(SessionEventRecord& r) noexcept override;
  void retire_plan(const Plan* p) noexcept override;

  void handle_request(const ControlRequest& r) noexcept;
  void handle_command(const ControlRequest& r) noexcept;
  void apply_calibration(const ControlRequest& r) noexcept;
  void ack(const ControlRequest& r, CommandAck::Reason why, FaultCode f = FaultCode::kNone) noexcept;
  void switch_mode(Mode m, const PreparedBlock* block, bool blend) noexcept;
  void enter_stop(bool emergency) noexcept;
  void update_mode(double dt) noexcept;
  void shutdown_step() noexcept;
  void publish(const CycleInfo& ci, std::int64_t utc) noexcept;
  SafetyInputs safety_inputs(std::int64_t now) const noexcept;

  hardware::HardwareSystem& hw_;
  std::unique_ptr<TaskModel> model_;
  ControlConfig cfg_;
  ControllerLink& link_;
  SafetySupervisor sup_;
  double dt_ = 1e-3;
  std::uint32_t state_decimation_ = 10;

  // Stages, in the order of a cycle.
  SensingStage sensing_;
  MotionLimits limits_;
  ModeContext ctx_;        // what the modes see (references the stages)
  ModeTable modes_;        // every mode, built at set-up
  ExerciseMode* active_ = nullptr;  // null in the protective stop
  Mode mode_ = Mode::kIdle;
  bool exercise_ = false;  // mode_ is a patient exercise
  double t_mode_ = 0.0;    // since the last switch
  Setpoint sp_{};
  OutputStage output_;
  SessionSequencer seq_;

  bool hw_ok_ = true;
  hardware::HardwareFault hw_fault_{};
  std::int64_t now_ns_ = 0;
  std::uint32_t overrun_streak_ = 0;

  // Bookkeeping.
  std::uint64_t cycle_ = 0;
  std::uint64_t state_seq_ = 0;
  std::uint64_t session_seq_ = 0;
  std::uint64_t commands_refused_ = 0;
  std::uint64_t loop_overruns_ = 0;
  std::int64_t last_period_error_ns_ = 0;
  bool shutting_down_ = false;
  bool shutdown_done_ = false;
  double t_shutdown_ = 0.0;
};

}  // namespace rehab::control
