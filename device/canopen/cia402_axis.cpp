#include "device/canopen/cia402_axis.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>

#include "device/canopen/can_frame.hpp"

namespace rehab::canopen {

using namespace cia402;

std::string_view to_string(AxisFaultKind k) noexcept {
  switch (k) {
    case AxisFaultKind::none: return "none";
    case AxisFaultKind::drive_fault: return "drive fault";
    case AxisFaultKind::emcy: return "drive emergency (EMCY)";
    case AxisFaultKind::heartbeat_lost: return "heartbeat lost";
    case AxisFaultKind::node_rebooted: return "node rebooted";
    case AxisFaultKind::pdo_timeout: return "no process data (TPDO timeout)";
    case AxisFaultKind::bus_off: return "CAN bus-off";
  }
  return "unknown";
}

std::string_view to_string(ResetOutcome r) noexcept {
  switch (r) {
    case ResetOutcome::none: return "not tried";
    case ResetOutcome::in_progress: return "in progress";
    case ResetOutcome::cleared: return "cleared";
    case ResetOutcome::refused_node_silent: return "refused: the node is silent (heartbeat lost)";
    case ResetOutcome::refused_node_rebooted: return "refused: the node rebooted and must be configured again";
    case ResetOutcome::refused_bus_off: return "refused: the CAN controller is bus-off";
    case ResetOutcome::drive_stayed_in_fault:
      return "the drive stayed in fault after the fault reset (its cause is still present)";
    case ResetOutcome::fault_reaction_timeout: return "the drive did not finish its fault reaction";
    case ResetOutcome::emcy_not_withdrawn: return "the drive's EMCY is still active (no error-reset EMCY 0x0000)";
    case ResetOutcome::reconfigure_failed: return "re-configuring the rebooted node failed";
  }
  return "unknown";
}

Cia402Axis::Cia402Axis(Master& master, DriveConfig cfg)
    : master_(master), cfg_(std::move(cfg)), scale_(cfg_), mode_(cfg_.mode) {
  rpdo2_has_target_ = cfg_.mode == Mode::interpolated_position || cfg_.mode == Mode::cyclic_sync_torque;
  csp_layout_ = cfg_.mode == Mode::cyclic_sync_position;
}

NodeConfig Cia402Axis::node_config() const {
  NodeConfig n;
  n.id = cfg_.node;
  n.heartbeat_producer = cfg_.heartbeat_producer;
  n.heartbeat_timeout = cfg_.heartbeat_timeout;
  n.master_heartbeat_timeout = cfg_.master_heartbeat_timeout;
  PdoConfig r1;
  r1.number = 1;
  r1.transmission_type = kPdoSyncEvery;
  PdoConfig r2;
  r2.number = 2;
  r2.transmission_type = kPdoEventDriven;
  if (csp_layout_) {
    // Position and velocity fill the 8 bytes of the cyclic frame; the
    // controlword changes only on state changes and goes when it does.
    r1.map(obj::target_position, 0, 32).map(obj::velocity_offset, 0, 32);
    r2.map(obj::controlword, 0, 16);
  } else {
    r1.map(obj::controlword, 0, 16);
    switch (cfg_.mode) {
      case Mode::interpolated_position: r1.map(obj::ip_data_record, 1, 32); break;
      case Mode::cyclic_sync_torque: r1.map(obj::target_torque, 0, 16); break;
      default: r1.map(obj::target_position, 0, 32); break;
    }
  }
  r2.map(obj::modes_of_operation, 0, 8);
  if (rpdo2_has_target_) r2.map(obj::target_position, 0, 32);
  PdoConfig t1;
  t1.number = 1;
  t1.transmission_type = kPdoSyncEvery;
  t1.map(obj::statusword, 0, 16).map(obj::position_actual, 0, 32).map(obj::torque_actual, 0, 16);
  PdoConfig t2;
  t2.number = 2;
  t2.transmission_type = cfg_.tpdo2_every_n_sync;
  t2.map(obj::velocity_actual, 0, 32).map(obj::modes_display, 0, 8);
  n.rpdos = {r1, r2};
  n.tpdos = {t1, t2};
  return n;
}

Status Cia402Axis::add_to_master() {
  if (auto ok = validate(cfg_); !ok) return ok;
  if (auto ok = master_.add_node(node_config()); !ok) return ok;
  SdoScript s;
  s.push_back({obj::modes_of_operation, 0, 1, static_cast<std::uint8_t>(static_cast<std::int8_t>(cfg_.mode)), false,
               "mode of operation"});
  if (cfg_.mode == Mode::interpolated_position || cfg_.mode == Mode::cyclic_sync_position ||
      cfg_.mode == Mode::cyclic_sync_torque) {
    // Period as value * 10^index s: whole milliseconds when possible, else 100 us steps.
    const auto us = cfg_.cycle_period.count();
    const bool ms = us % 1000 == 0 && us / 1000 <= 255;
    const auto value = static_cast<std::uint8_t>(ms ? us / 1000 : std::min<std::int64_t>(us / 100, 255));
    const auto index = static_cast<std::int8_t>(ms ? -3 : -4);
    s.push_back({obj::ip_time_period, 1, 1, value, false, "interpolation period"});
    s.push_back({obj::ip_time_period, 2, 1, static_cast<std::uint8_t>(index), false, "interpolation period"});
  }
  s.push_back({obj::quick_stop_option, 0, 2, static_cast<std::uint16_t>(cfg_.quick_stop_option), false,
               "quick stop option"});
  s.push_back({obj::rated_torque, 0, 4, static_cast<std::uint32_t>(std::lround(cfg_.rated_torque_Nm * 1000.0)), false,
               "rated torque"});
  if (cfg_.following_error_window_counts > 0) {
    s.push_back({obj::following_error_window, 0, 4, cfg_.following_error_window_counts, false, "following error window"});
  }
  const auto pv = static_cast<std::uint32_t>(std::abs(scale_.velocity_counts(cfg_.homing_velocity)));
  s.push_back({obj::profile_velocity, 0, 4, std::max<std::uint32_t>(pv, 1), false, "profile velocity"});
  auto node = master_.configuration_script(cfg_.node);
  if (!node) return tl::unexpected(node.error());
  s.insert(s.end(), node->begin(), node->end());
  if (cfg_.eds) {
    // Nothing is written that the drive's EDS does not have, or has read-only.
    const Eds& eds = *cfg_.eds;
    const std::string who = "drive '" + cfg_.joint + "' (node " + std::to_string(cfg_.node) + ")";
    if (const EdsEntry* t = eds.find(od::device_type, 0); t && t->default_value && (*t->default_value & 0xFFFF) != 402) {
      return error(eds.source + ":" + std::to_string(t->line) + ": " + who + ": device type " + t->default_text +
                   " is not a CiA 402 drive");
    }
    const auto mode = static_cast<int>(cfg_.mode);
    if (const EdsEntry* m = eds.find(obj::supported_modes, 0);
        m && m->default_value && mode >= 1 && mode <= 32 && ((*m->default_value >> (mode - 1)) & 1) == 0) {
      return error(eds.source + ":" + std::to_string(m->line) + ": " + who + ": supported drive modes 0x6502 = " +
                   m->default_text + " do not include mode " + std::to_string(mode) + " (" +
                   std::string(cia402::to_string(cfg_.mode)) + ") of the bus configuration");
    }
    if (auto ok = check_script(eds, s, cfg_.node); !ok) return error(who + ": " + ok.error().message);
  }
  script_ = std::move(s);
  return {};
}

Status Cia402Axis::configure() {
  if (auto ok = validate(cfg_); !ok) return ok;
  SdoClient& sdo = master_.sdo(cfg_.node);
  const std::string who = "drive '" + cfg_.joint + "' (node " + std::to_string(cfg_.node) + "): ";
  // Refuse a node that is not a CiA 402 drive before writing anything to it.
  auto type = sdo.read<std::uint32_t>(od::device_type, 0);
  if (!type) return error(type.error().code, who + "device type: " + type.error().message);
  if ((*type & 0xFFFF) != 402) {
    return error(make_error_code(SdoAbort::incompatible_device), who + "device type 0x" + [&] {
      char b[16];
      std::snprintf(b, sizeof b, "%08X", *type);
      return std::string(b);
    }() + " is not a CiA 402 drive");
  }
  if (script_.empty()) return error(who + "not added to the master (add_to_master)");
  runner_.cancel();  // a blocking configuration replaces one running on the cycle path
  reconf_ = Reconf::idle;
  resetting_ = false;
  if (auto ok = run_script(sdo, script_); !ok) return error(ok.error().code, who + ok.error().message);
  const NodeStatus* st = master_.status(cfg_.node);
  configured_boot_count_ = st ? st->boot_count : 0;
  seen_boot_count_ = configured_boot_count_;
  fault_ = {};
  feedback_ = false;
  last_tpdo1_count_ = master_.tpdo_count(cfg_.node, 1);
  last_tpdo1_sync_ = master_.counters().syncs_sent;
  return {};
}

bool Cia402Axis::position_mode() const noexcept {
  return mode_ == Mode::interpolated_position || mode_ == Mode::cyclic_sync_position;
}

void Cia402Axis::latch(AxisFaultKind k, std::int64_t now_ns) noexcept {
  // Keep the first cause, except that a missing-PDO fault (the fastest
  // symptom of a lost node) is refined once the real cause is known.
  const bool refine = fault_.kind == AxisFaultKind::pdo_timeout &&
                      (k == AxisFaultKind::heartbeat_lost || k == AxisFaultKind::bus_off || k == AxisFaultKind::node_rebooted);
  if (fault_ && !refine) return;
  fault_.kind = k;
  fault_.time_ns = now_ns;
  if (const NodeStatus* st = master_.status(cfg_.node)) {
    fault_.emcy_code = st->emcy_code;
    fault_.emcy_class = classify_emcy(st->emcy_code);
  }
  want_enable_ = false;
  want_quick_stop_ = false;
}

void Cia402Axis::read(std::int64_t now_ns) noexcept {
  const NodeStatus* st = master_.status(cfg_.node);
  if (!st) return;
  const auto t1 = master_.tpdo(cfg_.node, 1);
  const std::uint64_t n1 = master_.tpdo_count(cfg_.node, 1);
  const std::uint64_t syncs = master_.counters().syncs_sent;
  if (n1 != last_tpdo1_count_ && t1.size() >= 8) {
    last_tpdo1_count_ = n1;
    last_tpdo1_sync_ = syncs;
    feedback_ = true;
    statusword_ = can::get_u16(&t1[0]);
    position_counts_ = static_cast<std::int32_t>(can::get_u32(&t1[2]));
    effort_ = scale_.effort(static_cast<std::int16_t>(can::get_u16(&t1[6])));
    position_ = scale_.position(position_counts_);
    state_ = decode_statusword(statusword_);
    sample_ns_ = sync_ns_;
  }
  const auto t2 = master_.tpdo(cfg_.node, 2);
  if (t2.size() >= 5 && master_.tpdo_count(cfg_.node, 2) > 0) {
    velocity_ = scale_.velocity(static_cast<std::int32_t>(can::get_u32(&t2[0])));
    mode_display_ = static_cast<std::int8_t>(t2[4]);
  }
  if (st->boot_count != seen_boot_count_) {
    // A boot-up: the drive restarted in "not ready to switch on"; what it
    // reported before (also a TPDO that arrived just before the boot-up) is void.
    seen_boot_count_ = st->boot_count;
    state_ = State::not_ready_to_switch_on;
    statusword_ = 0;
  }

  // A fault reset completes when the drive has left fault and withdrawn its EMCY.
  const bool drive_faulted = state_ == State::fault || state_ == State::fault_reaction_active;
  if (resetting_ && reconf_ == Reconf::idle) {
    if (!drive_faulted && !st->emcy_active) {
      fault_ = {};
      resetting_ = false;
      reset_phase_ = ResetPhase::idle;
      last_reset_ = ResetOutcome::cleared;
    } else if (reset_phase_ == ResetPhase::idle) {
      // The pulse ended (write()) and the drive did not reset: the fault stays latched.
      resetting_ = false;
      last_reset_ = state_ == State::fault                   ? ResetOutcome::drive_stayed_in_fault
                    : state_ == State::fault_reaction_active ? ResetOutcome::fault_reaction_timeout
                                                             : ResetOutcome::emcy_not_withdrawn;
    }
  }
  // Supervision, most specific cause first.
  if (master_.channel().bus_state() == can::BusState::bus_off) latch(AxisFaultKind::bus_off, now_ns);
  if (st->heartbeat_lost) latch(AxisFaultKind::heartbeat_lost, now_ns);
  if (st->boot_count != configured_boot_count_) latch(AxisFaultKind::node_rebooted, now_ns);
  if (!resetting_) {
    if (st->emcy_active) latch(AxisFaultKind::emcy, now_ns);
    if (feedback_ && drive_faulted) latch(AxisFaultKind::drive_fault, now_ns);
  }
  // Counted in SYNCs, not in time: a pause of the loop (lifecycle call) is not a timeout.
  if (st->started && feedback_ && syncs - last_tpdo1_sync_ > kMaxSyncsWithoutTpdo) {
    latch(AxisFaultKind::pdo_timeout, now_ns);
  }
}

double Cia402Axis::position_at(std::int64_t now_ns) const noexcept {
  if (sample_ns_ < 0 || now_ns <= sample_ns_) return position_;
  const double period_s = static_cast<double>(cfg_.cycle_period.count()) * 1e-6;
  const double dt = std::min(static_cast<double>(now_ns - sample_ns_) * 1e-9, 4.0 * period_s);
  return position_ + velocity_ * dt;
}

void Cia402Axis::enable() noexcept {
  if (fault_ && !resetting_) return;  // re-arm needs fault_reset() first
  want_enable_ = true;
  want_quick_stop_ = false;
}
void Cia402Axis::disable() noexcept {
  want_enable_ = false;
  want_quick_stop_ = false;
}
void Cia402Axis::quick_stop() noexcept {
  want_quick_stop_ = true;
  want_enable_ = false;
}

bool Cia402Axis::needs_configuration() const noexcept {
  const NodeStatus* st = master_.status(cfg_.node);
  return st && st->boot_count != configured_boot_count_;
}

int Cia402Axis::fault_reaction_cycles() const noexcept {
  const std::int64_t us = std::max<std::int64_t>(cfg_.cycle_period.count(), 1);
  return static_cast<int>(std::clamp<std::int64_t>(2'000'000 / us, kResetLagCycles, 100'000));
}

void Cia402Axis::fault_reset() noexcept {
  const NodeStatus* st = master_.status(cfg_.node);
  if (st && st->boot_count != configured_boot_count_ && master_.channel().bus_state() != can::BusState::bus_off) {
    // The node is back (its boot-up) but lost its configuration: configure it
    // again on the cycle path. Its heartbeat may have lapsed meanwhile (a
    // booted node produces none until 0x1017 is written): the SDO transfers
    // tell whether it answers.
    if (reconf_ != Reconf::idle) return;  // already at it
    if (script_.empty()) {
      last_reset_ = ResetOutcome::refused_node_rebooted;
      return;
    }
    runner_.start(script_);
    reconf_ = Reconf::sdo;
    reconf_boot_count_ = st->boot_count;
    reconf_cycles_ = 0;
    reset_phase_ = ResetPhase::idle;
    resetting_ = true;
    want_quick_stop_ = false;
    last_reset_ = ResetOutcome::in_progress;
    return;
  }
  // A fault whose cause persists stays latched (e.g. the node is still silent).
  if (st && st->heartbeat_lost) {
    last_reset_ = ResetOutcome::refused_node_silent;
    return;
  }
  if (master_.channel().bus_state() == can::BusState::bus_off) {
    last_reset_ = ResetOutcome::refused_bus_off;
    return;
  }
  want_quick_stop_ = false;
  if (resetting_ && reset_phase_ != ResetPhase::idle) return;  // a pulse is already running
  const bool drive_faulted = state_ == State::fault || state_ == State::fault_reaction_active;
  if (!drive_faulted && !(st && st->emcy_active)) {
    fault_ = {};  // nothing to reset on the drive (e.g. a PDO timeout that has ended)
    resetting_ = false;
    reset_phase_ = ResetPhase::idle;
    last_reset_ = ResetOutcome::cleared;
    return;
  }
  // The drive is in fault, still in fault reaction, or has sent an EMCY
  // whose fault state our last statusword does not show yet: in every case
  // the pulse starts with bit 7 low and raises it once the drive is in fault.
  resetting_ = true;
  reset_phase_ = ResetPhase::wait_fault;
  reset_cycles_ = 0;
  last_reset_ = ResetOutcome::in_progress;
}

void Cia402Axis::set_position_target(double joint, double velocity) noexcept {
  if (!std::isfinite(joint)) {
    ++limited_;
    return;
  }
  const double c = std::clamp(joint, cfg_.position_min, cfg_.position_max);
  if (c != joint) ++limited_;
  target_ = c;
  // At a position limit the set-point stands still: no velocity beyond it.
  const double v = std::isfinite(velocity) && c == joint ? velocity : 0.0;
  velocity_target_ = std::clamp(v, -cfg_.max_velocity, cfg_.max_velocity);
}

void Cia402Axis::set_effort_target(double e) noexcept {
  if (!std::isfinite(e)) {
    ++limited_;
    effort_target_ = 0;
    return;
  }
  const double c = std::clamp(e, -cfg_.max_effort, cfg_.max_effort);
  if (c != e) ++limited_;
  effort_target_ = c;
}

void Cia402Axis::move_to(double joint) noexcept {
  if (!std::isfinite(joint)) {
    ++limited_;
    return;
  }
  pp_target_ = std::clamp(joint, cfg_.position_min, cfg_.position_max);
  if (pp_target_ != joint) ++limited_;
  mode_ = Mode::profile_position;
  pp_phase_ = 1;
}

void Cia402Axis::set_mode(Mode m) noexcept {
  if (m == mode_) return;
  mode_ = m;
  commanded_ = position_;  // no jump when a cyclic mode takes over
  target_ = position_;
}

void Cia402Axis::step_reconfigure(std::int64_t now_ns) noexcept {
  const NodeStatus* st = master_.status(cfg_.node);
  auto fail = [this] {
    reconf_ = Reconf::idle;
    runner_.cancel();
    resetting_ = false;
    last_reset_ = ResetOutcome::reconfigure_failed;  // the node_rebooted latch stays
  };
  if (st == nullptr || master_.channel().bus_state() == can::BusState::bus_off) return fail();
  switch (reconf_) {
    case Reconf::idle: return;
    case Reconf::sdo:
      if (runner_.step(master_.sdo(cfg_.node), now_ns)) return;
      if (runner_.result()) return fail();
      if (master_.send_nmt(NmtCommand::start, cfg_.node)) return fail();
      reconf_tpdo1_ = master_.tpdo_count(cfg_.node, 1);
      reconf_cycles_ = 0;
      reconf_ = Reconf::wait_feedback;
      return;
    case Reconf::wait_feedback:
      if (master_.tpdo_count(cfg_.node, 1) == reconf_tpdo1_) {
        if (++reconf_cycles_ > kReconfFeedbackCycles) fail();
        return;
      }
      // Configured and sending process data again: the latch clears (a
      // further boot-up since the start latches it again in read()).
      configured_boot_count_ = reconf_boot_count_;
      fault_ = {};
      reconf_ = Reconf::idle;
      resetting_ = false;
      last_reset_ = ResetOutcome::cleared;
      last_tpdo1_sync_ = master_.counters().syncs_sent;
      return;
  }
}

void Cia402Axis::write(std::int64_t now_ns) noexcept {
  sync_ns_ = now_ns;  // Master::write() sends the SYNC right after the axes' write()
  if (reconf_ != Reconf::idle) step_reconfigure(now_ns);
  auto r1 = master_.rpdo(cfg_.node, 1);
  auto r2 = master_.rpdo(cfg_.node, 2);
  if (r1.size() < (csp_layout_ ? 8u : 4u) || r2.size() < (csp_layout_ ? 3u : 1u)) return;

  // Power command.
  Command cmd = Command::none;
  std::uint16_t word = 0;
  if (reset_phase_ != ResetPhase::idle) {
    // Fault reset is a rising edge of bit 7 seen by the drive in fault. Every
    // phase is bounded; when the pulse ends read() clears the latch or keeps
    // it with the reason (last_reset()).
    const bool in_fault = state_ == State::fault;
    const bool in_reaction = state_ == State::fault_reaction_active;
    auto next = [this](ResetPhase p) {
      reset_phase_ = p;
      reset_cycles_ = 0;
    };
    ++reset_cycles_;
    word = 0;  // bit 7 low; the other bits: disable voltage (no power while resetting)
    switch (reset_phase_) {
      case ResetPhase::wait_fault:
        // Raise bit 7 only once the drive is in fault: an edge during fault
        // reaction active is lost. This cycle still sends it low.
        if (in_fault) next(ResetPhase::edge);
        else if (reset_cycles_ > (in_reaction ? fault_reaction_cycles() : kResetLagCycles)) next(ResetPhase::idle);
        break;
      case ResetPhase::edge:
        if (!in_fault && !in_reaction) {
          next(ResetPhase::wait_clear);  // reset accepted (transition 15)
        } else if (reset_cycles_ > kResetEdgeCycles) {
          next(ResetPhase::idle);  // the drive ignores the reset: its cause persists
        } else {
          word = cw::fault_reset;
        }
        break;
      case ResetPhase::wait_clear:
        // read() ends the pulse when the EMCY is withdrawn; some drives send the
        // error-reset EMCY a little after the statusword.
        if (in_fault || in_reaction || reset_cycles_ > kResetLagCycles) next(ResetPhase::idle);
        break;
      case ResetPhase::idle: break;
    }
  }
  if (reset_phase_ == ResetPhase::idle) {
    if (want_quick_stop_) {
      cmd = (state_ == State::operation_enabled || state_ == State::quick_stop_active) ? Command::quick_stop
                                                                                       : next_command(state_, false);
    } else {
      cmd = next_command(state_, want_enable_ && !fault_ && !resetting_);
    }
    word = controlword_for(cmd);
  }

  const bool running = state_ == State::operation_enabled && cmd == Command::enable_operation;
  double velocity_ff = 0.0;  // CSP: the velocity offset sent with the set-point
  if (!running) {
    // Track the actual position so that enabling never causes a jump.
    commanded_ = position_;
    if (!position_mode() || state_ != State::operation_enabled) target_ = std::clamp(position_, cfg_.position_min, cfg_.position_max);
  } else if (position_mode()) {
    const double period_s = static_cast<double>(cfg_.cycle_period.count()) * 1e-6;
    const double max_step = cfg_.max_velocity * period_s;
    const double step = std::clamp(target_ - commanded_, -max_step, max_step);
    if (step != target_ - commanded_) {
      ++limited_;
      velocity_ff = step / period_s;  // the set-point moves at the slew limit
    } else {
      velocity_ff = velocity_target_;
    }
    commanded_ += step;
  }
  if (running) {
    if (mode_ == Mode::interpolated_position) word |= cw::op_specific_4;  // enable ip mode
    if (mode_ == Mode::profile_position && pp_phase_ != 0) {
      // Set-point handshake: bit 4 low until the drive reports mode 1 (IP
      // used bit 4 too, and the drive takes the set-point on its rising
      // edge), then high until the drive acknowledges with statusword bit 12.
      const bool in_pp = mode_display_ == static_cast<std::int8_t>(Mode::profile_position);
      if (pp_phase_ == 1) {
        if (in_pp && !(statusword_ & sw::op_specific_12)) pp_phase_ = 2;
      } else {
        word |= cw::op_specific_4 | cw::op_specific_5;  // new set-point, change immediately
        if (in_pp && (statusword_ & sw::op_specific_12)) pp_phase_ = 0;
      }
    }
  }
  controlword_ = word;

  if (csp_layout_) {
    // RPDO1: set-point + velocity feed-forward (none during a profile move); RPDO2: controlword + mode.
    const bool csp = running && mode_ == Mode::cyclic_sync_position;
    can::put_u32(&r1[0], static_cast<std::uint32_t>(
                             scale_.position_counts(mode_ == Mode::profile_position ? pp_target_ : commanded_)));
    can::put_u32(&r1[4], static_cast<std::uint32_t>(csp ? scale_.velocity_counts(velocity_ff) : 0));
    can::put_u16(&r2[0], word);
    r2[2] = static_cast<std::uint8_t>(static_cast<std::int8_t>(mode_));
    return;
  }
  // RPDO1: controlword + cyclic target of the configured mode.
  can::put_u16(&r1[0], word);
  switch (cfg_.mode) {
    case Mode::cyclic_sync_torque:
      can::put_u16(&r1[2], static_cast<std::uint16_t>(running && mode_ == Mode::cyclic_sync_torque
                                                           ? scale_.effort_permille(effort_target_)
                                                           : std::int16_t{0}));
      break;
    case Mode::profile_position:
      can::put_u32(&r1[2], static_cast<std::uint32_t>(scale_.position_counts(pp_target_)));
      break;
    default:
      // IP / CSP: the slew-limited set-point; during a profile move (CSP config) the move target.
      can::put_u32(&r1[2], static_cast<std::uint32_t>(
                               scale_.position_counts(mode_ == Mode::profile_position ? pp_target_ : commanded_)));
      break;
  }
  // RPDO2: mode of operation (+ profile target).
  r2[0] = static_cast<std::uint8_t>(static_cast<std::int8_t>(mode_));
  if (rpdo2_has_target_ && r2.size() >= 5) can::put_u32(&r2[1], static_cast<std::uint32_t>(scale_.position_counts(pp_target_)));
}

}  // namespace rehab::canopen
