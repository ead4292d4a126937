#include "device/canopen/sim_drive.hpp"

#include <algorithm>
#include <cmath>

#include "device/canopen/can_frame.hpp"
#include "device/canopen/emcy.hpp"
#include "device/canopen/frame_decoder.hpp"
#include "device/canopen/virtual_can.hpp"
#include "device/core/clock.hpp"
#include "device/core/units.hpp"

namespace rehab::canopen {

using namespace cia402;

namespace {
constexpr std::uint32_t bit(SimFault f) { return 1u << static_cast<unsigned>(f); }
constexpr std::uint8_t kRegGeneric = 0x01, kRegCurrent = 0x02, kRegManufacturer = 0x80;

bool valid_transmission_type(std::uint8_t t) { return t <= 240 || t == 254 || t == 255; }
}  // namespace

SimDrive::SimDrive(std::unique_ptr<can::CanChannel> channel, SimDriveParams params)
    : ch_(std::move(channel)), p_(std::move(params)) {
  x_ = ref_ = seg_from_ = seg_to_ = pp_target_ = p_.initial_position_counts;
  pos_ = x_;
  build_od();
}

SimDrive::~SimDrive() = default;

void SimDrive::send(std::uint32_t cob, std::span<const std::uint8_t> bytes) {
  (void)ch_->send(can::CanFrame::make(cob, bytes));
}

void SimDrive::build_od() {
  od_ = ObjectDictionary{};
  pdo_dirty_ = true;
  od_.add<std::uint32_t>(od::device_type, 0, Access::const_, kDeviceTypeServo);
  od_.add<std::uint8_t>(od::error_register, 0, Access::ro, 0, true);
  od_.add_string(od::device_name, 0, Access::const_, p_.name, p_.name.size());
  od_.add<std::uint16_t>(od::producer_heartbeat, 0, Access::rw, 0);
  od_.add<std::uint8_t>(od::consumer_heartbeat, 0, Access::const_, 1);
  auto& consumer = od_.add<std::uint32_t>(od::consumer_heartbeat, 1, Access::rw, 0);
  consumer.on_write = [this](std::span<const std::uint8_t> d) -> std::error_code {
    const std::uint32_t v = can::get_u32(d.data());
    const unsigned id = (v >> 16) & 0xFF;
    if ((v & 0xFFFF) != 0 && (id == 0 || id > 127 || id == p_.node)) return SdoAbort::invalid_value;
    consumer_seen_ = false;  // monitoring starts with the first heartbeat
    return {};
  };
  od_.add<std::uint8_t>(od::identity, 0, Access::const_, 4);
  od_.add<std::uint32_t>(od::identity, 1, Access::const_, p_.vendor_id);
  od_.add<std::uint32_t>(od::identity, 2, Access::const_, p_.product_code);
  od_.add<std::uint32_t>(od::identity, 3, Access::const_, 0x0001'0000);
  od_.add<std::uint32_t>(od::identity, 4, Access::const_, 0x1000u + p_.node);
  // A writable visible string for segmented downloads (manufacturer area).
  od_.add_string(0x2000, 0, Access::rw, "", 64);

  for (std::uint16_t n = 0; n < 4; ++n) {
    const auto rcomm = static_cast<std::uint16_t>(od::rpdo_comm + n);
    const auto rmap = static_cast<std::uint16_t>(od::rpdo_map + n);
    const auto tcomm = static_cast<std::uint16_t>(od::tpdo_comm + n);
    const auto tmap = static_cast<std::uint16_t>(od::tpdo_map + n);
    // Predefined connection set; only PDO 1 valid by default (CiA 402 habit).
    const std::uint32_t rdef = cob::rpdo(n + 1u, p_.node) | (n == 0 ? 0u : cob::pdo_invalid);
    const std::uint32_t tdef = cob::tpdo(n + 1u, p_.node) | (n == 0 ? 0u : cob::pdo_invalid);
    struct PdoObjects {
      std::uint16_t comm, map;
      std::uint32_t def;
      bool is_rpdo;
    };
    for (const PdoObjects o : {PdoObjects{rcomm, rmap, rdef, true}, PdoObjects{tcomm, tmap, tdef, false}}) {
      const std::uint16_t comm = o.comm, map = o.map;
      const std::uint32_t def = o.def;
      const bool is_rpdo = o.is_rpdo;
      od_.add<std::uint8_t>(comm, 0, Access::const_, is_rpdo ? 2 : 5);
      auto& cob_e = od_.add<std::uint32_t>(comm, 1, Access::rw, def);
      cob_e.on_write = [this, comm](std::span<const std::uint8_t> d) -> std::error_code {
        const std::uint32_t now_v = od_.get<std::uint32_t>(comm, 1);
        const std::uint32_t new_v = can::get_u32(d.data());
        // The COB-ID of a valid PDO may not change (CiA 301): invalidate first.
        if (!(now_v & cob::pdo_invalid) && !(new_v & cob::pdo_invalid) && (now_v & 0x7FF) != (new_v & 0x7FF)) {
          return SdoAbort::invalid_value;
        }
        if (new_v & 0x2000'0000u) return SdoAbort::invalid_value;  // 29-bit COB-IDs not supported
        pdo_dirty_ = true;
        return {};
      };
      auto& type_e = od_.add<std::uint8_t>(comm, 2, Access::rw, 255);
      type_e.on_write = [this](std::span<const std::uint8_t> d) -> std::error_code {
        if (!valid_transmission_type(d[0])) return SdoAbort::invalid_value;
        pdo_dirty_ = true;
        return {};
      };
      if (!is_rpdo) {
        od_.add<std::uint16_t>(comm, 3, Access::rw, 0);  // inhibit time (not used)
        od_.add<std::uint16_t>(comm, 5, Access::rw, 0);  // event timer (not used); sub 4 is reserved
      }
      auto& count_e = od_.add<std::uint8_t>(map, 0, Access::rw, 0);
      count_e.on_write = [this, comm, map](std::span<const std::uint8_t> d) -> std::error_code {
        if (!(od_.get<std::uint32_t>(comm, 1) & cob::pdo_invalid)) return SdoAbort::invalid_value;
        const std::uint8_t n_entries = d[0];
        if (n_entries > 8) return SdoAbort::invalid_value;
        unsigned bits = 0;
        for (std::uint8_t i = 1; i <= n_entries; ++i) {
          const std::uint32_t m = od_.get<std::uint32_t>(map, i);
          const OdEntry* e = od_.find(static_cast<std::uint16_t>(m >> 16), static_cast<std::uint8_t>((m >> 8) & 0xFF));
          if (!e) return SdoAbort::no_object;
          if (!e->mappable) return SdoAbort::not_mappable;
          if ((m & 0xFF) != e->value.size() * 8) return SdoAbort::length_mismatch;
          bits += m & 0xFF;
        }
        if (bits > 64) return SdoAbort::pdo_too_long;
        pdo_dirty_ = true;
        return {};
      };
      for (std::uint8_t s = 1; s <= 8; ++s) {
        auto& ent = od_.add<std::uint32_t>(map, s, Access::rw, 0);
        ent.on_write = [this, map](std::span<const std::uint8_t> d) -> std::error_code {
          if (od_.get<std::uint8_t>(map, 0) != 0) return SdoAbort::invalid_value;  // clear the count first
          const std::uint32_t m = can::get_u32(d.data());
          const OdEntry* e = od_.find(static_cast<std::uint16_t>(m >> 16), static_cast<std::uint8_t>((m >> 8) & 0xFF));
          if (!e) return SdoAbort::no_object;
          if (!e->mappable) return SdoAbort::not_mappable;
          return {};
        };
      }
    }
  }
  // Default mapping: RPDO1 = controlword, TPDO1 = statusword.
  od_.set<std::uint32_t>(od::rpdo_map, 1, 0x6040'0010u);
  od_.set<std::uint8_t>(od::rpdo_map, 0, 1);
  od_.set<std::uint32_t>(od::tpdo_map, 1, 0x6041'0010u);
  od_.set<std::uint8_t>(od::tpdo_map, 0, 1);

  // CiA 402.
  od_.add<std::uint16_t>(obj::error_code, 0, Access::ro, 0, true);
  od_.add<std::uint16_t>(obj::controlword, 0, Access::rw, 0, true);
  od_.add<std::uint16_t>(obj::statusword, 0, Access::ro, 0, true);
  auto& qs = od_.add<std::int16_t>(obj::quick_stop_option, 0, Access::rw, 6);
  qs.on_write = [](std::span<const std::uint8_t> d) -> std::error_code {
    const auto v = static_cast<std::int16_t>(can::get_u16(d.data()));
    return (v < 0 || v > 8) ? std::error_code(SdoAbort::invalid_value) : std::error_code{};
  };
  auto& mode = od_.add<std::int8_t>(obj::modes_of_operation, 0, Access::rw, 0, true);
  mode.on_write = [](std::span<const std::uint8_t> d) -> std::error_code {
    const auto m = static_cast<std::int8_t>(d[0]);
    return (m == 0 || is_supported(m)) ? std::error_code{} : std::error_code(SdoAbort::invalid_value);
  };
  od_.add<std::int8_t>(obj::modes_display, 0, Access::ro, 0, true);
  od_.add<std::int32_t>(obj::position_actual, 0, Access::ro, 0, true);
  od_.add<std::uint32_t>(obj::following_error_window, 0, Access::rw, 20000);
  od_.add<std::uint16_t>(obj::following_error_timeout, 0, Access::rw, 10);
  od_.add<std::uint32_t>(obj::position_window, 0, Access::rw, 50);
  od_.add<std::int32_t>(obj::velocity_actual, 0, Access::ro, 0, true);
  od_.add<std::int16_t>(obj::target_torque, 0, Access::rw, 0, true);
  od_.add<std::uint16_t>(obj::max_torque, 0, Access::rw, 3000, true);
  od_.add<std::uint32_t>(obj::rated_torque, 0, Access::rw, 1000);
  od_.add<std::int16_t>(obj::torque_actual, 0, Access::ro, 0, true);
  od_.add<std::int32_t>(obj::target_position, 0, Access::rw, 0, true);
  od_.add<std::int32_t>(obj::velocity_offset, 0, Access::rw, 0, true);
  od_.add<std::uint32_t>(obj::profile_velocity, 0, Access::rw, 10000, true);
  od_.add<std::uint32_t>(obj::profile_acceleration, 0, Access::rw, 100000, true);
  od_.add<std::uint8_t>(obj::ip_data_record, 0, Access::const_, 1);
  od_.add<std::int32_t>(obj::ip_data_record, 1, Access::rw, 0, true);
  od_.add<std::uint8_t>(obj::ip_time_period, 0, Access::const_, 2);
  od_.add<std::uint8_t>(obj::ip_time_period, 1, Access::rw, 1);
  auto& ipi = od_.add<std::int8_t>(obj::ip_time_period, 2, Access::rw, -3);
  ipi.on_write = [](std::span<const std::uint8_t> d) -> std::error_code {
    const auto i = static_cast<std::int8_t>(d[0]);
    return (i < -6 || i > 0) ? std::error_code(SdoAbort::invalid_value) : std::error_code{};
  };
  od_.add<std::uint32_t>(obj::supported_modes, 0, Access::const_, 0x0000'02C1u);  // PP, IP, CSP, CST
}

void SimDrive::reboot(std::int64_t now_ns) {
  build_od();
  sdo_.reset();
  consumer_seen_ = false;
  nmt_ = NmtState::pre_operational;
  state_ = State::not_ready_to_switch_on;
  powered_ = true;
  last_hb_ns_ = now_ns;
  last_ns_ = now_ns;
  sync_count_ = 0;
  ref_ = seg_from_ = seg_to_ = x_;
  vref_ = 0;
  pp_active_ = false;
  last_fault_reset_bit_ = false;
  ferr_since_ns_ = -1;
  od_.set<std::int32_t>(obj::position_actual, 0, static_cast<std::int32_t>(std::lround(x_)));
  const std::uint8_t boot = 0x00;
  send(cob::heartbeat + p_.node, std::span<const std::uint8_t>(&boot, 1));
}

void SimDrive::power_on(std::int64_t now_ns) {
  lost_ = false;
  reboot(now_ns);
}

void SimDrive::inject(SimFault f) noexcept { pending_faults_.fetch_or(bit(f)); }
void SimDrive::restore() noexcept { want_restore_ = true; }

bool SimDrive::ip_active() const noexcept {
  return state_.load() == State::operation_enabled && od_.get<std::int8_t>(obj::modes_of_operation) == 7 &&
         (od_.get<std::uint16_t>(obj::controlword) & cw::op_specific_4) != 0;
}

double SimDrive::ip_period_s() const noexcept {
  const double v = od_.get<std::uint8_t>(obj::ip_time_period, 1);
  const int idx = od_.get<std::int8_t>(obj::ip_time_period, 2);
  const double T = v * std::pow(10.0, idx);
  return T > 0 ? T : 0.001;
}

void SimDrive::compile_pdos() {
  for (std::uint16_t n = 0; n < 4; ++n) {
    for (const bool is_rpdo : {true, false}) {
      MappedPdo& p = (is_rpdo ? rpdo_ : tpdo_)[n];
      const auto comm = static_cast<std::uint16_t>((is_rpdo ? od::rpdo_comm : od::tpdo_comm) + n);
      const auto map = static_cast<std::uint16_t>((is_rpdo ? od::rpdo_map : od::tpdo_map) + n);
      const std::uint32_t c = od_.get<std::uint32_t>(comm, 1);
      p.valid = !(c & cob::pdo_invalid);
      p.cob = c & 0x7FF;
      p.type = od_.get<std::uint8_t>(comm, 2);
      p.entries.clear();
      p.len = 0;
      const std::uint8_t count = od_.get<std::uint8_t>(map, 0);
      for (std::uint8_t i = 1; i <= count; ++i) {
        const std::uint32_t m = od_.get<std::uint32_t>(map, i);
        OdEntry* e = od_.find(static_cast<std::uint16_t>(m >> 16), static_cast<std::uint8_t>((m >> 8) & 0xFF));
        if (!e) continue;
        p.entries.push_back(e);
        p.len += e->value.size();
      }
      p.has_pending = false;
      p.sent = false;
    }
  }
  // The master sends the velocity offset (0x60B1) in an RPDO: it is the CSP feed-forward.
  const OdEntry* voff = od_.find(obj::velocity_offset, 0);
  velocity_offset_mapped_ = false;
  for (const MappedPdo& p : rpdo_) {
    if (p.valid && std::find(p.entries.begin(), p.entries.end(), voff) != p.entries.end()) velocity_offset_mapped_ = true;
  }
  pdo_dirty_ = false;
}

void SimDrive::send_emcy(std::uint16_t code, std::uint8_t reg) {
  std::array<std::uint8_t, 8> b{};
  can::put_u16(&b[0], code);
  b[2] = reg;
  send(cob::emcy + p_.node, b);
}

void SimDrive::enter_fault(std::uint16_t code, std::uint8_t reg, std::int64_t now_ns) {
  const State s = state_.load();
  if (s == State::fault || s == State::fault_reaction_active) return;
  state_ = State::fault_reaction_active;
  fault_reaction_until_ns_ = now_ns + 5'000'000;  // 5 ms stop ramp
  od_.set<std::uint16_t>(obj::error_code, 0, code);
  od_.set<std::uint8_t>(od::error_register, 0, reg);
  send_emcy(code, reg);
}

void SimDrive::on_nmt(NmtCommand cmd, std::int64_t now_ns) {
  switch (cmd) {
    case NmtCommand::start: nmt_ = NmtState::operational; break;
    case NmtCommand::stop: nmt_ = NmtState::stopped; break;
    case NmtCommand::enter_pre_operational: nmt_ = NmtState::pre_operational; break;
    case NmtCommand::reset_node:
    case NmtCommand::reset_communication: reboot(now_ns); break;
  }
}

void SimDrive::apply_rpdo(MappedPdo& p) {
  std::size_t off = 0;
  for (OdEntry* e : p.entries) {
    std::copy_n(p.pending.begin() + static_cast<std::ptrdiff_t>(off), e->value.size(), e->value.begin());
    off += e->value.size();
  }
  p.has_pending = false;
}

void SimDrive::send_tpdos(bool on_sync) {
  if (pdo_dirty_) compile_pdos();  // entries point into the dictionary: never use a stale mapping
  for (MappedPdo& p : tpdo_) {
    if (!p.valid || p.len == 0 || p.len > 8) continue;
    std::array<std::uint8_t, 8> b{};
    std::size_t off = 0;
    for (const OdEntry* e : p.entries) {
      std::copy_n(e->value.begin(), e->value.size(), b.begin() + static_cast<std::ptrdiff_t>(off));
      off += e->value.size();
    }
    bool go = false;
    if (on_sync && p.type >= 1 && p.type <= 240) go = sync_count_ % p.type == 0;
    if (!on_sync && p.type >= 254) go = !p.sent || b != p.last;
    if (!go) continue;
    send(p.cob, std::span<const std::uint8_t>(b.data(), p.len));
    p.last = b;
    p.sent = true;
  }
}

void SimDrive::update_setpoint_on_sync(std::int64_t now_ns) {
  const std::int8_t mode = od_.get<std::int8_t>(obj::modes_of_operation);
  const bool oe = state_.load() == State::operation_enabled;
  if (mode == 7 || mode == 8) {
    // The new point is reached one period later (linear interpolation).
    const bool take = mode == 7 ? ip_active() : oe;
    seg_from_ = ref_;
    seg_to_ = take ? static_cast<double>(mode == 7 ? od_.get<std::int32_t>(obj::ip_data_record, 1)
                                                   : od_.get<std::int32_t>(obj::target_position))
                   : ref_;
    seg_start_ns_ = now_ns;
    seg_T_s_ = mode == 7 ? ip_period_s()
                         : std::clamp(static_cast<double>(now_ns - last_sync_ns_) * 1e-9, 1e-4, 0.1);
    seg_velocity_ = take && mode == 8 ? static_cast<double>(od_.get<std::int32_t>(obj::velocity_offset)) : 0.0;
  }
}

void SimDrive::run_state_machine(std::int64_t now_ns) {
  const std::uint16_t word = od_.get<std::uint16_t>(obj::controlword);
  const bool reset_bit = (word & cw::fault_reset) != 0;
  const bool edge = reset_bit && !last_fault_reset_bit_;
  last_fault_reset_bit_ = reset_bit;
  const std::int16_t qso = od_.get<std::int16_t>(obj::quick_stop_option);
  State s = state_.load();
  if (s == State::fault_reaction_active) {
    if (now_ns >= fault_reaction_until_ns_) s = State::fault;  // 14
  } else if (s == State::quick_stop_active && qso <= 4 && std::abs(vel_) < 1.0) {
    s = State::switch_on_disabled;  // 12 after the stop ramp (options 0..4)
  } else {
    const Command cmd = decode_controlword(word);
    State next = slave_transition(s, cmd, edge, qso);
    if (s == State::fault && cause_present_.load()) next = State::fault;  // reset refused: the cause persists
    if (s == State::fault && next != State::fault) {
      od_.set<std::uint16_t>(obj::error_code, 0, 0);
      od_.set<std::uint8_t>(od::error_register, 0, 0);
      send_emcy(emcy_code::error_reset, 0);
    }
    if (next == State::operation_enabled && s != State::operation_enabled) {
      // Start from where the motor is: no jump.
      ref_ = seg_from_ = seg_to_ = x_;
      pp_active_ = false;
      setpoint_ack_ = false;
    }
    s = next;
  }
  state_ = s;
}

void SimDrive::track_setpoint(std::int64_t t, double dt, std::int8_t mode) noexcept {
  if (mode == 7 || mode == 8) {
    const double into = static_cast<double>(t - seg_start_ns_) * 1e-9;
    const double f = seg_T_s_ > 0 ? std::clamp(into / seg_T_s_, 0.0, 1.0) : 1.0;
    ref_ = seg_from_ + (seg_to_ - seg_from_) * f;
    // The velocity over the step that ends at t: the segment's slope while its
    // middle lies inside the segment (the step that ends exactly on the
    // segment's end, where the next SYNC starts the next one, included).
    // CSP with a velocity offset in the process data: that velocity instead
    // (the slope of integer set-points is quantised: 1 count per period).
    const bool inside = seg_T_s_ > 0 && into - 0.5 * dt < seg_T_s_;
    if (mode == 8 && velocity_offset_mapped_) vref_ = inside ? seg_velocity_ : 0.0;
    else vref_ = inside ? (seg_to_ - seg_from_) / seg_T_s_ : 0.0;
  } else if (mode == 1 && pp_active_) {
    const double pv = std::max<double>(1.0, od_.get<std::uint32_t>(obj::profile_velocity));
    const double d = pp_target_ - ref_;
    const double step = std::clamp(d, -pv * dt, pv * dt);
    ref_ += step;
    vref_ = dt > 0 ? step / dt : 0.0;
  } else {
    vref_ = 0;
  }
}

DriveDemand SimDrive::demand(std::int64_t t_ns, double dt) noexcept {
  DriveDemand d;
  if (!powered_ || lost_.load()) {
    // A node that lost its bus keeps its last set-point (it is deaf, not off).
    if (lost_.load() && state_.load() == State::operation_enabled) {
      d.kind = DriveDemand::Kind::position;
      d.position_counts = ref_;
    }
    return d;
  }
  const State s = state_.load();
  const std::int8_t mode = od_.get<std::int8_t>(obj::modes_of_operation);
  if (s != State::quick_stop_active && s != State::fault_reaction_active) ramping_ = false;
  // Cyclic torque set-points that stopped (no SYNC for 4 interpolation
  // periods: the master stalled or stopped cycling) are stale: hold position.
  const bool stale = mode == 10 && last_sync_ns_ > 0 &&
                     static_cast<double>(t_ns - last_sync_ns_) * 1e-9 > 4.0 * ip_period_s();
  if (s == State::operation_enabled && mode == 10 && !stale) {
    d.kind = DriveDemand::Kind::torque;
    d.torque_permille = od_.get<std::int16_t>(obj::target_torque);
    ref_ = x_;
    vref_ = 0;
    holding_ = false;
  } else if (s == State::operation_enabled && mode == 10) {
    if (!holding_) {
      holding_ = true;
      ref_ = x_;
    }
    vref_ = 0;
    d.kind = DriveDemand::Kind::position;
  } else if (s == State::operation_enabled) {
    track_setpoint(t_ns, dt, mode);
    d.kind = DriveDemand::Kind::position;
  } else if (s == State::quick_stop_active || s == State::fault_reaction_active) {
    // Stop ramp at the quick-stop deceleration, then hold where the motor stopped.
    if (!ramping_) {
      ramping_ = true;
      ref_ = x_;
      vref_ = vel_;
    }
    const double dv = p_.quick_stop_decel * dt;
    vref_ = std::abs(vref_) <= dv ? 0.0 : vref_ - std::copysign(dv, vref_);
    ref_ += vref_ * dt;
    d.kind = DriveDemand::Kind::position;
  } else {
    ref_ = x_;
    vref_ = 0;
  }
  d.position_counts = ref_;
  d.velocity_counts = vref_;
  return d;
}

void SimDrive::set_feedback(double position_counts, double velocity_counts, double torque_permille) noexcept {
  x_ = position_counts;
  vel_ = velocity_counts;
  torque_fb_ = torque_permille;
  pos_ = x_;
}

void SimDrive::move_own_motor(std::int64_t now_ns, double dt_total, State s, std::int8_t mode) noexcept {
  const double w = 2.0 * kPi * p_.bandwidth_hz;
  const int steps = std::max(1, static_cast<int>(std::ceil(dt_total / 1e-4)));
  const double dt = dt_total / steps;
  for (int i = 0; i < steps; ++i) {
    const std::int64_t t = now_ns - static_cast<std::int64_t>((steps - 1 - i) * dt * 1e9);
    double a = -p_.damping_per_s * vel_;
    if (s == State::operation_enabled && mode == 10) {
      const double tq = od_.get<std::int16_t>(obj::target_torque);
      a += tq / 1000.0 * p_.rated_accel;
      ref_ = x_;
      vref_ = vel_;
    } else if (s == State::operation_enabled) {
      track_setpoint(t, dt, mode);
      a = w * w * (ref_ - x_) + 2.0 * w * (vref_ - vel_);
    } else if (s == State::quick_stop_active || s == State::fault_reaction_active) {
      // Stop ramp, then hold where the motor stopped.
      if (std::abs(vel_) > 1.0) {
        a = std::clamp(-vel_ / dt, -p_.quick_stop_decel, p_.quick_stop_decel);
        ref_ = x_;
      } else {
        a = w * w * (ref_ - x_) - 2.0 * w * vel_;
      }
      vref_ = 0;
    } else {
      ref_ = x_;
      vref_ = 0;
    }
    a = std::clamp(a, -p_.max_accel, p_.max_accel);
    vel_ += a * dt;
    x_ += vel_ * dt;
    acc_ = a;
  }
  pos_ = x_;
}

void SimDrive::integrate(std::int64_t now_ns) {
  const double dt_total = static_cast<double>(now_ns - last_ns_) * 1e-9;
  last_ns_ = now_ns;
  if (dt_total <= 0) return;
  const State s = state_.load();
  const std::int8_t mode = od_.get<std::int8_t>(obj::modes_of_operation);
  // Coupled, the robot's joint has already moved (demand() / set_feedback()).
  if (!coupled_) move_own_motor(now_ns, std::min(dt_total, 0.05), s, mode);  // a stalled simulation must not explode
  // Following error supervision (position modes).
  if (s == State::operation_enabled && mode != 10) {
    const double window = od_.get<std::uint32_t>(obj::following_error_window);
    if (std::abs(ref_ - x_) > window) {
      if (ferr_since_ns_ < 0) ferr_since_ns_ = now_ns;
      if (static_cast<double>(now_ns - ferr_since_ns_) * 1e-6 > od_.get<std::uint16_t>(obj::following_error_timeout)) {
        enter_fault(emcy_code::following_error, kRegGeneric | kRegManufacturer, now_ns);
      }
    } else {
      ferr_since_ns_ = -1;
    }
  }
}

void SimDrive::publish_status() {
  const State s = state_.load();
  const std::int8_t mode = od_.get<std::int8_t>(obj::modes_of_operation);
  std::uint16_t word = statusword_bits(s) | sw::remote;
  if (mode == 7 && ip_active()) word |= sw::op_specific_12;
  if (mode == 1 && setpoint_ack_) word |= sw::op_specific_12;
  if (mode == 1 || mode == 7 || mode == 8) {
    const double window = od_.get<std::uint32_t>(obj::position_window);
    const double target = mode == 1 ? pp_target_ : seg_to_;
    if (std::abs(target - x_) <= window && std::abs(ref_ - target) < 0.5) word |= sw::target_reached;
  }
  if (ferr_since_ns_ >= 0) word |= sw::op_specific_13;
  od_.set<std::uint16_t>(obj::statusword, 0, word);
  od_.set<std::int8_t>(obj::modes_display, 0, mode);
  od_.set<std::int32_t>(obj::position_actual, 0, static_cast<std::int32_t>(std::lround(x_)));
  od_.set<std::int32_t>(obj::velocity_actual, 0, static_cast<std::int32_t>(std::lround(vel_)));
  const double tq = std::clamp(coupled_ ? torque_fb_ : acc_ / p_.rated_accel * 1000.0, -32768.0, 32767.0);
  od_.set<std::int16_t>(obj::torque_actual, 0, static_cast<std::int16_t>(std::lround(tq)));
}

void SimDrive::on_sync(std::int64_t now_ns) {
  ++syncs_;
  ++sync_count_;
  integrate(now_ns);
  for (MappedPdo& p : rpdo_) {
    if (p.has_pending && p.type <= 240) apply_rpdo(p);
  }
  run_state_machine(now_ns);
  // Profile position: rising edge of bit 4 takes a new set-point.
  const std::uint16_t word = od_.get<std::uint16_t>(obj::controlword);
  const bool bit4 = (word & cw::op_specific_4) != 0;
  if (od_.get<std::int8_t>(obj::modes_of_operation) == 1 && state_.load() == State::operation_enabled) {
    if (bit4 && !last_bit4_) {
      pp_target_ = od_.get<std::int32_t>(obj::target_position);
      pp_active_ = true;
      setpoint_ack_ = true;
    }
    if (!bit4) setpoint_ack_ = false;
  }
  last_bit4_ = bit4;
  update_setpoint_on_sync(now_ns);
  last_sync_ns_ = now_ns;
  publish_status();
  send_tpdos(true);
}

void SimDrive::handle(const can::CanFrame& f, std::int64_t now_ns) {
  if (pdo_dirty_) compile_pdos();
  const NmtState nmt = nmt_.load();
  // RPDOs by configured COB-ID.
  if (!f.extended && !f.rtr) {
    for (MappedPdo& p : rpdo_) {
      if (!p.valid || p.cob != f.id) continue;
      if (nmt != NmtState::operational) return;
      if (f.dlc < p.len) {
        send_emcy(emcy_code::pdo_length, 0x10);  // communication error
        return;
      }
      std::copy_n(f.data.begin(), p.len, p.pending.begin());
      p.has_pending = true;
      if (p.type >= 254) apply_rpdo(p);
      return;
    }
  }
  const auto m = decode(f);
  if (!m) return;  // a real node ignores what it does not understand
  switch (m->kind) {
    case MessageKind::heartbeat: {
      const std::uint32_t c = od_.get<std::uint32_t>(od::consumer_heartbeat, 1);
      if ((c & 0xFFFF) != 0 && m->node == ((c >> 16) & 0xFF)) {
        consumer_seen_ = true;
        consumer_last_ns_ = now_ns;
      }
      return;
    }
    case MessageKind::nmt:
      if (m->nmt_target == 0 || m->nmt_target == p_.node) on_nmt(m->nmt_command, now_ns);
      return;
    case MessageKind::sync:
      if (nmt == NmtState::operational) on_sync(now_ns);
      return;
    case MessageKind::sdo_request: {
      if (m->node != p_.node || nmt == NmtState::stopped || sdo_silent_) return;
      auto resp = sdo_.on_request(m->payload, now_ns);
      if (!resp) return;
      const auto scs = (*resp)[0] >> 5;
      if (sdo_wrong_toggle_ && (scs == 0 || scs == 1)) (*resp)[0] ^= 0x10;
      send(cob::sdo_tx + p_.node, *resp);
      if (pdo_dirty_) compile_pdos();
      return;
    }
    default:
      return;
  }
}

void SimDrive::process(std::int64_t now_ns, std::chrono::nanoseconds wait) {
  if (want_restore_.exchange(false)) {
    lost_ = false;
    reboot(now_ns);
  }
  const std::uint32_t faults = pending_faults_.exchange(0);
  if (faults & bit(SimFault::node_loss)) lost_ = true;
  if (!powered_) {
    can::CanFrame f;
    while (!ch_->receive(f, std::chrono::nanoseconds::zero())) {
    }
    return;
  }
  if (lost_) {
    // Cable cut: drain and ignore everything, send nothing.
    can::CanFrame f;
    while (!ch_->receive(f, std::chrono::nanoseconds::zero())) {
    }
    last_ns_ = now_ns;
    return;
  }
  if (faults & bit(SimFault::over_current)) enter_fault(emcy_code::over_current, kRegGeneric | kRegCurrent, now_ns);
  if (faults & bit(SimFault::following_error)) {
    enter_fault(emcy_code::following_error, kRegGeneric | kRegManufacturer, now_ns);
  }

  can::CanFrame f;
  bool first = true;
  while (!ch_->receive(f, first ? wait : std::chrono::nanoseconds::zero())) {
    first = false;
    handle(f, wait.count() > 0 ? mono_ns() : now_ns);
    if (lost_) return;
  }
  if (wait.count() > 0) now_ns = std::max(now_ns, mono_ns());
  // Heartbeat consumer (0x1016): the master fell silent -> fault (CiA 301: EMCY 0x8130).
  const std::uint32_t consumer = od_.get<std::uint32_t>(od::consumer_heartbeat, 1);
  if ((consumer & 0xFFFF) != 0 && consumer_seen_ &&
      now_ns - consumer_last_ns_ > static_cast<std::int64_t>(consumer & 0xFFFF) * 1'000'000) {
    consumer_seen_ = false;  // re-armed by the next heartbeat
    // Only a drive that powers its motor must react; a disabled one just waits.
    const State s = state_.load();
    if (s == State::switched_on || s == State::operation_enabled || s == State::quick_stop_active) {
      enter_fault(emcy_code::heartbeat, 0x11, now_ns);
    }
  }
  if (auto abort = sdo_.poll(now_ns)) send(cob::sdo_tx + p_.node, *abort);
  integrate(now_ns);
  run_state_machine(now_ns);
  publish_status();
  if (nmt_.load() == NmtState::operational) send_tpdos(false);

  const std::uint16_t hb_ms = od_.get<std::uint16_t>(od::producer_heartbeat);
  if (hb_ms > 0 && now_ns - last_hb_ns_ >= static_cast<std::int64_t>(hb_ms) * 1'000'000) {
    last_hb_ns_ = now_ns;
    const auto st = static_cast<std::uint8_t>(nmt_.load());
    send(cob::heartbeat + p_.node, std::span<const std::uint8_t>(&st, 1));
  }
}

SimDrive& SimDriveRack::add(SimDriveParams params) {
  drives_.push_back(std::make_unique<SimDrive>(bus_.open("sim-node-" + std::to_string(params.node)), params));
  return *drives_.back();
}

void SimDriveRack::power_on_all(std::int64_t now_ns) {
  for (auto& d : drives_) d->power_on(now_ns);
}

void SimDriveRack::step(std::int64_t now_ns) {
  for (auto& d : drives_) d->process(now_ns);
}

void SimDriveRack::start(std::chrono::microseconds period) {
  if (run_.exchange(true)) return;
  thread_ = std::thread([this, period] {
    while (run_.load()) {
      step(mono_ns());
      std::this_thread::sleep_for(period);
    }
  });
}

void SimDriveRack::stop() {
  if (!run_.exchange(false)) return;
  if (thread_.joinable()) thread_.join();
}

}  // namespace rehab::canopen
