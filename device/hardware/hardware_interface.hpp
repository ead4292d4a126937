#pragma once
// Hardware abstraction of a RehabLink robot, in the manner of ros2_control.
//
// A backend ("sim", "canopen", ...) provides up to three small components:
//   ActuatorInterface          joint commands (position / velocity / effort)
//   JointSensorInterface       joint position / velocity / effort
//   ForceTorqueSensorInterface handle wrench (optional: a robot may have none)
// Each is a Component with a lifecycle
//
//     Unconfigured --configure--> Inactive --activate--> Active
//          ^                      |  ^                     |
//          +-------cleanup--------+  +-----deactivate------+
//     Inactive/Active --error--> Error --recover--> Inactive
//     any --shutdown--> Finalized
//
// and two real-time calls, read(time, period) and write(time, period): the
// only calls the control loop makes. read() refreshes the component's typed
// state buffer (joint_state(), wrench()); write() sends the typed command
// buffer (command()) that the controller filled in between.
//
// Real-time contract for implementers: read() and write() must not allocate,
// lock a mutex that a non-real-time thread may hold, log, or block; they are
// bounded in time and noexcept. A failure is returned as a HardwareFault
// value (the supervisor turns it into a protective stop and a FaultEvent).
// Lifecycle transitions are not real-time: they may allocate, block, do SDO
// transfers, etc. They are called from one thread and never while read() or
// write() of the same component is in progress (HardwareSystem enforces
// this by calling both from the control thread, or with the loop stopped).
//
// Time: `time` is CLOCK_MONOTONIC since its epoch (rehab::mono_ns()) at the
// cycle's scheduled wake-up; `period` is the nominal control period.
#include <chrono>
#include <cstdint>
#include <string>

#include "device/core/result.hpp"
#include "device/hardware/config_reader.hpp"
#include "device/hardware/types.hpp"

namespace rehab::hardware {

using Duration = std::chrono::nanoseconds;
using TimePoint = std::chrono::nanoseconds;  // CLOCK_MONOTONIC since its epoch

// Result of read()/write(): nothing, or the fault.
using HwResult = Expected<void, HardwareFault>;

enum class LifecycleState : std::uint8_t { kUnconfigured, kInactive, kActive, kError, kFinalized };
std::string_view to_string(LifecycleState s) noexcept;

// What every backend receives at configure() time.
struct HardwareConfig {
  DeviceModel model = DeviceModel::kUnknown;
  std::string device_id;      // e.g. "spindle-01"
  Duration period{1'000'000};  // control period (1 kHz default)
  // TOML configuration file of the device ("" = embedded defaults). Each
  // backend reads its own table: [sim], [canopen], ...
  std::string config_file;
  std::string state_dir;      // writable directory for persistent state ("" = none)
  std::uint64_t seed = 1;     // for backends with randomness (simulation noise)
  // The parsed configuration file when the owner has one open (may be null:
  // then a backend opens config_file itself or uses its defaults). Backends
  // read their own sections from it; the owner reports unknown keys after
  // configure() (ConfigFile::finish), so a typo in [canopen] is an error.
  ConfigFile* config = nullptr;
};

// What a configured backend reports about itself (for DeviceInfo, limits).
struct HardwareInfo {
  std::string backend;        // "sim", "canopen"
  std::string serial;         // hardware serial, or "" if unknown
  std::array<JointInfo, kAxes> joints{};
  std::uint32_t command_modes = 0;  // bit set of mode_bit(CommandMode)
  bool has_ft_sensor = false;
  bool wrench_tared = false;        // true: wrench() already has its bias removed
  double max_handle_force_N = 0.0;  // sensor / device range (0: unknown)
  double max_handle_torque_Nm = 0.0;
};

// Lifecycle shared by all components. Transitions are non-virtual and check
// the current state; implementers override the on_*() hooks. A hook that
// fails leaves the component in its previous state, except that on_error and
// on_recover failures leave it in Error.
class Component {
 public:
  virtual ~Component() = default;
  Component() = default;
  Component(const Component&) = delete;
  Component& operator=(const Component&) = delete;

  LifecycleState lifecycle_state() const noexcept { return state_; }

  Status configure(const HardwareConfig& cfg);  // Unconfigured -> Inactive
  Status cleanup();                             // Inactive -> Unconfigured
  Status activate();                            // Inactive -> Active
  Status deactivate();                          // Active -> Inactive
  // Inactive/Active -> Error: the owner saw a fatal fault from read/write.
  // on_error() should make the hardware safe (disable drives).
  Status error(const HardwareFault& fault);
  Status recover();                             // Error -> Inactive (e.g. CiA 402 fault reset)
  void shutdown() noexcept;                     // any -> Finalized (best effort)

  // Real-time: see the contract above.
  virtual HwResult read(TimePoint time, Duration period) noexcept = 0;
  virtual HwResult write(TimePoint time, Duration period) noexcept = 0;

  // After configure(): adds what this component knows to `info` (limits,
  // resolutions, modes, serial). Not real-time.
  virtual void describe(HardwareInfo& info) const { (void)info; }

 protected:
  virtual Status on_configure(const HardwareConfig& cfg) = 0;
  virtual Status on_cleanup() { return {}; }
  virtual Status on_activate() { return {}; }
  virtual Status on_deactivate() { return {}; }
  virtual Status on_error(const HardwareFault&) { return {}; }
  virtual Status on_recover() { return {}; }
  virtual void on_shutdown() noexcept {}

 private:
  Status transition(LifecycleState to, Status result);
  LifecycleState state_ = LifecycleState::kUnconfigured;
};

// Drives / motors. The controller fills command() between read() and
// write(); write() applies it. A mode not in supported_modes() is a fault
// (kHardwareFault), never silently ignored. write() in a state other than
// Active must leave the drives torque-free.
class ActuatorInterface : public Component {
 public:
  JointCommand& command() noexcept { return command_; }
  const JointCommand& command() const noexcept { return command_; }
  virtual std::uint32_t supported_modes() const noexcept = 0;
  // Default read: actuators with no status to poll.
  HwResult read(TimePoint, Duration) noexcept override { return {}; }
  // Real-time (never blocks): on the operator's re-arm, clear the latched
  // drive faults whose cause is gone (CiA 402: fault reset). true: every
  // latched fault is cleared or being reset, and read()/write() stop
  // reporting it (the drives power up again on the next commands); false:
  // nothing to reset here, or a cause persists. Default: false.
  virtual bool reset_faults() noexcept { return false; }

 protected:
  JointCommand command_{};
};

// A condition of the sensors' link that does not stop motion but that an
// operator should see, e.g. a CAN bus in error-passive.
struct LinkNotice {
  std::uint64_t sequence = 0;  // increases whenever the condition changes; 0: none so far
  bool present = false;        // the condition holds (false: back to normal)
  std::string text;            // what it is and what it means
};

// Encoders and drive current. read() refreshes joint_state().
class JointSensorInterface : public Component {
 public:
  const JointState& joint_state() const noexcept { return state_buf_; }
  // Stamp of the sample in joint_state() (CLOCK_MONOTONIC ns).
  std::int64_t stamp_mono_ns() const noexcept { return stamp_mono_ns_; }
  HwResult write(TimePoint, Duration) noexcept override { return {}; }
  // The link's latest notice. Any thread, not real-time (may allocate);
  // a new sequence means a new condition. Default: none.
  virtual LinkNotice link_notice() const { return {}; }

 protected:
  JointState state_buf_{};
  std::int64_t stamp_mono_ns_ = 0;
};

// Six-axis force/torque sensor at the handle (SPINDLE: ATI Mini45 planned;
// ULRR: the handle's force sensor). read() refreshes wrench().
class ForceTorqueSensorInterface : public Component {
 public:
  const Wrench& wrench() const noexcept { return wrench_; }
  std::int64_t stamp_mono_ns() const noexcept { return stamp_mono_ns_; }
  HwResult write(TimePoint, Duration) noexcept override { return {}; }

 protected:
  Wrench wrench_{};
  std::int64_t stamp_mono_ns_ = 0;
};

}  // namespace rehab::hardware
