#pragma once
// One CiA 402 drive on a Master: configures it (mode, interpolation period,
// PDO mapping through SDO) and, every cycle, decodes its TPDOs and encodes
// the controlword and targets into its RPDOs.
//
// PDO layout (fixed per configured mode; see docs/canopen.md):
//   RPDO1 (every SYNC): 0x6040 controlword + cyclic target
//         (IP 0x60C1:01 | PP 0x607A | CST 0x6071)
//   RPDO2 (on change):  0x6060 mode of operation [+ 0x607A for IP/CST, for PP moves]
// CSP, whose set-point needs a velocity beside it:
//   RPDO1 (every SYNC): 0x607A target position + 0x60B1 velocity offset (the
//         drive's velocity feed-forward: the controller's velocity, not the
//         slope of the integer set-points, which jumps by a count per period)
//   RPDO2 (on change):  0x6040 controlword + 0x6060 mode of operation
//   TPDO1 (every SYNC): 0x6041 statusword + 0x6064 position + 0x6077 torque
//   TPDO2 (every n-th): 0x606C velocity + 0x6061 mode display
//
// Power handling: enable() walks the state machine one command per cycle
// towards operation enabled; disable() goes to switch on disabled;
// quick_stop() requests quick stop; any fault (drive fault state, EMCY,
// heartbeat loss, missing TPDOs, node reboot, bus-off) is latched, the axis
// stops requesting power, and only fault_reset() + enable() re-arm it.
// A rebooted node (boot-up after configure()) has lost its configuration:
// fault_reset() then re-configures it on the cycle path (the SDO writes of
// configure(), one per cycle, then NMT start and its first TPDO1) before
// the latch clears.
// Targets are clamped to the position limits and slew-limited to
// max_velocity; entering operation enabled starts from the actual position.
//
// Cycle path (read/write/commands/getters): no allocation, no locks.
// Call read() after Master::read() and write() before Master::write().
#include <cstdint>

#include "device/canopen/cia402.hpp"
#include "device/canopen/drive_config.hpp"
#include "device/canopen/emcy.hpp"
#include "device/canopen/master.hpp"
#include "device/canopen/sdo_script.hpp"

namespace rehab::canopen {

enum class AxisFaultKind : std::uint8_t {
  none,
  drive_fault,     // drive in fault reaction active / fault
  emcy,            // the drive reported an emergency
  heartbeat_lost,  // node silent beyond its consumer time
  node_rebooted,   // boot-up after configuration: the node lost its settings
  pdo_timeout,     // no TPDO1 for 10 SYNCs while started
  bus_off,         // our CAN controller is bus-off
};
[[nodiscard]] std::string_view to_string(AxisFaultKind k) noexcept;

struct AxisFault {
  AxisFaultKind kind = AxisFaultKind::none;
  std::uint16_t emcy_code = 0;   // last EMCY code (if any)
  EmcyClass emcy_class = EmcyClass::error_reset;
  std::int64_t time_ns = 0;
  explicit operator bool() const noexcept { return kind != AxisFaultKind::none; }
};

// How the last fault_reset() ended (for the error text when a re-arm fails).
enum class ResetOutcome : std::uint8_t {
  none,                   // no reset asked for yet
  in_progress,            // pulse running: bit 7 low until the drive reports fault, then high
  cleared,                // the drive left fault and withdrew its EMCY: the latch is cleared
  refused_node_silent,    // not tried: heartbeat lost
  refused_node_rebooted,  // not tried: the node needs configure() first
  refused_bus_off,        // not tried: our controller is bus-off
  drive_stayed_in_fault,  // the drive saw the rising edge and stayed in fault: its cause persists
  fault_reaction_timeout, // the drive never finished its fault reaction (transition 14)
  emcy_not_withdrawn,     // no fault state (left), but no error-reset EMCY 0x0000 either
  reconfigure_failed,     // re-configuring the rebooted node failed (reconfigure_error())
};
[[nodiscard]] std::string_view to_string(ResetOutcome r) noexcept;

class Cia402Axis {
 public:
  // `cfg` must pass validate(cfg); add_to() and configure() check it again.
  Cia402Axis(Master& master, DriveConfig cfg);

  // ---- set-up --------------------------------------------------------------
  [[nodiscard]] NodeConfig node_config() const;  // PDO layout and heartbeat for Master::add_node
  [[nodiscard]] Status add_to_master();          // master.add_node(node_config())
  // SDO writes (mode, 0x60C2, 0x605A, 0x6076, 0x6065, 0x6081/0x6083), then Master::configure.
  [[nodiscard]] Status configure();
  // Those writes, in order (built by add_to_master(); empty before).
  [[nodiscard]] const SdoScript& configuration_script() const noexcept { return script_; }

  // ---- cycle path ------------------------------------------------------------
  void read(std::int64_t now_ns) noexcept;
  void write(std::int64_t now_ns) noexcept;

  void enable() noexcept;
  void disable() noexcept;
  void quick_stop() noexcept;
  // Clears a latched fault whose cause is gone and pulses fault reset on the drive.
  // Asynchronous: the pulse runs in write(); resetting() is true until it
  // ends, then last_reset() tells why a fault is still latched. Works while
  // the drive is still in fault reaction, or when its EMCY arrived before the
  // statusword that shows the fault (the EMCY is sent at once, the
  // statusword with the next SYNC): bit 7 stays low until the drive reports
  // fault, so the drive sees a rising edge in fault.
  // A rebooted node that is heard again is re-configured instead (bounded:
  // each SDO write by the client's timeout, the first TPDO1 by 100 cycles).
  void fault_reset() noexcept;
  // Why the last re-configuration failed: the SDO abort (or timeout) and the write.
  [[nodiscard]] std::error_code reconfigure_error() const noexcept { return runner_.result(); }
  [[nodiscard]] const SdoWrite* reconfigure_failed_write() const noexcept {
    return runner_.result() && runner_.failed_at() < script_.size() ? &script_[runner_.failed_at()] : nullptr;
  }
  // The node rebooted since configure(): it lost its mapping and must be configured again.
  [[nodiscard]] bool needs_configuration() const noexcept;
  // Position target [rad | m] for IP / CSP (clamped, slew-limited) and the
  // velocity there [rad/s | m/s] (CSP: the velocity offset 0x60B1, clamped
  // to max_velocity; the slew-limited step's velocity while the position is limited).
  void set_position_target(double joint, double velocity = 0.0) noexcept;
  // Effort target [Nm | N] for CST (clamped to max_effort).
  void set_effort_target(double effort) noexcept;
  // Profile-position move (e.g. homing) at homing_velocity; switches to mode 1.
  void move_to(double joint) noexcept;
  // Switch the mode of operation at run time (0x6060 via RPDO2).
  void set_mode(cia402::Mode m) noexcept;

  [[nodiscard]] cia402::State state() const noexcept { return state_; }
  [[nodiscard]] bool operation_enabled() const noexcept { return state_ == cia402::State::operation_enabled; }
  [[nodiscard]] std::uint16_t statusword() const noexcept { return statusword_; }
  [[nodiscard]] std::uint16_t controlword() const noexcept { return controlword_; }
  [[nodiscard]] cia402::Mode mode() const noexcept { return mode_; }
  [[nodiscard]] std::int8_t mode_display() const noexcept { return mode_display_; }
  [[nodiscard]] double position() const noexcept { return position_; }  // rad | m, sampled at a SYNC
  // Position [rad | m] at `now_ns`, predicted from the last TPDO1 sample and
  // the drive's velocity actual. A synchronous TPDO1 is sampled at the SYNC
  // that triggers it (the previous write()), and read one cycle later: the
  // prediction covers the time since that SYNC (at most 4 SYNC periods).
  [[nodiscard]] double position_at(std::int64_t now_ns) const noexcept;
  [[nodiscard]] double velocity() const noexcept { return velocity_; }  // rad/s | m/s
  [[nodiscard]] double effort() const noexcept { return effort_; }      // Nm | N
  [[nodiscard]] std::int32_t position_counts() const noexcept { return position_counts_; }
  [[nodiscard]] bool target_reached() const noexcept { return (statusword_ & cia402::sw::target_reached) != 0; }
  [[nodiscard]] const AxisFault& fault() const noexcept { return fault_; }
  // fault_reset() accepted and in progress (the latched fault is kept until the drive has left fault).
  [[nodiscard]] bool resetting() const noexcept { return resetting_; }
  [[nodiscard]] ResetOutcome last_reset() const noexcept { return last_reset_; }
  [[nodiscard]] std::uint64_t limited_targets() const noexcept { return limited_; }  // clamped or slew-limited
  [[nodiscard]] bool has_feedback() const noexcept { return feedback_; }  // at least one TPDO1 decoded
  [[nodiscard]] const DriveConfig& config() const noexcept { return cfg_; }
  [[nodiscard]] const Scaling& scaling() const noexcept { return scale_; }
  [[nodiscard]] Scaling& scaling() noexcept { return scale_; }

 private:
  void latch(AxisFaultKind k, std::int64_t now_ns) noexcept;
  [[nodiscard]] bool position_mode() const noexcept;

  void step_reconfigure(std::int64_t now_ns) noexcept;

  Master& master_;
  DriveConfig cfg_;
  SdoScript script_;  // configure()'s writes (set-up)
  // Re-configuration of a rebooted node on the cycle path.
  enum class Reconf : std::uint8_t { idle, sdo, wait_feedback };
  Reconf reconf_ = Reconf::idle;
  SdoScriptRunner runner_;
  std::uint32_t reconf_boot_count_ = 0;
  std::uint64_t reconf_tpdo1_ = 0;
  int reconf_cycles_ = 0;
  static constexpr int kReconfFeedbackCycles = 100;
  Scaling scale_;
  // RPDO2 carries 0x607A after the mode (IP and CST configurations).
  bool rpdo2_has_target_ = false;
  // CSP configuration: RPDO1 = target position + velocity offset, RPDO2 = controlword + mode.
  bool csp_layout_ = false;

  // Feedback.
  cia402::State state_ = cia402::State::not_ready_to_switch_on;
  std::uint16_t statusword_ = 0;
  std::int32_t position_counts_ = 0;
  double position_ = 0, velocity_ = 0, effort_ = 0;
  std::int8_t mode_display_ = 0;
  bool feedback_ = false;
  std::uint64_t last_tpdo1_count_ = 0;
  std::uint64_t last_tpdo1_sync_ = 0;  // master SYNC count when TPDO1 last arrived
  std::int64_t sync_ns_ = -1;          // time of the last SYNC (the write() before it)
  std::int64_t sample_ns_ = -1;        // when the last decoded TPDO1 was sampled (its SYNC)
  static constexpr std::uint64_t kMaxSyncsWithoutTpdo = 10;
  std::uint32_t configured_boot_count_ = 0;
  std::uint32_t seen_boot_count_ = 0;

  // Requests.
  bool want_enable_ = false;
  bool want_quick_stop_ = false;
  // Fault reset pulse (controlword bit 7), run by write().
  enum class ResetPhase : std::uint8_t {
    idle,
    wait_fault,  // bit 7 low until the drive reports fault (it may still be in fault reaction, or its
                 // statusword may lag its EMCY by a SYNC)
    edge,        // bit 7 high until the drive leaves fault
    wait_clear,  // the drive left fault: bit 7 low, waiting for its error-reset EMCY
  };
  // Bounds of the phases, in cycles (write() calls).
  static constexpr int kResetLagCycles = 10;    // statusword / EMCY arriving a few SYNCs late
  static constexpr int kResetEdgeCycles = 100;  // a drive answers a reset edge within a few cycles
  [[nodiscard]] int fault_reaction_cycles() const noexcept;  // 2 s of fault reaction at most
  bool resetting_ = false;  // fault_reset() in progress
  ResetPhase reset_phase_ = ResetPhase::idle;
  int reset_cycles_ = 0;  // cycles in the current phase
  ResetOutcome last_reset_ = ResetOutcome::none;
  cia402::Mode mode_;
  double target_ = 0;           // requested position [joint units]
  double velocity_target_ = 0;  // the velocity there [joint units / s]
  double commanded_ = 0;        // slew-limited position actually sent
  double effort_target_ = 0;
  double pp_target_ = 0;
  int pp_phase_ = 0;            // profile set-point handshake: 0 idle, 1 bit 4 low, 2 bit 4 high
  std::uint16_t controlword_ = 0;
  AxisFault fault_;
  std::uint64_t limited_ = 0;
};

}  // namespace rehab::canopen
