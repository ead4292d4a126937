#pragma once
// A simulated CiA 402 servo drive on a CanChannel (normally a
// VirtualCanChannel), so that the whole master + drives stack runs without
// hardware:
//   - object dictionary with the CiA 301 communication objects and the
//     CiA 402 objects the platform uses (see docs/canopen.md),
//   - NMT slave with boot-up, heartbeat producer (0x1017), EMCY producer,
//   - SDO server (expedited + segmented), four RPDOs and four TPDOs with
//     mapping rules checked as a real device does,
//   - the CiA 402 power state machine, modes 1 (PP), 7 (IP, linear
//     interpolation over 0x60C2), 8 (CSP; velocity feed-forward: the
//     velocity offset 0x60B1 when an RPDO maps it, else the set-points'
//     slope) and 10 (CST),
//   - a motor: rigid inertia with viscous damping, driven by a critically
//     damped PD position loop (bandwidth configurable) with an acceleration
//     (current) limit, or by the torque target in CST; or, coupled to a
//     simulated robot (PlantBus, plant_bus.hpp), the robot's joint: the drive
//     then only says what its power stage asks (demand()) and reports what
//     the joint did (set_feedback()),
//   - injectable faults: over-current (EMCY 0x2310), following error
//     (EMCY 0x8611, also raised for real when the error exceeds 0x6065 for
//     0x6066 ms) and node loss (the node stops sending and answering).
//
// Threading: process() and every getter not marked otherwise run on one
// thread (the simulation thread); inject(), restore() and the atomic
// getters may be called from any thread.
#include <atomic>
#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "device/canopen/can_channel.hpp"
#include "device/canopen/cia402.hpp"
#include "device/canopen/object_dictionary.hpp"
#include "device/canopen/protocol.hpp"
#include "device/canopen/sdo_server.hpp"

namespace rehab::can {
class VirtualCanBus;
}

namespace rehab::canopen {

enum class SimFault : std::uint8_t { over_current, following_error, node_loss };

// What a coupled drive's power stage asks of its motor at one instant: no
// torque (not powered), a torque (CST), or that its position loop track a
// reference (IP, CSP, PP, holding, and the quick-stop ramp), in drive units.
struct DriveDemand {
  enum class Kind : std::uint8_t { off, torque, position };
  Kind kind = Kind::off;
  double torque_permille = 0.0;  // torque: per mille of the rated torque (0x6076)
  double position_counts = 0.0;  // position: the loop's reference
  double velocity_counts = 0.0;  // position: its velocity (counts/s), the loop's feed-forward
};

struct SimDriveParams {
  NodeId node = 1;
  std::string name = "RehabLink SimDrive 402";  // 0x1008 (longer than 4 bytes: segmented upload)
  double bandwidth_hz = 40.0;            // position loop
  double max_accel = 2.0e7;              // counts/s^2 at the current limit
  double rated_accel = 2.0e6;            // counts/s^2 at rated torque (CST scaling)
  double damping_per_s = 2.0;            // viscous damping of the load
  double quick_stop_decel = 5.0e6;       // counts/s^2
  // Where the motor is at power-on (counts, 0x6064): the simulated robot's
  // posture, as an absolute (or already homed) encoder reports it. Kept
  // across NMT resets and reboots: the shaft does not move when the node reboots.
  double initial_position_counts = 0.0;
  std::uint32_t vendor_id = 0x0000'0FA5;  // arbitrary, not a registered vendor
  std::uint32_t product_code = 0x0000'0402;
};

class SimDrive {
 public:
  SimDrive(std::unique_ptr<can::CanChannel> channel, SimDriveParams params);
  ~SimDrive();
  SimDrive(const SimDrive&) = delete;
  SimDrive& operator=(const SimDrive&) = delete;

  // Power-up: initialise the dictionary, send boot-up, enter pre-operational.
  void power_on(std::int64_t now_ns);
  // Run the node up to `now`: handle received frames (waiting up to `wait`
  // for the first one), produce heartbeats, integrate the motor.
  void process(std::int64_t now_ns, std::chrono::nanoseconds wait = std::chrono::nanoseconds::zero());

  // Any thread.
  void inject(SimFault f) noexcept;
  void restore() noexcept;  // end a node loss: the node reboots (boot-up, defaults)
  // The cause of a fault persists (e.g. a shorted motor phase): the drive
  // ignores fault reset and stays in fault, as CiA 402 drives do, until this
  // is set false again.
  void set_fault_cause_present(bool on) noexcept { cause_present_ = on; }
  [[nodiscard]] cia402::State state() const noexcept { return state_.load(); }
  [[nodiscard]] NmtState nmt_state() const noexcept { return nmt_.load(); }
  [[nodiscard]] double position_counts() const noexcept { return pos_.load(); }
  [[nodiscard]] bool lost() const noexcept { return lost_.load(); }
  [[nodiscard]] std::uint64_t syncs() const noexcept { return syncs_.load(); }

  // Simulation thread only.
  [[nodiscard]] ObjectDictionary& od() noexcept { return od_; }
  [[nodiscard]] NodeId node() const noexcept { return p_.node; }
  [[nodiscard]] double velocity_counts() const noexcept { return vel_; }
  [[nodiscard]] double reference_counts() const noexcept { return ref_; }
  // Test hook: the SDO server flips the toggle bit of its segment responses.
  void set_sdo_wrong_toggle(bool on) noexcept { sdo_wrong_toggle_ = on; }
  // Test hook: the SDO server stays silent (client times out).
  void set_sdo_silent(bool on) noexcept { sdo_silent_ = on; }

  // ---- coupling to a simulated robot (simulation thread, PlantBus) --------
  // Coupled, the drive no longer moves its own motor model: before each
  // physics step of length dt ending at t_ns the caller takes demand(), and
  // after it reports the motor's position, velocity and torque through
  // set_feedback() (0x6064, 0x606C, 0x6077 come from there). No allocation.
  // In CST, torque set-points without a SYNC for 4 interpolation periods are
  // stale (the master stalled): the drive holds position until SYNCs resume.
  void set_coupled(bool on) noexcept { coupled_ = on; }
  [[nodiscard]] bool coupled() const noexcept { return coupled_; }
  [[nodiscard]] DriveDemand demand(std::int64_t t_ns, double dt) noexcept;
  void set_feedback(double position_counts, double velocity_counts, double torque_permille) noexcept;

 private:
  struct MappedPdo {
    bool valid = false;
    std::uint32_t cob = 0;
    std::uint8_t type = 0;
    std::size_t len = 0;
    std::vector<OdEntry*> entries;
    std::array<std::uint8_t, 8> pending{};
    bool has_pending = false;
    std::array<std::uint8_t, 8> last{};  // TPDO: last sent (event-driven)
    bool sent = false;
  };

  void build_od();
  void reboot(std::int64_t now_ns);
  void compile_pdos();
  void handle(const can::CanFrame& f, std::int64_t now_ns);
  void on_nmt(NmtCommand cmd, std::int64_t now_ns);
  void on_sync(std::int64_t now_ns);
  void apply_rpdo(MappedPdo& p);
  void send_tpdos(bool on_sync);
  void integrate(std::int64_t now_ns);
  void move_own_motor(std::int64_t now_ns, double dt_total, cia402::State s, std::int8_t mode) noexcept;
  // The position reference in operation enabled (IP / CSP interpolation, PP profile, hold) at t.
  void track_setpoint(std::int64_t t, double dt, std::int8_t mode) noexcept;
  void run_state_machine(std::int64_t now_ns);
  void update_setpoint_on_sync(std::int64_t now_ns);
  void enter_fault(std::uint16_t code, std::uint8_t reg, std::int64_t now_ns);
  void send_emcy(std::uint16_t code, std::uint8_t reg);
  void publish_status();
  void send(std::uint32_t cob, std::span<const std::uint8_t> bytes);
  [[nodiscard]] bool ip_active() const noexcept;
  [[nodiscard]] double ip_period_s() const noexcept;

  std::unique_ptr<can::CanChannel> ch_;
  SimDriveParams p_;
  ObjectDictionary od_;
  SdoServer sdo_{od_};
  std::array<MappedPdo, 4> rpdo_{}, tpdo_{};
  bool pdo_dirty_ = true;

  std::atomic<NmtState> nmt_{NmtState::unknown};
  std::atomic<cia402::State> state_{cia402::State::not_ready_to_switch_on};
  std::atomic<double> pos_{0.0};
  std::atomic<bool> lost_{false};
  std::atomic<bool> want_restore_{false};
  std::atomic<bool> cause_present_{false};
  std::atomic<std::uint32_t> pending_faults_{0};
  std::atomic<std::uint64_t> syncs_{0};

  bool powered_ = false;
  std::int64_t last_ns_ = 0;
  std::int64_t last_hb_ns_ = 0;
  std::int64_t last_sync_ns_ = 0;
  std::uint32_t sync_count_ = 0;
  double x_ = 0, vel_ = 0, acc_ = 0;  // motor, counts
  double ref_ = 0, vref_ = 0;         // position reference
  // interpolation segment (IP / CSP)
  double seg_from_ = 0, seg_to_ = 0;
  std::int64_t seg_start_ns_ = 0;
  double seg_T_s_ = 0.001;
  double seg_velocity_ = 0;              // CSP: the velocity offset (0x60B1) taken with the set-point
  bool velocity_offset_mapped_ = false;  // 0x60B1 is in a valid RPDO: the CSP velocity feed-forward
  // profile position
  double pp_target_ = 0;
  bool pp_active_ = false;
  bool last_bit4_ = false;
  bool setpoint_ack_ = false;
  bool last_fault_reset_bit_ = false;
  std::int64_t ferr_since_ns_ = -1;
  std::int64_t fault_reaction_until_ns_ = 0;
  bool consumer_seen_ = false;        // master heartbeat heard since 0x1016 was set
  std::int64_t consumer_last_ns_ = 0;
  bool sdo_wrong_toggle_ = false;
  bool sdo_silent_ = false;
  // Coupled to a simulated robot: feedback instead of the own motor model.
  bool coupled_ = false;
  bool ramping_ = false;      // coupled quick stop / fault reaction: the stop ramp is running
  bool holding_ = false;      // coupled CST without SYNC: holding position
  double torque_fb_ = 0.0;    // per mille, from set_feedback()
};

// A set of simulated drives on one virtual bus, stepped together either by
// the caller (step) or by a background thread (start / stop).
class SimDriveRack {
 public:
  explicit SimDriveRack(can::VirtualCanBus& bus) : bus_(bus) {}
  ~SimDriveRack() { stop(); }
  SimDrive& add(SimDriveParams params);  // before start()
  void power_on_all(std::int64_t now_ns);
  void step(std::int64_t now_ns);
  // Background thread: steps every `period` (and serves SDO in between).
  void start(std::chrono::microseconds period = std::chrono::microseconds(100));
  void stop();
  [[nodiscard]] SimDrive& drive(std::size_t i) { return *drives_.at(i); }
  [[nodiscard]] std::size_t size() const noexcept { return drives_.size(); }

 private:
  can::VirtualCanBus& bus_;
  std::vector<std::unique_ptr<SimDrive>> drives_;
  std::atomic<bool> run_{false};
  std::thread thread_;
};

}  // namespace rehab::canopen
