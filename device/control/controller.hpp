#pragma once
// DeviceController: the body of the real-time loop of one robot.
//
// Each cycle (cycle(), called by RtLoop):
//   1. hardware read(); encoder offsets applied (theta = theta_encoder + delta);
//      wrench tared; task state through the kinematics;
//   2. safety supervisor on the measured state (a new fault switches to the
//      stop generator at once);
//   3. requests from the non-RT side (commands, prescriptions, calibration);
//   4. session sequencing (blocks, repetitions, rests) and the active mode;
//   5. joint command: servo to the mode's reference and/or task force
//      through J_task^T, feed-forward, bumpless blending after a switch;
//   6. supervisor on the command (torque limit), saturation, write();
//   7. state sample / fault / session records to the non-RT side (SPSC).
// No allocation, lock, log or blocking call anywhere in cycle().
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
//   protective_stop  joint-space deceleration to rest within the configured
//               deceleration, then hold (emergency stop: then torque-free
//               except braked axes); after position-type faults a slow retreat
//               into the allowed range so that the cause can clear.
// Switches re-initialise the reference from the current state and blend the
// torque from the old to the new mode over blend_s (no step); a protective
// stop switches immediately.
#include <array>
#include <atomic>
#include <cstdint>
#include <memory>

#include "device/control/rt_loop.hpp"
#include "device/control/safety.hpp"
#include "device/control/task_space.hpp"
#include "device/control/types.hpp"
#include "device/core/spsc_queue.hpp"
#include "device/hardware/config_reader.hpp"
#include "device/hardware/system.hpp"

namespace rehab::control {

struct ControlConfig {
  DeviceModel model = DeviceModel::kSpindle;
  double rate_hz = 1000.0;
  double state_rate_hz = 100.0;
  hardware::CommandMode command_mode = hardware::CommandMode::kEffort;
  // Joint servo (joint units).
  Axes kp{}, kd{};
  // Feed-forward: Coulomb / viscous friction on the reference velocity,
  // constant gravity load, per joint (the identified model).
  Axes coulomb_ff{}, viscous_ff{}, gravity_ff{};
  std::array<bool, 3> brake{};   // axes held in idle / after an emergency stop
  double transparency_coulomb_fraction = 0.5;  // friction compensation in transparent modes
  double blend_s = 0.25;
  // Task-space motion limits for approaches and retreats.
  double approach_speed_si = 0.3;   // rad/s or m/s
  double approach_accel_si = 1.0;
  double retreat_speed_si = 0.1;
  double rom_margin_si = 0.02;      // references stay this far inside the ROM
  // Decelerations of the protective stop per joint.
  Axes stop_decel_si{};
  double hold_decel_si = 3.0;       // comfortable stop when entering hold
  // Assist-as-needed task impedance.
  Axes assist_kp{}, assist_kd{};
  // Defaults of the modes when a block leaves them at 0.
  Axes spring_stiffness{};          // Nm/rad (SPINDLE) or N/m (ULRR: 0.02 N/mm = 20 N/m)
  AdmittanceParams admittance{};    // ULRR default object (SPINDLE: ADL presets)
  double force_filter_hz = 20.0;    // spring / admittance input filter
  // Spring mode: the reference approaches anchor + f / K with this lag,
  // speed and acceleration (task units).
  double spring_lag_s = 0.05;
  double spring_max_speed_si = 1.0;
  double spring_max_accel_si = 10.0;
  double tare_s = 0.2;              // F/T bias averaged at start-up, hand off the handle
  SafetyConfig safety{};
};

// Defaults from the hardware's description (limits) and the device model.
ControlConfig default_control_config(DeviceModel m, const hardware::HardwareInfo& info);
// [control] and [safety] of the configuration file over the defaults.
Result<ControlConfig> read_control_config(DeviceModel m, const hardware::HardwareInfo& info,
                                          hardware::ConfigFile& file);

// The queues and atomics between the RT controller and the service.
struct ControllerLink {
  SpscQueue<ControlRequest> requests{64};
  SpscQueue<StateSample> state{8192};
  SpscQueue<FaultRecord> faults{512};
  SpscQueue<SessionRecord> sessions{512};
  SpscQueue<CommandAck> acks{128};
  SpscQueue<const Plan*> retired{128};
  std::atomic<std::int64_t> last_heartbeat_ns{0};  // CLOCK_MONOTONIC of the last clinic Heartbeat
  std::atomic<std::int64_t> last_command_ns{0};    // of the last ExerciseCommand for this device
  std::atomic<bool> shutdown_requested{false};
  std::atomic<bool> publish_state{true};           // benchmarks: state samples off
};

class DeviceController final : private FaultSink {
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
    offsets_ = offsets;
    calibration_version_ = version;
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
  const TaskState& task_state() const noexcept { return ts_; }
  const Axes& theta() const noexcept { return theta_; }
  const Axes& theta_dot() const noexcept { return theta_dot_; }
  const Axes& task_reference() const noexcept { return q_ref_; }
  bool has_task_reference() const noexcept { return has_task_ref_; }
  // What the patient display shows (task coordinates): the guide in the
  // cooperative modes, else the reference, else the measured pose.
  const Axes& displayed_target() const noexcept { return has_guide_ ? guide_ : has_task_ref_ ? q_ref_ : ts_.q; }
  const Axes& effort_command() const noexcept { return tau_out_; }
  const hardware::Wrench& wrench() const noexcept { return wrench_; }
  const Axes& task_force() const noexcept { return f_task_; }          // measured, task axes
  const Axes& task_force_command() const noexcept { return task_force_cmd_; }  // assistance
  bool in_session() const noexcept { return session_ != 0; }
  bool paused() const noexcept { return paused_; }
  bool resting() const noexcept { return resting_; }
  std::uint32_t block_index() const noexcept { return block_; }
  std::uint32_t repetition() const noexcept { return reps_; }
  Axes tracking_md() const noexcept;
  Axes tracking_rmsd() const noexcept;
  const Axes& rom_min() const noexcept { return rom_min_; }
  const Axes& rom_max() const noexcept { return rom_max_; }
  std::uint64_t cycles() const noexcept { return cycle_; }
  // Time of the first cycle at rest (all |theta_dot| below the threshold)
  // after the last protective stop began, and when it began (mono ns).
  std::int64_t stop_started_ns() const noexcept { return stop_started_ns_; }
  std::int64_t stop_rest_ns() const noexcept { return stop_rest_ns_; }
  const Plan* prescription() const noexcept { return prescription_; }
  const ControlConfig& config() const noexcept { return cfg_; }
  bool tared() const noexcept { return tared_; }
  std::uint64_t state_sequence() const noexcept { return state_seq_; }
  std::uint64_t commands_refused() const noexcept { return commands_refused_; }

 private:
  void emit(const FaultRecord& r) noexcept override;
  void handle_request(const ControlRequest& r) noexcept;
  void handle_command(const ControlRequest& r) noexcept;
  void ack(const ControlRequest& r, bool ok, CommandAck::Reason why, FaultCode f = FaultCode::kNone) noexcept;
  void session_event(SessionEventKind k, FaultCode cause = FaultCode::kNone) noexcept;
  void retire(const Plan* p) noexcept;

  // Modes.
  void enter_mode(Mode m, const PreparedBlock* block, bool blend) noexcept;
  void enter_stop(bool emergency) noexcept;
  void start_block(std::uint32_t index) noexcept;
  void finish_block() noexcept;
  void update_session(double dt) noexcept;
  void update_mode(double dt) noexcept;
  void mode_reference_passive(double dt) noexcept;
  void update_guide(double dt) noexcept;
  // The block's reference: SPINDLE's ADL profile (about home) at t_run_s,
  // or the ULRR path at t_path_s (x and y only; z is left as given). False
  // when the block has neither. Shared by the passive modes and the guide.
  bool sample_block_reference(const PreparedBlock& b, double t_run_s, double t_path_s, Axes& q,
                              Axes& qd) const noexcept;
  void mode_spring(double dt) noexcept;
  void mode_admittance(double dt) noexcept;
  void mode_assist(double dt) noexcept;
  void mode_stop(double dt) noexcept;
  void mode_hold(double dt) noexcept;
  void count_excursion() noexcept;
  bool reference_to_joints(const Axes& q, const Axes& qd) noexcept;
  void limit_joint_rate(Axes& q, Axes& qd, double dt) noexcept;
  Axes clamp_rom(const Axes& q) const noexcept;
  void compute_effort(double dt) noexcept;
  void publish(const CycleInfo& ci, std::int64_t utc) noexcept;
  SafetyInputs safety_inputs(std::int64_t now) const noexcept;
  bool is_exercise(Mode m) const noexcept;
  Axes measured_task_force() const noexcept;

  hardware::HardwareSystem& hw_;
  std::unique_ptr<TaskModel> model_;
  ControlConfig cfg_;
  ControllerLink& link_;
  SafetySupervisor sup_;
  double dt_ = 1e-3;
  std::uint32_t state_decimation_ = 10;

  // Measured.
  Axes offsets_{};
  std::uint32_t calibration_version_ = 0;
  Axes theta_{}, theta_dot_{}, effort_meas_{};
  TaskState ts_{};
  bool fk_ok_ = true;
  double fk_value_ = 0.0;
  hardware::Wrench wrench_raw_{}, wrench_{};
  hardware::Wrench bias_{};
  double tare_acc_s_ = 0.0;
  std::uint64_t tare_n_ = 0;
  bool tared_ = false;
  Axes f_task_{}, f_filt_{};
  bool hw_ok_ = true;
  hardware::HardwareFault hw_fault_{};
  std::int64_t now_ns_ = 0;
  std::uint32_t overrun_streak_ = 0;

  // Mode state.
  Mode mode_ = Mode::kIdle;
  const PreparedBlock* block_spec_ = nullptr;
  double t_mode_ = 0.0;
  int phase_ = 0;  // mode-specific phase (approach / run / ...)
  double t_phase_ = 0.0;
  QuinticMove move_{};
  bool servo_ = false;
  std::array<bool, 3> servo_axis_{};
  Axes theta_ref_{}, theta_dot_ref_{};
  Axes q_ref_{}, qd_ref_{};
  bool has_task_ref_ = false;
  // Cooperative modes (spring, admittance) with an ADL task or a path: the
  // motion the patient is shown and asked to imitate (task coordinates). The
  // reference above is then the device's own compliant response.
  Axes guide_{};
  Axes guide_start_{};  // pose at the mode's start: the guide blends from it into the task
  bool has_guide_ = false;
  bool track_metrics_ = false;
  Axes task_force_cmd_{};
  Axes anchor_{};
  Axes adm_x_{}, adm_v_{};
  std::array<std::array<double, 4>, 3> adm_phi_{};   // ZOH: [x v] <- Phi [x v] + Gamma u
  std::array<std::array<double, 2>, 3> adm_gamma_{};
  AdmittanceParams adm_{};
  Axes spring_k_{};
  Axes q_ref_prev_{};
  // Stop generator (joint space).
  Axes stop_theta0_{}, stop_v0_{};
  double stop_T_ = 0.0;
  bool stop_emergency_ = false;
  bool stop_retreat_ = false;
  std::int64_t stop_started_ns_ = 0;
  std::int64_t stop_rest_ns_ = 0;
  Axes hold_theta_{};
  // Joint history for retreats after a singularity (0.5 s).
  static constexpr std::size_t kHistory = 512;
  std::array<Axes, kHistory> history_{};
  std::size_t history_head_ = 0;
  // Output.
  Axes tau_out_{}, tau_demand_{};
  Axes blend_offset_{};
  double blend_t_ = 1e9;
  bool blend_pending_ = false;

  // Session.
  const Plan* prescription_ = nullptr;  // the accepted prescription (owned by the service)
  const Plan* adhoc_ = nullptr;         // SET_MODE's one-block plan
  const Plan* running_plan_ = nullptr;
  std::uint64_t session_ = 0;
  std::uint32_t block_ = 0;
  std::uint32_t reps_ = 0;
  double t_block_ = 0.0;
  double t_rep_ = 0.0;
  double t_run_ = 0.0;  // time in the block's run phase (after the approach)
  bool resting_ = false;
  double t_rest_ = 0.0;
  bool paused_ = false;
  bool block_active_ = false;
  // Excursion counter (free modes) and laps (cooperative circle).
  bool excursion_high_ = false;
  double lap_angle_ = 0.0, lap_prev_ = 0.0;
  bool lap_init_ = false;
  // Metrics since block start.
  Axes md_sum_{}, ms_sum_{};
  std::uint64_t metric_n_ = 0;
  Axes rom_min_{}, rom_max_{};
  bool rom_init_ = false;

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
