#include "device/canopen/master.hpp"

#include <algorithm>
#include <cstdio>
#include <stdexcept>
#include <thread>

#include "device/core/clock.hpp"

namespace rehab::canopen {

std::string_view to_string(MasterEventType t) noexcept {
  switch (t) {
    case MasterEventType::boot_up: return "boot-up";
    case MasterEventType::nmt_state_changed: return "NMT state changed";
    case MasterEventType::heartbeat_lost: return "heartbeat lost";
    case MasterEventType::heartbeat_resumed: return "heartbeat resumed";
    case MasterEventType::emcy: return "EMCY";
    case MasterEventType::bus_state_changed: return "bus state changed";
    case MasterEventType::bus_restarted: return "bus restarted";
    case MasterEventType::rogue_frame: return "rogue frame";
    case MasterEventType::tx_failed: return "send failed";
    case MasterEventType::rx_overrun: return "receive overrun";
  }
  return "unknown event";
}

std::string_view to_string(FrameIssue i) noexcept {
  switch (i) {
    case FrameIssue::none: return "none";
    case FrameIssue::decode_error: return "malformed frame";
    case FrameIssue::unknown_node: return "frame from a node not on this network";
    case FrameIssue::unexpected_pdo: return "PDO COB-ID not configured";
    case FrameIssue::pdo_length: return "PDO length differs from its mapping";
    case FrameIssue::unexpected_service: return "NMT/SYNC/RPDO/SDO request from another master";
  }
  return "unknown issue";
}

std::string describe(const MasterEvent& e) {
  char buf[200];
  switch (e.type) {
    case MasterEventType::emcy:
      std::snprintf(buf, sizeof buf, "node %u: EMCY 0x%04X register 0x%02X", e.node, e.emcy_code, e.error_register);
      break;
    case MasterEventType::nmt_state_changed:
    case MasterEventType::boot_up:
      std::snprintf(buf, sizeof buf, "node %u: %s (%s)", e.node, std::string(to_string(e.type)).c_str(),
                    std::string(to_string(e.state)).c_str());
      break;
    case MasterEventType::bus_state_changed:
      std::snprintf(buf, sizeof buf, "CAN bus %s", std::string(can::to_string(e.bus)).c_str());
      break;
    case MasterEventType::rogue_frame:
      std::snprintf(buf, sizeof buf, "rejected frame COB-ID 0x%03X dlc %u: %s%s%s", e.cob_id, e.dlc,
                    std::string(to_string(e.issue)).c_str(), e.issue == FrameIssue::decode_error ? ": " : "",
                    e.issue == FrameIssue::decode_error ? std::string(to_string(e.decode_error)).c_str() : "");
      break;
    case MasterEventType::tx_failed:
      std::snprintf(buf, sizeof buf, "send of COB-ID 0x%03X failed: %s", e.cob_id, e.error.message().c_str());
      break;
    default:
      std::snprintf(buf, sizeof buf, "node %u: %s", e.node, std::string(to_string(e.type)).c_str());
  }
  return buf;
}

Master::Master(can::CanChannel& channel, MasterConfig cfg) : ch_(channel), cfg_(cfg) {
  slot_.fill(-1);
  tpdo_lookup_.fill(-1);
  last_bus_ = ch_.bus_state();
  last_can_ = ch_.counters();
}

Master::~Master() = default;

Master::Node* Master::find(NodeId id) noexcept {
  if (id > kMaxNodeId || slot_[id] < 0) return nullptr;
  return nodes_[static_cast<std::size_t>(slot_[id])].get();
}
const Master::Node* Master::find(NodeId id) const noexcept {
  if (id > kMaxNodeId || slot_[id] < 0) return nullptr;
  return nodes_[static_cast<std::size_t>(slot_[id])].get();
}

Status Master::add_node(NodeConfig node) {
  const std::string who = "node " + std::to_string(node.id);
  if (!valid_node_id(node.id)) return error("node id " + std::to_string(node.id) + " out of range 1..127");
  if (find(node.id)) return error(who + ": added twice");
  if (nodes_.size() >= 64) return error(who + ": too many nodes");
  auto n = std::make_unique<Node>();
  n->status.id = node.id;
  n->sdo = std::make_unique<SdoClient>(ch_, node.id, cfg_.sdo_timeout);
  n->sdo->set_frame_sink([this](const can::CanFrame& f) { handle_frame(f, now()); });
  n->sdo->set_clock([this] { return now(); });
  n->sdo->set_idle_hook([this] {
    keepalive(now());
    if (idle_) idle_();
  });
  n->sdo->set_idle_wait(idle_ ? std::chrono::microseconds(50) : std::chrono::microseconds(1000));
  const auto slot = static_cast<std::int16_t>(nodes_.size());
  for (const auto* list : {&node.rpdos, &node.tpdos}) {
    const bool is_rpdo = list == &node.rpdos;
    for (const auto& p : *list) {
      if (auto ok = validate(p); !ok) return error(who + ": " + ok.error().message);
      auto& slotp = (is_rpdo ? n->rpdo : n->tpdo)[p.number - 1u];
      if (slotp.enabled) return error(who + ": PDO " + std::to_string(p.number) + " configured twice");
      slotp.enabled = p.enabled;
      slotp.cfg = p;
      slotp.len = p.bytes();
      slotp.cob = pdo_cob_id(is_rpdo ? PdoDirection::rpdo : PdoDirection::tpdo, p, node.id);
      if (!is_rpdo && p.enabled) {
        if (tpdo_lookup_[slotp.cob] >= 0) return error(who + ": TPDO COB-ID already used by another node");
        tpdo_lookup_[slotp.cob] = static_cast<std::int16_t>(slot * 4 + (p.number - 1));
      }
    }
  }
  n->cfg = std::move(node);
  slot_[n->cfg.id] = static_cast<std::int8_t>(slot);
  nodes_.push_back(std::move(n));
  return {};
}

SdoClient& Master::sdo(NodeId node) {
  Node* n = find(node);
  if (!n) throw std::invalid_argument("Master::sdo: node " + std::to_string(node) + " not added");
  return *n->sdo;
}

void Master::set_clock(std::function<std::int64_t()> clock) { clock_ = std::move(clock); }

std::int64_t Master::now() const noexcept { return clock_ ? clock_() : mono_ns(); }

void Master::set_idle_hook(std::function<void()> hook) {
  idle_ = std::move(hook);
  for (auto& n : nodes_) n->sdo->set_idle_wait(idle_ ? std::chrono::microseconds(50) : std::chrono::microseconds(1000));
}

Status Master::wait_for_boot(NodeId node, std::chrono::milliseconds timeout) {
  Node* n = find(node);
  if (!n) return error("node " + std::to_string(node) + ": not added");
  const std::int64_t deadline = this->now() + std::chrono::nanoseconds(timeout).count();
  while (!n->status.heard) {
    const std::int64_t now = this->now();
    if (now >= deadline) {
      return error(make_error_code(SdoAbort::timeout),
                   "node " + std::to_string(node) + ": no boot-up or heartbeat within " +
                       std::to_string(timeout.count()) + " ms");
    }
    keepalive(now);
    if (idle_) idle_();
    can::CanFrame f;
    if (!ch_.receive(f, idle_ ? std::chrono::nanoseconds(50'000) : std::chrono::nanoseconds(1'000'000))) {
      handle_frame(f, this->now());
    }
  }
  return {};
}

Result<SdoScript> Master::configuration_script(NodeId node) const {
  const Node* n = find(node);
  if (!n) return error("node " + std::to_string(node) + ": not added");
  const std::string who = "node " + std::to_string(node) + ": ";
  SdoScript script;
  if (n->cfg.heartbeat_producer.count() > 0) {
    const auto ms = static_cast<std::uint16_t>(std::min<std::int64_t>(n->cfg.heartbeat_producer.count(), 0xFFFF));
    script.push_back({od::producer_heartbeat, 0, 2, ms, false, "heartbeat producer"});
  }
  if (n->cfg.master_heartbeat_timeout.count() > 0) {
    if (cfg_.heartbeat_period.count() <= 0 || n->cfg.master_heartbeat_timeout <= cfg_.heartbeat_period) {
      return error(who + "master heartbeat timeout must exceed the master's heartbeat period");
    }
    const auto ms = static_cast<std::uint32_t>(std::min<std::int64_t>(n->cfg.master_heartbeat_timeout.count(), 0xFFFF));
    const std::uint32_t entry = (static_cast<std::uint32_t>(cfg_.node_id) << 16) | ms;
    script.push_back({od::consumer_heartbeat, 1, 4, entry, false, "heartbeat consumer"});
  }
  for (std::uint8_t i = 0; i < 4; ++i) {
    for (const auto dir : {PdoDirection::rpdo, PdoDirection::tpdo}) {
      const Pdo& p = (dir == PdoDirection::rpdo ? n->rpdo : n->tpdo)[i];
      PdoConfig cfg = p.cfg;
      if (!p.enabled) {
        cfg = PdoConfig{};
        cfg.number = static_cast<std::uint8_t>(i + 1);
        cfg.enabled = false;
      }
      if (auto ok = append_pdo_config(script, dir, cfg, node); !ok) {
        return error(who + (dir == PdoDirection::rpdo ? "RPDO " : "TPDO ") + std::to_string(i + 1) + ": " +
                     ok.error().message);
      }
    }
  }
  return script;
}

Status Master::configure(NodeId node) {
  Node* n = find(node);
  if (!n) return error("node " + std::to_string(node) + ": not added");
  auto script = configuration_script(node);
  if (!script) return tl::unexpected(script.error());
  if (auto ok = run_script(*n->sdo, *script); !ok) {
    return error(ok.error().code, "node " + std::to_string(node) + ": " + ok.error().message);
  }
  return {};
}

std::error_code Master::send_nmt(NmtCommand cmd, NodeId target) noexcept {
  const auto f = can::CanFrame::make(cob::nmt, {static_cast<std::uint8_t>(cmd), target});
  const std::error_code ec = ch_.send(f);
  note_tx(ec, target, cob::nmt, now());
  if (ec) return ec;
  for (auto& n : nodes_) {
    if (target != 0 && n->cfg.id != target) continue;
    auto& st = n->status;
    switch (cmd) {
      case NmtCommand::start: st.started = true; break;
      case NmtCommand::stop:
      case NmtCommand::enter_pre_operational: st.started = false; break;
      case NmtCommand::reset_node:
      case NmtCommand::reset_communication:
        // The node goes silent, then sends boot-up: supervise again from there.
        st.started = false;
        st.heard = false;
        st.state = NmtState::unknown;
        n->supervising = false;
        st.heartbeat_lost = false;
        break;
    }
  }
  return {};
}

void Master::push(const MasterEvent& e) noexcept {
  if (ev_size_ == events_.size()) {
    ++counters_.events_dropped;
    return;
  }
  events_[(ev_head_ + ev_size_) % events_.size()] = e;
  ++ev_size_;
}

bool Master::poll_event(MasterEvent& out) noexcept {
  if (ev_size_ == 0) return false;
  out = events_[ev_head_];
  ev_head_ = (ev_head_ + 1) % events_.size();
  --ev_size_;
  return true;
}

void Master::rogue(const can::CanFrame& f, FrameIssue issue, std::int64_t now_ns, DecodeError de, NodeId node) noexcept {
  ++counters_.rogue_frames;
  MasterEvent e;
  e.type = MasterEventType::rogue_frame;
  e.node = node;
  e.time_ns = now_ns;
  e.issue = issue;
  e.decode_error = de;
  e.cob_id = f.id;
  e.dlc = f.dlc;
  push(e);
}

void Master::note_tx(std::error_code ec, NodeId node, std::uint32_t cob, std::int64_t now_ns) noexcept {
  if (!ec) {
    tx_failing_ = false;
    return;
  }
  ++counters_.tx_errors;
  if (tx_failing_) return;  // one event per outage, not one per frame
  tx_failing_ = true;
  MasterEvent e;
  e.type = MasterEventType::tx_failed;
  e.node = node;
  e.time_ns = now_ns;
  e.cob_id = cob;
  e.error = ec;
  push(e);
}

void Master::handle_frame(const can::CanFrame& f, std::int64_t now_ns) noexcept {
  // Configured TPDO COB-IDs first: they may sit anywhere in the identifier space.
  if (!f.extended && !f.rtr && f.id < tpdo_lookup_.size() && tpdo_lookup_[f.id] >= 0) {
    const auto v = tpdo_lookup_[f.id];
    Node& n = *nodes_[static_cast<std::size_t>(v / 4)];
    Pdo& p = n.tpdo[static_cast<std::size_t>(v % 4)];
    if (f.dlc != p.len) return rogue(f, FrameIssue::pdo_length, now_ns, DecodeError::bad_length, n.cfg.id);
    std::copy_n(f.data.begin(), p.len, p.data.begin());
    ++p.count;
    p.time_ns = now_ns;
    ++counters_.pdos_received;
    return;
  }
  const auto m = decode(f);
  if (!m) return rogue(f, FrameIssue::decode_error, now_ns, m.error());
  Node* n = (m->kind == MessageKind::nmt || m->kind == MessageKind::sync || m->kind == MessageKind::time)
                ? nullptr
                : find(m->node);
  switch (m->kind) {
    case MessageKind::heartbeat: {
      if (!n) return rogue(f, FrameIssue::unknown_node, now_ns, {}, m->node);
      auto& st = n->status;
      MasterEvent e;
      e.node = m->node;
      e.time_ns = now_ns;
      if (m->state == NmtState::boot_up) {
        ++st.boot_count;
        st.state = NmtState::pre_operational;  // a node enters pre-operational after boot-up
        st.started = false;
        st.emcy_active = false;
        for (Pdo& p : n->rpdo) p.sent_once = false;  // the node lost them: event-driven RPDOs go out again
        e.type = MasterEventType::boot_up;
        e.state = NmtState::boot_up;
        push(e);
      } else if (m->state != st.state) {
        st.state = m->state;
        e.type = MasterEventType::nmt_state_changed;
        e.state = m->state;
        push(e);
      }
      st.heard = true;
      st.last_heartbeat_ns = now_ns;
      n->supervising = true;
      if (st.heartbeat_lost) {
        st.heartbeat_lost = false;
        e.type = MasterEventType::heartbeat_resumed;
        e.state = st.state;
        push(e);
      }
      return;
    }
    case MessageKind::emcy: {
      if (!n) return rogue(f, FrameIssue::unknown_node, now_ns, {}, m->node);
      auto& st = n->status;
      st.emcy_code = m->emcy_code;
      st.error_register = m->error_register;
      st.emcy_active = (m->emcy_code & 0xFF00) != 0;
      ++st.emcy_count;
      MasterEvent e;
      e.type = MasterEventType::emcy;
      e.node = m->node;
      e.time_ns = now_ns;
      e.emcy_code = m->emcy_code;
      e.error_register = m->error_register;
      e.manufacturer = m->manufacturer;
      push(e);
      return;
    }
    case MessageKind::tpdo:
      // Not in the lookup table: not configured.
      return rogue(f, n ? FrameIssue::unexpected_pdo : FrameIssue::unknown_node, now_ns, {}, m->node);
    case MessageKind::sdo_response:
      if (!n) return rogue(f, FrameIssue::unknown_node, now_ns, {}, m->node);
      (void)n->sdo->on_frame(f, now_ns);
      return;
    case MessageKind::sync:
      if (cfg_.sync_producer) rogue(f, FrameIssue::unexpected_service, now_ns);
      return;
    case MessageKind::time:
      return;
    case MessageKind::nmt:
    case MessageKind::rpdo:
    case MessageKind::sdo_request:
      return rogue(f, FrameIssue::unexpected_service, now_ns, {}, m->node);
  }
}

void Master::check_bus(std::int64_t now_ns) noexcept {
  const can::BusState s = ch_.bus_state();
  const can::CanCounters c = ch_.counters();
  if (c.restarts != last_can_.restarts) {
    MasterEvent e;
    e.type = MasterEventType::bus_restarted;
    e.time_ns = now_ns;
    e.bus = s;
    push(e);
  }
  if (s != last_bus_) {
    MasterEvent e;
    e.type = MasterEventType::bus_state_changed;
    e.time_ns = now_ns;
    e.bus = s;
    push(e);
    last_bus_ = s;
  }
  if (c.rx_overruns != last_can_.rx_overruns) {
    MasterEvent e;
    e.type = MasterEventType::rx_overrun;
    e.time_ns = now_ns;
    push(e);
  }
  last_can_ = c;
}

void Master::read(std::int64_t now_ns) noexcept {
  ++counters_.cycles;
  check_bus(now_ns);
  can::CanFrame f;
  for (std::size_t i = 0; i < cfg_.max_frames_per_read; ++i) {
    if (ch_.receive(f, std::chrono::nanoseconds::zero())) break;
    handle_frame(f, now_ns);
  }
  for (auto& np : nodes_) {
    Node& n = *np;
    n.sdo->poll(now_ns);
    const auto timeout = std::chrono::nanoseconds(n.cfg.heartbeat_timeout).count();
    if (!n.supervising || timeout <= 0 || n.status.heartbeat_lost) continue;
    if (now_ns - n.status.last_heartbeat_ns > timeout) {
      n.status.heartbeat_lost = true;
      MasterEvent e;
      e.type = MasterEventType::heartbeat_lost;
      e.node = n.cfg.id;
      e.time_ns = now_ns;
      e.state = n.status.state;
      push(e);
    }
  }
}

void Master::write(std::int64_t now_ns) noexcept {
  if (ch_.bus_state() == can::BusState::bus_off) return;  // nothing can be sent; read() reported it
  for (auto& np : nodes_) {
    Node& n = *np;
    if (!n.status.started || n.status.heartbeat_lost) continue;
    for (Pdo& p : n.rpdo) {
      if (!p.enabled) continue;
      if (p.cfg.transmission_type >= 254 && p.sent_once &&
          std::equal(p.data.begin(), p.data.begin() + static_cast<std::ptrdiff_t>(p.len), p.last_sent.begin())) {
        continue;  // event-driven RPDO: only on change
      }
      const auto fr = can::CanFrame::make(p.cob, std::span<const std::uint8_t>(p.data.data(), p.len));
      const auto ec = ch_.send(fr);
      note_tx(ec, n.cfg.id, p.cob, now_ns);
      if (!ec) {
        p.last_sent = p.data;
        p.sent_once = true;
        ++counters_.pdos_sent;
      }
    }
  }
  keepalive(now_ns);
  if (cfg_.sync_producer) {
    can::CanFrame sync;
    sync.id = cob::sync;
    const auto ec = ch_.send(sync);
    note_tx(ec, 0, cob::sync, now_ns);
    if (!ec) ++counters_.syncs_sent;
  }
}

void Master::keepalive(std::int64_t now_ns) noexcept {
  const std::int64_t hb = std::chrono::nanoseconds(cfg_.heartbeat_period).count();
  if (hb <= 0 || now_ns - last_own_heartbeat_ns_ < hb) return;
  const auto f = can::CanFrame::make(cob::heartbeat + cfg_.node_id, {static_cast<std::uint8_t>(NmtState::operational)});
  const auto ec = ch_.send(f);
  note_tx(ec, 0, f.id, now_ns);
  if (!ec) {
    last_own_heartbeat_ns_ = now_ns;
    ++counters_.heartbeats_sent;
  }
}

const NodeStatus* Master::status(NodeId node) const noexcept {
  const Node* n = find(node);
  return n ? &n->status : nullptr;
}

std::span<const std::uint8_t> Master::tpdo(NodeId node, std::uint8_t number) const noexcept {
  const Node* n = find(node);
  if (!n || number < 1 || number > 4 || !n->tpdo[number - 1u].enabled) return {};
  const Pdo& p = n->tpdo[number - 1u];
  return {p.data.data(), p.len};
}

std::uint64_t Master::tpdo_count(NodeId node, std::uint8_t number) const noexcept {
  const Node* n = find(node);
  if (!n || number < 1 || number > 4) return 0;
  return n->tpdo[number - 1u].count;
}

std::int64_t Master::tpdo_time(NodeId node, std::uint8_t number) const noexcept {
  const Node* n = find(node);
  if (!n || number < 1 || number > 4) return 0;
  return n->tpdo[number - 1u].time_ns;
}

std::span<std::uint8_t> Master::rpdo(NodeId node, std::uint8_t number) noexcept {
  Node* n = find(node);
  if (!n || number < 1 || number > 4 || !n->rpdo[number - 1u].enabled) return {};
  Pdo& p = n->rpdo[number - 1u];
  return {p.data.data(), p.len};
}

const PdoConfig* Master::rpdo_config(NodeId node, std::uint8_t number) const noexcept {
  const Node* n = find(node);
  if (!n || number < 1 || number > 4 || !n->rpdo[number - 1u].enabled) return nullptr;
  return &n->rpdo[number - 1u].cfg;
}

const PdoConfig* Master::tpdo_config(NodeId node, std::uint8_t number) const noexcept {
  const Node* n = find(node);
  if (!n || number < 1 || number > 4 || !n->tpdo[number - 1u].enabled) return nullptr;
  return &n->tpdo[number - 1u].cfg;
}

}  // namespace rehab::canopen
