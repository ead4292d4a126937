#pragma once
// CiA 301 master: NMT master, SDO clients (one per node), PDO exchange,
// SYNC producer, heartbeat consumer and EMCY consumer over one CanChannel.
//
// Life cycle:
//   set-up (may allocate and block):  add_node() for every node, then
//     wait_for_boot(), configure() (heartbeat producer time and PDO mapping
//     written through SDO), send_nmt(start);
//   cycle path (once per control period, e.g. 1 kHz; never allocates,
//     blocks, locks or logs):  read(now) drains received frames (TPDOs,
//     heartbeats, EMCY, SDO responses), supervises heartbeats and the bus;
//     the application reads tpdo() and fills rpdo(); write(now) sends the
//     RPDOs of started nodes, then SYNC (so synchronous RPDOs are acted on
//     at this SYNC and the TPDOs it triggers are read next cycle).
//   Anything noteworthy (boot-up, heartbeat lost/resumed, EMCY, bus state,
//   rogue frame...) is queued as a MasterEvent; poll_event() drains them.
//
// Thread-safety: one thread owns the master (set-up, then the cycle).
// `now` is CLOCK_MONOTONIC ns (or a simulated clock used consistently).
#include <array>
#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "device/canopen/can_channel.hpp"
#include "device/canopen/frame_decoder.hpp"
#include "device/canopen/pdo.hpp"
#include "device/canopen/protocol.hpp"
#include "device/canopen/sdo_client.hpp"
#include "device/canopen/sdo_script.hpp"
#include "device/core/result.hpp"

namespace rehab::canopen {

struct NodeConfig {
  NodeId id = 0;
  // Written to the node's 0x1017 at configure(); 0 leaves it unchanged.
  std::chrono::milliseconds heartbeat_producer{20};
  // Consumer time: a node silent for longer is "heartbeat lost". 0: not supervised.
  std::chrono::milliseconds heartbeat_timeout{60};
  // Written to the node's 0x1016:01 (consumer of the master's heartbeat) at
  // configure(); 0 leaves the node's consumer unchanged.
  std::chrono::milliseconds master_heartbeat_timeout{0};
  std::vector<PdoConfig> rpdos;  // sent by the master (node's receive PDOs)
  std::vector<PdoConfig> tpdos;  // received by the master (node's transmit PDOs)
};

struct MasterConfig {
  bool sync_producer = true;
  // The master's own heartbeat (0x700 + node_id, state operational), so that
  // drives can stop when the master dies (their consumer 0x1016). 0: off.
  NodeId node_id = 127;
  std::chrono::milliseconds heartbeat_period{20};
  std::chrono::milliseconds sdo_timeout{100};
  std::size_t max_frames_per_read = 256;  // bounds the time read() may take
};

enum class MasterEventType : std::uint8_t {
  boot_up,            // node sent its boot-up message (first boot, or it reset: configuration lost)
  nmt_state_changed,  // heartbeat reports a different NMT state
  heartbeat_lost,     // no heartbeat within the consumer time
  heartbeat_resumed,
  emcy,               // emergency message (code 0x0000 = error reset)
  bus_state_changed,  // local controller error-active / warning / passive / bus-off
  bus_restarted,      // controller restarted after bus-off
  rogue_frame,        // a frame that does not belong on this network (see FrameIssue)
  tx_failed,          // a send failed (first failure after a success)
  rx_overrun,         // received frames were lost
};
[[nodiscard]] std::string_view to_string(MasterEventType t) noexcept;

enum class FrameIssue : std::uint8_t {
  none,
  decode_error,        // malformed for its service (see decode_error)
  unknown_node,        // service of a node not on this network
  unexpected_pdo,      // PDO COB-ID not configured for the master
  pdo_length,          // PDO length differs from its mapping
  unexpected_service,  // NMT / SYNC / RPDO / SDO request from another master
};
[[nodiscard]] std::string_view to_string(FrameIssue i) noexcept;

struct MasterEvent {
  MasterEventType type = MasterEventType::boot_up;
  NodeId node = 0;
  std::int64_t time_ns = 0;
  NmtState state = NmtState::unknown;
  std::uint16_t emcy_code = 0;
  std::uint8_t error_register = 0;
  std::array<std::uint8_t, 5> manufacturer{};
  can::BusState bus = can::BusState::error_active;
  FrameIssue issue = FrameIssue::none;
  DecodeError decode_error = DecodeError::invalid_frame;
  std::uint32_t cob_id = 0;
  std::uint8_t dlc = 0;
  std::error_code error;
};
// One line for logs (allocates: not for the cycle path).
[[nodiscard]] std::string describe(const MasterEvent& e);

struct NodeStatus {
  NodeId id = 0;
  NmtState state = NmtState::unknown;  // last state reported by heartbeat / boot-up
  bool heard = false;                  // boot-up or heartbeat seen since add / reset
  bool heartbeat_lost = false;
  bool started = false;                // master sent NMT start (and no stop / reset since)
  std::int64_t last_heartbeat_ns = 0;
  std::uint32_t boot_count = 0;
  bool emcy_active = false;            // last EMCY was not an error reset
  std::uint16_t emcy_code = 0;
  std::uint8_t error_register = 0;
  std::uint32_t emcy_count = 0;
};

struct MasterCounters {
  std::uint64_t cycles = 0;
  std::uint64_t syncs_sent = 0;
  std::uint64_t heartbeats_sent = 0;
  std::uint64_t pdos_sent = 0;
  std::uint64_t pdos_received = 0;
  std::uint64_t rogue_frames = 0;
  std::uint64_t tx_errors = 0;
  std::uint64_t events_dropped = 0;  // event queue full
};

class Master {
 public:
  explicit Master(can::CanChannel& channel, MasterConfig cfg = {});
  ~Master();
  Master(const Master&) = delete;
  Master& operator=(const Master&) = delete;

  // ---- set-up ------------------------------------------------------------
  [[nodiscard]] Status add_node(NodeConfig node);
  // The node's SDO client (node must have been added).
  [[nodiscard]] SdoClient& sdo(NodeId node);
  // Blocks until the node has sent boot-up or a heartbeat, or fails after `timeout`.
  [[nodiscard]] Status wait_for_boot(NodeId node, std::chrono::milliseconds timeout);
  // The SDO writes configure() makes: heartbeat producer time, the node's
  // consumer of the master's heartbeat, every PDO of the node and the
  // invalidation of its other PDOs (optional writes: a node may have fewer).
  [[nodiscard]] Result<SdoScript> configuration_script(NodeId node) const;
  // Writes them (blocking).
  [[nodiscard]] Status configure(NodeId node);
  // Called while blocking helpers wait (lets a single-threaded simulation run).
  void set_idle_hook(std::function<void()> hook);
  // The clock (ns) of the blocking helpers (wait_for_boot, the SDO clients'
  // transfers: timeouts, the keep-alive heartbeat, frame times) and of
  // send_nmt: CLOCK_MONOTONIC unless set, e.g. to a simulated clock that the
  // idle hook advances, so a single-threaded simulation's set-up does not
  // depend on this machine's speed. The cycle path (read, write, keepalive)
  // takes its `now` from the caller. Set-up; the clock must not throw.
  void set_clock(std::function<std::int64_t()> clock);

  // ---- cycle path -------------------------------------------------------------
  std::error_code send_nmt(NmtCommand cmd, NodeId target /* 0 = all nodes */) noexcept;
  // Sends the master's heartbeat if due (write() does this; blocking set-up
  // helpers call it too so drives do not see the master as lost during SDO).
  void keepalive(std::int64_t now_ns) noexcept;
  void read(std::int64_t now_ns) noexcept;
  void write(std::int64_t now_ns) noexcept;
  void cycle(std::int64_t now_ns) noexcept {
    read(now_ns);
    write(now_ns);
  }
  bool poll_event(MasterEvent& out) noexcept;

  [[nodiscard]] const NodeStatus* status(NodeId node) const noexcept;
  // Latest data of a TPDO (empty span when not configured) and how often / when it arrived.
  [[nodiscard]] std::span<const std::uint8_t> tpdo(NodeId node, std::uint8_t number) const noexcept;
  [[nodiscard]] std::uint64_t tpdo_count(NodeId node, std::uint8_t number) const noexcept;
  [[nodiscard]] std::int64_t tpdo_time(NodeId node, std::uint8_t number) const noexcept;
  // Data the next write() sends in this RPDO (empty span when not configured).
  [[nodiscard]] std::span<std::uint8_t> rpdo(NodeId node, std::uint8_t number) noexcept;
  [[nodiscard]] const PdoConfig* rpdo_config(NodeId node, std::uint8_t number) const noexcept;
  [[nodiscard]] const PdoConfig* tpdo_config(NodeId node, std::uint8_t number) const noexcept;
  [[nodiscard]] MasterCounters counters() const noexcept { return counters_; }
  [[nodiscard]] can::CanChannel& channel() noexcept { return ch_; }

 private:
  struct Pdo {
    bool enabled = false;
    PdoConfig cfg;
    std::uint32_t cob = 0;
    std::size_t len = 0;
    std::array<std::uint8_t, 8> data{};
    std::array<std::uint8_t, 8> last_sent{};
    bool sent_once = false;
    std::uint64_t count = 0;
    std::int64_t time_ns = 0;
  };
  struct Node {
    NodeConfig cfg;
    NodeStatus status;
    std::unique_ptr<SdoClient> sdo;
    std::array<Pdo, 4> rpdo{}, tpdo{};
    bool supervising = false;
  };

  void handle_frame(const can::CanFrame& f, std::int64_t now_ns) noexcept;
  void rogue(const can::CanFrame& f, FrameIssue issue, std::int64_t now_ns, DecodeError de = DecodeError::invalid_frame,
             NodeId node = 0) noexcept;
  void push(const MasterEvent& e) noexcept;
  [[nodiscard]] Node* find(NodeId id) noexcept;
  [[nodiscard]] const Node* find(NodeId id) const noexcept;
  void check_bus(std::int64_t now_ns) noexcept;
  void note_tx(std::error_code ec, NodeId node, std::uint32_t cob, std::int64_t now_ns) noexcept;

  can::CanChannel& ch_;
  MasterConfig cfg_;
  std::vector<std::unique_ptr<Node>> nodes_;
  std::array<std::int8_t, 128> slot_{};            // node id -> index in nodes_ (-1: none)
  std::array<std::int16_t, 2048> tpdo_lookup_{};   // COB-ID -> slot * 4 + (pdo - 1) (-1: none)
  std::array<MasterEvent, 256> events_{};
  std::size_t ev_head_ = 0, ev_size_ = 0;
  MasterCounters counters_;
  can::BusState last_bus_ = can::BusState::error_active;
  can::CanCounters last_can_{};
  bool tx_failing_ = false;
  std::int64_t last_own_heartbeat_ns_ = 0;
  std::function<void()> idle_;
  std::function<std::int64_t()> clock_;  // empty: mono_ns()
  [[nodiscard]] std::int64_t now() const noexcept;
};

}  // namespace rehab::canopen
