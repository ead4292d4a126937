#include "device/canopen/canopen_backend.hpp"

#include <algorithm>
#include <cstdio>
#include <thread>

#include "device/canopen/embedded_configs.hpp"
#include "device/canopen/socketcan_channel.hpp"
#include "device/control/task_space.hpp"
#include "device/core/clock.hpp"
#include "device/core/units.hpp"

namespace rehab::canopen {

namespace hw = rehab::hardware;
using cia402::Mode;
using cia402::State;

namespace {

// detail code of a kDriveFault raised because the node rebooted (lost its configuration).
constexpr std::uint32_t kDetailRebooted = 0xB007;

std::string who(const Cia402Axis& a) {
  return "drive '" + a.config().joint + "' (node " + std::to_string(a.config().node) + ")";
}

bool position_mode(Mode m) { return m == Mode::interpolated_position || m == Mode::cyclic_sync_position; }

hw::HardwareFault to_hardware_fault(const Cia402Axis& a, std::uint32_t axis) noexcept {
  hw::HardwareFault f;
  f.axis = axis;
  const AxisFault& af = a.fault();
  switch (af.kind) {
    case AxisFaultKind::none: f.code = hw::FaultCode::kNone; break;
    case AxisFaultKind::drive_fault:
      f.code = hw::FaultCode::kDriveFault;
      f.detail = af.emcy_code != 0 ? af.emcy_code : a.statusword();
      break;
    case AxisFaultKind::emcy:
      f.code = hw::FaultCode::kDriveEmcy;
      f.detail = af.emcy_code;
      break;
    case AxisFaultKind::heartbeat_lost:
    case AxisFaultKind::pdo_timeout: f.code = hw::FaultCode::kDriveHeartbeatLost; break;
    case AxisFaultKind::node_rebooted:
      f.code = hw::FaultCode::kDriveFault;
      f.detail = kDetailRebooted;
      break;
    case AxisFaultKind::bus_off: f.code = hw::FaultCode::kCanBusOff; break;
  }
  f.measured_si = static_cast<double>(a.config().node);
  return f;
}

std::string fault_text(const Cia402Axis& a) {
  std::string s = who(a) + ": " + std::string(cia402::to_string(a.state()));
  if (a.fault()) {
    char b[64];
    std::snprintf(b, sizeof b, ", fault: %s (EMCY 0x%04X)", std::string(to_string(a.fault().kind)).c_str(),
                  a.fault().emcy_code);
    s += b;
  }
  return s;
}

std::string joint_text(const DriveConfig& c, double v) {
  char b[48];
  if (c.kind == AxisKind::linear) std::snprintf(b, sizeof b, "%.1f mm", v * 1e3);
  else std::snprintf(b, sizeof b, "%.2f deg", v * 180.0 / kPi);
  return b;
}

}  // namespace

Status check_startup_position(const std::vector<std::unique_ptr<Cia402Axis>>& axes, hw::DeviceModel model) {
  // 1. Each axis inside its configured range: a drive whose encoder was not
  //    homed (incremental, power-up at 0) or whose offset is wrong reports
  //    a position the robot cannot be at.
  hw::Axes q{};
  for (std::size_t i = 0; i < axes.size() && i < hw::kAxes; ++i) {
    const Cia402Axis& a = *axes[i];
    const DriveConfig& c = a.config();
    const double p = a.position();
    q[i] = p;
    const double tol = 2.0 / std::abs(a.scaling().counts_per_unit());  // two counts
    if (!std::isfinite(p) || p < c.position_min - tol || p > c.position_max + tol) {
      return error("canopen: " + who(a) + " reports " + joint_text(c, p) + " (" + std::to_string(a.position_counts()) +
                   " counts) at start-up, outside its range [" + joint_text(c, c.position_min) + ", " +
                   joint_text(c, c.position_max) +
                   "]: not a plausible configuration of the robot (home the axis, or check offset and direction "
                   "in the bus configuration); drives left disabled");
    }
  }
  // 2. The joint angles together must be an assembly of the mechanism.
  if (model == hw::DeviceModel::kUlrr || model == hw::DeviceModel::kSpindle) {
    auto tm = control::make_task_model(model);
    control::TaskState ts;
    std::string joints;
    for (std::size_t i = 0; i < axes.size() && i < hw::kAxes; ++i) {
      joints += (i ? ", " : "") + axes[i]->config().joint + " " + joint_text(axes[i]->config(), q[i]);
    }
    if (auto r = tm->reset(q); !r) {
      return error("canopen: the drives report " + joints +
                   " at start-up: no assembly of the mechanism (not a plausible configuration; home the axes or "
                   "check the offsets); drives left disabled");
    }
    if (auto r = tm->forward(q, hw::Axes{}, ts); !r) {
      return error("canopen: the drives report " + joints +
                   " at start-up: forward kinematics fails there (singular or not an assembly); drives left "
                   "disabled");
    }
  }
  return {};
}

namespace {

class CanopenJointSensors final : public hw::JointSensorInterface {
 public:
  CanopenJointSensors(std::shared_ptr<CanopenBus> bus, hw::DeviceModel model) : bus_(std::move(bus)), model_(model) {}
  CanopenBus& bus() noexcept { return *bus_; }

  hw::HwResult read(hw::TimePoint time, hw::Duration) noexcept override {
    if (!bus_->brought_up()) return {};
    bus_->read(time.count());
    auto& axes = bus_->axes();
    hw::HwResult result{};
    for (std::size_t i = 0; i < axes.size() && i < hw::kAxes; ++i) {
      const Cia402Axis& a = *axes[i];
      // Position drives close their loop themselves: report where the joint is
      // now (the sample is one SYNC old), as the sim backend does. Torque
      // drives' samples are the controller's loop feedback: reported as sampled.
      state_buf_.position_si[i] = position_mode(a.mode()) ? a.position_at(time.count()) : a.position();
      state_buf_.velocity_si[i] = a.velocity();
      state_buf_.effort_si[i] = a.effort();
      // A fault being reset (re-arm) is not reported; if the reset fails the latch stays and shows again.
      if (a.fault() && !a.resetting() && result) {
        result = tl::unexpected(to_hardware_fault(a, static_cast<std::uint32_t>(i)));
      }
    }
    stamp_mono_ns_ = bus_->master().tpdo_time(axes[0]->config().node, 1);
    return result;
  }

  hw::LinkNotice link_notice() const override {
    hw::LinkNotice n;
    n.sequence = bus_->bus_state_changes();
    const can::BusState st = bus_->bus_state();
    n.present = st != can::BusState::error_active;
    switch (st) {
      case can::BusState::error_active: n.text = "CAN bus error-active again: the bus works normally"; break;
      case can::BusState::error_warning:
        n.text = "CAN bus error-warning (an error counter above 96): frames may be delayed by retransmissions; "
                 "the drives still communicate and motion goes on";
        break;
      case can::BusState::error_passive:
        n.text = "CAN bus error-passive (an error counter above 127): frames are delayed by retransmissions; "
                 "the drives still communicate and motion goes on (lost process data or heartbeats stop it); "
                 "check wiring and termination";
        break;
      case can::BusState::bus_off:
        n.text = "CAN bus-off: our controller left the bus (protective stop, fault can_bus_off)";
        break;
    }
    n.text = "interface " + bus_->config().interface + ": " + n.text;
    return n;
  }

  void describe(hw::HardwareInfo& info) const override {
    info.backend = "canopen";
    const auto& axes = bus_->axes();
    for (std::size_t i = 0; i < axes.size() && i < hw::kAxes; ++i) {
      const DriveConfig& c = axes[i]->config();
      auto& j = info.joints[i];
      j.kind = c.kind == AxisKind::linear ? hw::JointKind::kPrismatic : hw::JointKind::kRevolute;
      j.limits.position_min_si = c.position_min;
      j.limits.position_max_si = c.position_max;
      j.limits.max_velocity_si = c.max_velocity;
      j.limits.max_effort_si = c.max_effort;
      j.encoder_resolution_si = 1.0 / std::abs(axes[i]->scaling().counts_per_unit());
    }
    info.serial = serial_;
  }

 protected:
  Status on_configure(const hw::HardwareConfig&) override {
    if (auto ok = bus_->bring_up(); !ok) return ok;
    // Refuse to go on from a position the robot cannot be in (real drives: not
    // homed, wrong offset; virtual: a bad sim_initial_position).
    if (auto ok = check_startup_position(bus_->axes(), model_); !ok) return ok;
    // Serial numbers (0x1018:04) for DeviceInfo; a node without them is not an error.
    serial_.clear();
    CanopenBus::Exclusive sdo_use(*bus_);
    for (auto& a : bus_->axes()) {
      auto s = bus_->master().sdo(a->config().node).read<std::uint32_t>(od::identity, 4);
      char b[32];
      std::snprintf(b, sizeof b, "%snode%u:%08X", serial_.empty() ? "" : ",", a->config().node, s ? *s : 0u);
      serial_ += b;
    }
    return {};
  }

 private:
  std::shared_ptr<CanopenBus> bus_;
  hw::DeviceModel model_;
  std::string serial_;
};

class CanopenActuators final : public hw::ActuatorInterface {
 public:
  explicit CanopenActuators(std::shared_ptr<CanopenBus> bus)
      : bus_(std::move(bus)), period_s_(std::chrono::duration<double>(bus_->config().sync_period).count()) {
    bool pos = true, eff = true;
    for (const auto& d : bus_->config().drives) {
      pos = pos && position_mode(d.mode);
      eff = eff && d.mode == Mode::cyclic_sync_torque;
    }
    modes_ = hw::mode_bit(hw::CommandMode::kNone) | (pos ? hw::mode_bit(hw::CommandMode::kPosition) : 0u) |
             (eff ? hw::mode_bit(hw::CommandMode::kEffort) : 0u);
  }

  std::uint32_t supported_modes() const noexcept override { return modes_; }

  // Re-arm: CiA 402 fault reset of every faulted drive whose cause is gone
  // (not silent, not rebooted, not bus-off). Cycle path: only sets requests;
  // the reset pulse and the way back to operation enabled run in write().
  bool reset_faults() noexcept override {
    if (!bus_->brought_up()) return false;
    bool any = false, persists = false;
    for (auto& a : bus_->axes()) {
      if (!a->fault()) continue;
      any = true;
      a->fault_reset();
      persists = persists || (a->fault() && !a->resetting());  // e.g. the node is still silent
    }
    return any && !persists;
  }

  hw::HwResult write(hw::TimePoint time, hw::Duration) noexcept override {
    if (!bus_->brought_up()) return {};
    hw::HwResult result{};
    const auto state = lifecycle_state();
    auto& axes = bus_->axes();
    for (std::size_t i = 0; i < axes.size() && i < hw::kAxes; ++i) {
      Cia402Axis& a = *axes[i];
      if (state == hw::LifecycleState::kError) continue;  // keep the quick stop of on_error()
      if (state != hw::LifecycleState::kActive || command_.mode == hw::CommandMode::kNone) {
        a.disable();  // torque-free
        continue;
      }
      const Mode m = a.config().mode;
      if (command_.mode == hw::CommandMode::kPosition && position_mode(m)) {
        a.enable();
        // IP and CSP reach a set-point one SYNC period after it was sent (the
        // drive interpolates towards it): send where the reference will be then.
        const double v = std::isfinite(command_.velocity_si[i]) ? command_.velocity_si[i] : 0.0;
        a.set_position_target(command_.position_si[i] + v * period_s_, v);
      } else if (command_.mode == hw::CommandMode::kEffort && m == Mode::cyclic_sync_torque) {
        a.enable();
        a.set_effort_target(command_.effort_si[i]);
      } else {
        a.quick_stop();  // a command this drive cannot follow: stop, never ignore
        if (result) {
          hw::HardwareFault f;
          f.code = hw::FaultCode::kHardwareFault;
          f.axis = static_cast<std::uint32_t>(i);
          f.detail = static_cast<std::uint32_t>(command_.mode);
          result = tl::unexpected(f);
        }
      }
    }
    if (BusSimulation* sim = bus_->simulation()) sim->observe_command(command_);
    bus_->write(time.count());
    return result;
  }

 protected:
  Status on_configure(const hw::HardwareConfig&) override {
    if (!bus_->brought_up()) return rehab::error("canopen actuators: the bus is not configured (joint sensors first)");
    return {};
  }

  Status on_activate() override {
    auto& axes = bus_->axes();
    for (auto& a : axes) {
      if (a->fault()) return rehab::error("canopen: cannot activate, " + fault_text(*a));
      a->enable();
    }
    const bool ok = bus_->run_until(
        [&] {
          for (auto& a : axes) {
            a->enable();
            if (!a->operation_enabled() || a->fault()) return false;
          }
          return true;
        },
        std::chrono::milliseconds(1000));
    if (!ok) {
      for (auto& a : axes) {
        if (!a->operation_enabled() || a->fault()) {
          const std::string text = fault_text(*a);
          for (auto& b : axes) b->disable();
          (void)bus_->run_until([] { return false; }, std::chrono::milliseconds(5));
          return rehab::error("canopen: " + text + " did not reach operation enabled");
        }
      }
    }
    return {};
  }

  Status on_deactivate() override { return disable_all("deactivate"); }
  Status on_cleanup() override { return disable_all("clean up"); }

  Status on_error(const hw::HardwareFault&) override {
    // Ramp every drive to standstill now (quick stop option 6 then holds it:
    // the lift is not dropped); write() leaves the request alone in Error.
    for (auto& a : bus_->axes()) a->quick_stop();
    bus_->write(bus_->set_up_now());
    return {};
  }

  Status on_recover() override {
    auto& axes = bus_->axes();
    CanopenBus::Exclusive sdo_use(*bus_);
    for (auto& a : axes) {
      if (a->needs_configuration()) {
        if (auto ok = a->configure(); !ok) return rehab::error("canopen: re-configuring " + who(*a) + ": " + ok.error().message);
        if (auto ec = bus_->master().send_nmt(NmtCommand::start, a->config().node)) {
          return rehab::error("canopen: NMT start of " + who(*a) + ": " + ec.message());
        }
      }
      a->fault_reset();
    }
    // Every reset pulse ends by itself (bounded in Cia402Axis: fault reaction
    // 2 s, reset edge 100 cycles): wait for them, then judge the latches.
    const bool done = bus_->run_until(
        [&] {
          for (auto& a : axes) {
            if (a->resetting()) return false;
          }
          return true;
        },
        std::chrono::milliseconds(3000));
    for (auto& a : axes) a->disable();
    for (auto& a : axes) {
      if (a->fault() || a->state() == State::fault || a->state() == State::fault_reaction_active) {
        return rehab::error("canopen: recover failed, " + fault_text(*a) + "; fault reset: " +
                            (done ? std::string(to_string(a->last_reset())) : std::string("did not end within 3 s")));
      }
    }
    return {};
  }

  void on_shutdown() noexcept override {
    if (!bus_->brought_up()) return;
    for (auto& a : bus_->axes()) a->disable();
    bus_->write(bus_->set_up_now());
  }

 private:
  Status disable_all(const char* what) {
    auto& axes = bus_->axes();
    for (auto& a : axes) a->disable();
    const bool ok = bus_->run_until(
        [&] {
          for (auto& a : axes) {
            if (a->operation_enabled() || a->state() == State::quick_stop_active) return false;
          }
          return true;
        },
        std::chrono::milliseconds(500));
    if (!ok) {
      for (auto& a : axes) {
        if (a->operation_enabled()) return rehab::error(std::string("canopen: ") + what + ": " + fault_text(*a) + " still enabled");
      }
    }
    return {};
  }

  std::shared_ptr<CanopenBus> bus_;
  double period_s_;
  std::uint32_t modes_ = 0;
};

}  // namespace

Result<std::shared_ptr<CanopenBus>> CanopenBus::open(BusConfig cfg, hw::Duration period,
                                                     const BusSimulationFactory& simulation,
                                                     const hw::HardwareConfig* device, const CaptureOptions& capture) {
  const auto sync_ns = std::chrono::duration_cast<std::chrono::nanoseconds>(cfg.sync_period);
  if (sync_ns != period) {
    return error("canopen: [bus] sync_period_ms = " + std::to_string(static_cast<double>(sync_ns.count()) * 1e-6) +
                 " differs from the control period " + std::to_string(static_cast<double>(period.count()) * 1e-6) +
                 " ms");
  }
  if (cfg.drives.size() != hw::kAxes) {
    return error("canopen: the bus configuration has " + std::to_string(cfg.drives.size()) +
                 " [[drive]] tables; the robot has " + std::to_string(hw::kAxes) + " joints");
  }
  std::shared_ptr<CanopenBus> bus(new CanopenBus());
  bus->cfg_ = std::move(cfg);
  if (bus->cfg_.interface == "virtual") {
    if (!simulation) {
      return error("canopen: interface \"virtual\" needs simulated drives, and this program was built without them");
    }
    auto sim = simulation(bus->cfg_, device);
    if (!sim) return error(sim.error().code, "canopen: " + sim.error().message);
    bus->sim_ = std::move(*sim);
    bus->ch_ = bus->sim_->open_master_channel();
  } else {
    auto ch = can::SocketCanChannel::open(bus->cfg_.interface);
    if (!ch) return error(ch.error().code, "canopen: " + ch.error().message);
    bus->ch_ = std::move(*ch);
  }
  if (!capture.path.empty()) {
    auto cap = can::CanCapture::open(capture.path, capture.format, bus->cfg_.interface);
    if (!cap) return error("canopen: " + cap.error().message);
    bus->capture_ = std::move(*cap);
    bus->ch_ = std::make_unique<can::CapturingChannel>(std::move(bus->ch_), *bus->capture_);
  }
  MasterConfig mc;
  mc.sdo_timeout = bus->cfg_.sdo_timeout;
  mc.node_id = bus->cfg_.master_node_id;
  mc.heartbeat_period = bus->cfg_.master_heartbeat;
  bus->master_ = std::make_unique<Master>(*bus->ch_, mc);
  for (const auto& d : bus->cfg_.drives) {
    bus->axes_.push_back(std::make_unique<Cia402Axis>(*bus->master_, d));
    if (auto ok = bus->axes_.back()->add_to_master(); !ok) return error("canopen: " + ok.error().message);
  }
  if (bus->sim_) {
    BusSimulation* sim = bus->sim_.get();
    CanopenBus* b = bus.get();
    // The blocking helpers' time is the bus's: a simulated clock is advanced by their wait steps.
    bus->master_->set_clock([b] { return b->set_up_now(); });
    bus->master_->set_idle_hook([sim, b] { sim->step(b->set_up_step()); });
  }
  return bus;
}

CanopenBus::~CanopenBus() {
  keepalive_run_.store(false);
  if (keepalive_.joinable()) keepalive_.join();
}

bool CanopenBus::try_own(int who, int spins) noexcept {
  for (int i = 0; i < spins || spins < 0; ++i) {
    int expected = 0;
    if (owner_.compare_exchange_weak(expected, who, std::memory_order_acquire)) return true;
    if (spins < 0) std::this_thread::yield();  // set-up only
  }
  return false;
}

CanopenBus::Exclusive::Exclusive(CanopenBus& b) noexcept : b_(b) { (void)b_.try_own(3, -1); }
CanopenBus::Exclusive::~Exclusive() { b_.disown(); }

void CanopenBus::keepalive_loop() {
  const std::int64_t idle = 5 * std::chrono::nanoseconds(cfg_.sync_period).count();
  while (keepalive_run_.load()) {
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
    const std::int64_t mono = mono_ns();
    if (!keepalive_on_.load(std::memory_order_relaxed)) continue;
    if (mono - last_cycle_ns_.load(std::memory_order_relaxed) < idle) continue;
    // On the cycles' own time line (the loop's schedule may lag the clock): time never runs backwards.
    const std::int64_t now = mono + cycle_offset_ns_.load(std::memory_order_relaxed);
    if (!try_own(2, 1)) continue;
    master_->keepalive(now);
    // Simulated nodes first, as in read(): they produce the heartbeats they owe
    // for the time nobody stepped them (this thread may have been preempted for
    // longer than their consumer time), so supervision does not see them as lost.
    if (sim_) sim_->step(now);
    master_->read(now);  // drains the heartbeats, supervises; no SYNC, no PDOs
    note_bus_state();
    disown();
  }
}

Status CanopenBus::bring_up() {
  if (up_) return {};
  if (sim_) sim_->power_on(set_up_now());
  // Nodes that booted before we listened: a communication reset makes every
  // node send its boot-up message again (heartbeats may still be off).
  if (auto ec = master_->send_nmt(NmtCommand::reset_communication, 0)) {
    return error(ec, "canopen: NMT reset communication: " + ec.message());
  }
  for (auto& a : axes_) {
    if (auto ok = master_->wait_for_boot(a->config().node, cfg_.boot_timeout); !ok) {
      return error(ok.error().code, "canopen: " + who(*a) + ": " + ok.error().message);
    }
  }
  for (auto& a : axes_) {
    if (auto ok = a->configure(); !ok) return error(ok.error().code, "canopen: " + ok.error().message);
  }
  if (auto ec = master_->send_nmt(NmtCommand::start, 0)) return error(ec, "canopen: NMT start: " + ec.message());
  up_ = true;
  const bool fed = run_until(
      [this] {
        for (auto& a : axes_) {
          if (!a->has_feedback()) return false;
        }
        return true;
      },
      std::chrono::milliseconds(500));
  if (!fed) {
    up_ = false;
    for (auto& a : axes_) {
      if (!a->has_feedback()) return error("canopen: " + who(*a) + " sends no process data (TPDO1) after NMT start");
    }
  }
  MasterEvent e;
  while (master_->poll_event(e)) {
  }  // boot-up events of the bring-up are expected
  last_cycle_ns_.store(mono_ns());
  if (!keepalive_run_.exchange(true)) keepalive_ = std::thread([this] { keepalive_loop(); });
  return {};
}

// ~100 us of spinning at most: the keep-alive thread holds the bus for one short poll.
constexpr int kCycleSpins = 20000;

bool CanopenBus::own_for_cycle() noexcept {
  // On a simulated clock nothing real-time waits for this cycle, and a skip
  // would change the simulated world's course: wait for the bus.
  if (try_own(1, simulated_clock() ? -1 : kCycleSpins)) return true;
  skipped_cycles_.fetch_add(1, std::memory_order_relaxed);
  return false;
}

std::int64_t CanopenBus::set_up_now() const noexcept { return simulated_clock() ? clock_ns() : mono_ns(); }

std::int64_t CanopenBus::set_up_step() noexcept {
  if (!simulated_clock()) return mono_ns();
  return clock_ns_.fetch_add(kSetUpStepNs, std::memory_order_relaxed) + kSetUpStepNs;
}

void CanopenBus::set_simulated_clock(bool on) noexcept {
  if (on && !sim_) return;  // only simulated nodes can follow a simulated clock
  if (on && clock_ns_.load(std::memory_order_relaxed) == 0) clock_ns_.store(kSimulatedEpochNs, std::memory_order_relaxed);
  simulated_clock_.store(on, std::memory_order_relaxed);
  set_keepalive(!on);
}

std::int64_t CanopenBus::advance_clock(std::int64_t now_ns) noexcept {
  if (simulated_clock()) now_ns = std::max(now_ns, clock_ns_.load(std::memory_order_relaxed));
  clock_ns_.store(now_ns, std::memory_order_relaxed);
  return now_ns;
}

void CanopenBus::read(std::int64_t now_ns) noexcept {
  const bool mine = owner_.load(std::memory_order_relaxed) == 3;  // inside Exclusive (set-up)
  if (!mine && !own_for_cycle()) return;
  now_ns = advance_clock(now_ns);
  if (sim_) {
    // Virtual bus: the simulated drives run on this thread, so a stalled
    // loop would stall them too and look like node loss. Real drives keep
    // running while we stall: catch them up to now before supervising.
    master_->keepalive(now_ns);
    sim_->step(now_ns);
  }
  master_->read(now_ns);
  for (auto& a : axes_) a->read(now_ns);
  note_bus_state();
  if (!mine) disown();
}

void CanopenBus::note_bus_state() noexcept {
  const can::BusState st = master_->channel().bus_state();
  if (st == bus_state_.load(std::memory_order_relaxed)) return;
  bus_state_.store(st, std::memory_order_relaxed);
  bus_state_changes_.fetch_add(1, std::memory_order_release);
}

void CanopenBus::write(std::int64_t now_ns) noexcept {
  const bool mine = owner_.load(std::memory_order_relaxed) == 3;
  if (!mine && !own_for_cycle()) return;
  now_ns = advance_clock(now_ns);
  for (auto& a : axes_) a->write(now_ns);
  master_->write(now_ns);
  if (sim_) sim_->step(now_ns);
  const std::int64_t mono = mono_ns();
  last_cycle_ns_.store(mono, std::memory_order_relaxed);
  cycle_offset_ns_.store(now_ns - mono, std::memory_order_relaxed);
  if (!mine) disown();
}

template <class P>
bool CanopenBus::run_until(P&& pred, std::chrono::milliseconds timeout) {
  const std::int64_t period = std::chrono::nanoseconds(cfg_.sync_period).count();
  if (simulated_clock()) {
    // The same cycles on the caller's clock: what happens does not depend on this machine's speed.
    const std::int64_t cycles = std::max<std::int64_t>(1, std::chrono::nanoseconds(timeout).count() / period);
    std::int64_t t = clock_ns();
    for (std::int64_t k = 0; k < cycles; ++k) {
      t += period;
      read(t);
      if (pred()) return true;
      write(t);
    }
    return false;
  }
  const std::int64_t deadline = mono_ns() + std::chrono::nanoseconds(timeout).count();
  std::int64_t next = mono_ns();
  while (mono_ns() < deadline) {
    read(next);
    if (pred()) return true;
    write(next);
    next += period;
    const std::int64_t wait = next - mono_ns();
    if (wait > 0) std::this_thread::sleep_for(std::chrono::nanoseconds(wait));
  }
  return false;
}

Result<hw::BackendParts> make_canopen_parts(BusConfig cfg, hw::Duration period, std::shared_ptr<CanopenBus>* bus_out,
                                            hw::DeviceModel model, const BusSimulationFactory& simulation,
                                            const hw::HardwareConfig* device, const CaptureOptions& capture) {
  if (model == hw::DeviceModel::kUlrr || model == hw::DeviceModel::kSpindle) {
    // Simulated drives start at the robot's home posture unless configured.
    const hw::Axes home = control::make_task_model(model)->home_joints();
    for (std::size_t i = 0; i < cfg.drives.size() && i < hw::kAxes; ++i) {
      if (!std::isfinite(cfg.drives[i].sim_initial_position)) cfg.drives[i].sim_initial_position = home[i];
    }
  }
  auto bus = CanopenBus::open(std::move(cfg), period, simulation, device, capture);
  if (!bus) return tl::unexpected(bus.error());
  if (bus_out) *bus_out = *bus;
  hw::BackendParts parts;
  parts.joint_sensors = std::make_unique<CanopenJointSensors>(*bus, model);
  parts.actuators = std::make_unique<CanopenActuators>(*bus);
  if (BusSimulation* sim = (*bus)->simulation()) sim->add_sensors(parts);
  return parts;
}

CanopenBus* bus_of(hw::HardwareSystem& sys) noexcept {
  auto* s = dynamic_cast<CanopenJointSensors*>(&sys.joint_sensors());
  return s ? &s->bus() : nullptr;
}

Status register_backend(hw::Registry& reg, BackendOptions opts) {
  return reg.add("canopen", [opts](const hw::HardwareConfig& cfg) -> Result<hw::BackendParts> {
    const char* robot = cfg.model == hw::DeviceModel::kUlrr      ? "ulrr"
                        : cfg.model == hw::DeviceModel::kSpindle ? "spindle"
                                                                 : nullptr;
    if (!robot) return error("canopen backend: the device model must be spindle or ulrr");
    std::string bus_file, iface;
    std::unique_ptr<hw::ConfigFile> own;
    hw::ConfigFile* file = cfg.config;
    if (!file && !cfg.config_file.empty()) {
      auto f = hw::ConfigFile::open(cfg.config_file);
      if (!f) return tl::unexpected(f.error());
      own = std::move(*f);
      file = own.get();
    }
    if (file) {
      auto s = file->section("canopen");
      bus_file = s.string("bus_config", "");
      iface = s.string("interface", "");
      if (!file->ok()) return tl::unexpected(file->finish().error());
    }
    if (!opts.bus_config.empty()) bus_file = opts.bus_config;
    if (!opts.interface.empty()) iface = opts.interface;
    auto bus = bus_file.empty() ? parse_bus_config(embedded_bus_config(robot), std::string("built-in ") + robot + ".toml")
                                : load_bus_config(bus_file);
    if (!bus) return tl::unexpected(bus.error());
    if (!bus->robot.empty() && bus->robot != robot) {
      return error("canopen backend: bus configuration is for '" + bus->robot + "', the device is '" + robot + "'");
    }
    if (!iface.empty()) bus->interface = iface;
    if (opts.torque_drives) use_torque_drives(*bus);
    return make_canopen_parts(std::move(*bus), cfg.period, nullptr, cfg.model, opts.simulation, &cfg,
                              CaptureOptions{opts.capture_path, opts.capture_format});
  });
}

}  // namespace rehab::canopen
