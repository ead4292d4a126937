#pragma once
// The "canopen" hardware backend: CiA 402 drives on a CAN bus (SocketCAN,
// or simulated drives on a virtual bus) behind the ros2_control-style
// interfaces of device/hardware.
//
//   hardware::Registry reg;
//   canopen::register_backend(reg, {.interface = "virtual",                  // --can-if virtual
//                                   .simulation = canopen::plant_drives()});  // plant_bus.hpp
//   auto sys = reg.create("canopen", cfg);
//
// This target does not contain the simulator: the "virtual" interface is a
// BusSimulation supplied by the caller (rehab::canopen_sim provides the
// simulated CiA 402 drives, rehab::canopen_plant the same drives moving the
// simulated robot), so a production build links no simulated node.
//
// Configuration: [canopen] in the device file (HardwareConfig::config):
//   bus_config = "deploy/canopen/ulrr.toml"  # "" (default): the built-in copy for the model
//   interface  = "virtual"                   # overrides [bus] interface of the bus file
// BackendOptions given at registration override both (the service's flags).
// The bus file's [[drive]] tables are joints 0, 1, 2 in that order.
//
// Components (sharing one CanopenBus):
//   joint sensors: configure() boots the nodes, writes their configuration
//     through SDO and starts them (NMT); read() runs Master::read, decodes
//     the TPDOs (position, velocity, effort) and reports the first latched
//     drive fault as a HardwareFault; IP / CSP drives' positions are
//     reported at the read (Cia402Axis::position_at), CST drives' as sampled
//     at the previous SYNC; link_notice() reports error-warning / -passive;
//   actuators: activate() enables the drives (CiA 402 path to operation
//     enabled), deactivate() disables them, error() quick-stops them,
//     recover() resets drive faults (and re-configures rebooted nodes);
//     write() turns the JointCommand into RPDO targets and runs
//     Master::write (RPDOs, then SYNC). With a BusSimulation its nodes are
//     stepped at the end of write(), and its own sensors (the simulated
//     robot's F/T sensor) are parts of the system.
// Fault mapping: drive fault state -> kDriveFault (detail = EMCY code or
//   statusword), EMCY -> kDriveEmcy (detail = EMCY code), heartbeat lost or
//   missing TPDOs -> kDriveHeartbeatLost, node reboot -> kDriveFault
//   (detail = 0xB007), bus-off -> kCanBusOff; `axis` is the joint index.
// read()/write(): no allocation, no logging, no blocking (SocketCAN: one
// non-blocking syscall per frame; virtual bus: short internal mutexes).
#include <atomic>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "device/canopen/bus_simulation.hpp"
#include "device/canopen/can_capture.hpp"
#include "device/canopen/cia402_axis.hpp"
#include "device/canopen/config.hpp"
#include "device/canopen/master.hpp"
#include "device/hardware/system.hpp"

namespace rehab::canopen {

struct BackendOptions {
  std::string interface;   // "" = from [canopen] / the bus file; "virtual" = the simulation below
  std::string bus_config;  // "" = from [canopen] / the built-in copy for the model
  BusSimulationFactory simulation;  // what "virtual" means; unset: "virtual" is refused
  // Every drive in cyclic synchronous torque (mode 10) instead of the bus
  // file's mode: the controller's torques go to the drives (its effort
  // commands), e.g. for interaction modes rendered as on the "sim" backend;
  // their velocity (TPDO2) at least every 2nd SYNC (use_torque_drives, config.hpp).
  bool torque_drives = false;
  // Every frame of the bus to this file (rehab-device --can-capture), "" = none.
  std::string capture_path;
  can::CaptureFormat capture_format = can::CaptureFormat::pcap;
};

// A bus capture for CanopenBus::open (empty path: none).
struct CaptureOptions {
  std::string path;
  can::CaptureFormat format = can::CaptureFormat::pcap;
};

Status register_backend(hardware::Registry& reg, BackendOptions opts = {});

// The bus, its master, one axis per joint and (virtual bus) the simulation.
class CanopenBus {
 public:
  // Opens the channel (set-up). `period` must equal the bus file's SYNC
  // period. Interface "virtual" needs `simulation`.
  // `device`: passed to the simulation factory (may be null). `capture`:
  // every frame the master sends or receives goes to that file (can_capture.hpp).
  [[nodiscard]] static Result<std::shared_ptr<CanopenBus>> open(BusConfig cfg, hardware::Duration period,
                                                                const BusSimulationFactory& simulation = {},
                                                                const hardware::HardwareConfig* device = nullptr,
                                                                const CaptureOptions& capture = {});
  ~CanopenBus();

  // Boot, SDO configuration and NMT start of every node (set-up, blocks).
  // Starts the keep-alive thread: whenever nobody has cycled the bus for
  // 5 ms (between lifecycle calls, e.g. while the service creates its DDS
  // entities before its loop runs), it sends the master's heartbeat, reads
  // the bus and steps the simulation, so that neither side sees the
  // other as lost. It never sends SYNC or process data.
  [[nodiscard]] Status bring_up();
  // Cycle path. Each call owns the bus for its duration (an atomic flag
  // shared with the keep-alive thread, which holds it for microseconds; a
  // cycle that cannot get it within ~100 us is skipped, never blocked, and
  // counted in skipped_cycles(); on a simulated clock it waits instead).
  void read(std::int64_t now_ns) noexcept;
  void write(std::int64_t now_ns) noexcept;
  // Set-up: exclusive use of the bus for blocking SDO / NMT (waits for the keep-alive thread).
  class Exclusive {
   public:
    explicit Exclusive(CanopenBus& b) noexcept;
    ~Exclusive();
    Exclusive(const Exclusive&) = delete;
    Exclusive& operator=(const Exclusive&) = delete;

   private:
    CanopenBus& b_;
  };
  // Runs read/write cycles in real time until pred() or `timeout` (set-up only).
  // On a simulated clock (set_simulated_clock) the cycles continue that clock
  // from the last cycle by whole SYNC periods, without waiting (timeout / period cycles at most).
  template <class P>
  bool run_until(P&& pred, std::chrono::milliseconds timeout);

  [[nodiscard]] const BusConfig& config() const noexcept { return cfg_; }
  [[nodiscard]] Master& master() noexcept { return *master_; }
  [[nodiscard]] std::vector<std::unique_ptr<Cia402Axis>>& axes() noexcept { return axes_; }
  [[nodiscard]] bool is_virtual() const noexcept { return sim_ != nullptr; }
  // The simulation behind a virtual bus, else null (tests, demos).
  [[nodiscard]] BusSimulation* simulation() noexcept { return sim_.get(); }
  [[nodiscard]] bool brought_up() const noexcept { return up_; }
  // The bus capture, if one was asked for (tests; its counters from any thread).
  [[nodiscard]] can::CanCapture* capture() noexcept { return capture_.get(); }
  // Turns the keep-alive thread's stepping off (or on again): for a caller
  // that cycles the bus on a simulated clock faster than real time (tests),
  // so the simulation is stepped by that clock alone. Any thread.
  void set_keepalive(bool on) noexcept { keepalive_on_.store(on, std::memory_order_relaxed); }
  // The caller cycles the bus on a simulated clock (tests that run faster
  // than real time; a virtual bus only, ignored on a real one). Set it
  // before bring_up() (the joint sensors' configure()) and the bus's whole
  // life is on that clock, so the same calls give the same simulated world
  // on every run and machine, whatever the load:
  //   - the clock starts at kSimulatedEpochNs, far ahead of CLOCK_MONOTONIC,
  //     so a call stamped with mono_ns() (the controller's start-up read) is
  //     in its past and moves nothing (read() / write() never take the bus
  //     back in time);
  //   - the blocking set-up helpers (power-on, wait for boot-up, SDO
  //     transfers, NMT) advance it by kSetUpStepNs per wait step, and the
  //     simulation runs at that time (their timeouts are simulated time too);
  //   - the set-up loops (run_until: activate, deactivate, recover; on_error's
  //     stop) run whole SYNC periods on it instead of in real time;
  //   - the keep-alive thread never steps the bus, and a cycle waits for the
  //     bus instead of being skipped (no thread but the caller's cycles it).
  // The caller continues its clock from clock_ns() after a lifecycle call.
  // Set after bring_up(), the clock continues from the last real-time cycle
  // and the world is wherever that real-time bring-up left it, which
  // depends on this machine's speed. Set-up, before the cycles; one way.
  void set_simulated_clock(bool on) noexcept;
  static constexpr std::int64_t kSimulatedEpochNs = 1'000'000'000'000'000'000;  // ~31.7 years
  static constexpr std::int64_t kSetUpStepNs = 50'000;  // a blocking helper's wait step (its real-time wait)
  [[nodiscard]] bool simulated_clock() const noexcept { return simulated_clock_.load(std::memory_order_relaxed); }
  // The time of the last cycle (read(), write() or a set-up loop's), ns on the cycles' clock. Any thread.
  [[nodiscard]] std::int64_t clock_ns() const noexcept { return clock_ns_.load(std::memory_order_relaxed); }
  // Now for a set-up step outside the cycles: the simulated clock's (clock_ns()), else mono_ns().
  [[nodiscard]] std::int64_t set_up_now() const noexcept;
  // Our CAN controller's state as the last cycle (or keep-alive) saw it, and
  // how often it changed (error-warning and error-passive stop nothing: the
  // joint sensors' link_notice() reports them). Any thread.
  [[nodiscard]] can::BusState bus_state() const noexcept { return bus_state_.load(std::memory_order_relaxed); }
  // read() / write() calls skipped because the bus was not free (see read()). Any thread.
  [[nodiscard]] std::uint64_t skipped_cycles() const noexcept { return skipped_cycles_.load(std::memory_order_relaxed); }
  [[nodiscard]] std::uint64_t bus_state_changes() const noexcept {
    return bus_state_changes_.load(std::memory_order_acquire);
  }

 private:
  CanopenBus() = default;
  BusConfig cfg_;
  std::unique_ptr<BusSimulation> sim_;  // declared before ch_: the channel goes first
  std::unique_ptr<can::CanCapture> capture_;  // after the channel that records into it
  std::unique_ptr<can::CanChannel> ch_;
  std::unique_ptr<Master> master_;
  std::vector<std::unique_ptr<Cia402Axis>> axes_;
  bool up_ = false;
  // Bus ownership: 0 free, 1 cycle (read/write), 2 keep-alive, 3 set-up (Exclusive).
  bool try_own(int who, int spins) noexcept;
  bool own_for_cycle() noexcept;  // read() / write(): try_own(1, ...), counting a skip
  std::atomic<std::uint64_t> skipped_cycles_{0};
  void disown() noexcept { owner_.store(0, std::memory_order_release); }
  void keepalive_loop();
  void note_bus_state() noexcept;
  std::atomic<can::BusState> bus_state_{can::BusState::error_active};
  std::atomic<std::uint64_t> bus_state_changes_{0};
  std::atomic<int> owner_{0};
  std::atomic<std::int64_t> last_cycle_ns_{0};    // mono_ns() of the last write()
  std::atomic<std::int64_t> cycle_offset_ns_{0};  // its now_ns - mono_ns()
  std::atomic<bool> keepalive_run_{false};
  std::atomic<bool> keepalive_on_{true};
  std::atomic<bool> simulated_clock_{false};
  std::atomic<std::int64_t> clock_ns_{0};  // now_ns of the last cycle
  // The cycles' now: on a simulated clock never before the last cycle's.
  std::int64_t advance_clock(std::int64_t now_ns) noexcept;
  // The time of a blocking helper's wait step (the idle hook): on a simulated clock, kSetUpStepNs on.
  std::int64_t set_up_step() noexcept;
  std::thread keepalive_;
};

// Builds the components from a bus configuration (tests, tools). With a
// model (SPINDLE / ULRR), simulated drives without sim_initial_position
// start at its home posture, and configure() refuses a start-up position
// that is outside a drive's range or no assembly of the mechanism.
[[nodiscard]] Result<hardware::BackendParts> make_canopen_parts(
    BusConfig cfg, hardware::Duration period, std::shared_ptr<CanopenBus>* bus_out = nullptr,
    hardware::DeviceModel model = hardware::DeviceModel::kUnknown, const BusSimulationFactory& simulation = {},
    const hardware::HardwareConfig* device = nullptr, const CaptureOptions& capture = {});
// Start-up plausibility (set-up): every axis inside its configured range and,
// for SPINDLE / ULRR, the joint positions an assembly of the mechanism with a
// defined forward kinematics. The error names the drive and the positions.
[[nodiscard]] Status check_startup_position(const std::vector<std::unique_ptr<Cia402Axis>>& axes,
                                            hardware::DeviceModel model);
// The bus behind a system built by this backend, or null.
[[nodiscard]] CanopenBus* bus_of(hardware::HardwareSystem& sys) noexcept;

}  // namespace rehab::canopen
