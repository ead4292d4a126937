#include "device/canopen/plant_bus.hpp"

#include <algorithm>
#include <cmath>

#include "device/canopen/drive_config.hpp"
#include "device/core/units.hpp"
#include "device/hardware/system.hpp"
#include "device/sim/sim_backend.hpp"

namespace rehab::canopen {

namespace hw = rehab::hardware;

namespace {

// A stalled simulation (a paused loop, a debugger) pauses the world instead of
// integrating a long step at once.
constexpr std::int64_t kMaxSpanNs = 50'000'000;

// The handle's force/torque sensor of the simulated robot, read from the plant.
class PlantFtSensor final : public hw::ForceTorqueSensorInterface {
 public:
  explicit PlantFtSensor(std::shared_ptr<PlantWorld> w) : w_(std::move(w)) {}

  hw::HwResult read(hw::TimePoint time, hw::Duration) noexcept override {
    // The keep-alive thread may be stepping the plant: never wait for it, keep the last sample.
    if (!w_->try_lock(20000)) return {};
    const bool failed = w_->plant.ft_failed();
    if (!failed) wrench_ = w_->plant.measure_wrench();
    w_->unlock();
    if (failed) return fail(hw::HardwareFault{hw::FaultCode::kSensorFault, hw::kNoAxis, 0.0, 0.0, 3});
    stamp_mono_ns_ = time.count();
    return {};
  }
  void describe(hw::HardwareInfo& info) const override {
    const auto& p = w_->plant.params();
    info.max_handle_force_N = p.ft.range_force_N;
    info.max_handle_torque_Nm = p.ft.range_torque_Nm;
    info.wrench_tared = false;
  }

 protected:
  Status on_configure(const hw::HardwareConfig&) override { return {}; }

 private:
  std::shared_ptr<PlantWorld> w_;
};

hw::DeviceModel model_of(const BusConfig& cfg, const hw::HardwareConfig* device) {
  if (device != nullptr && device->model != hw::DeviceModel::kUnknown) return device->model;
  if (cfg.robot == "ulrr") return hw::DeviceModel::kUlrr;
  if (cfg.robot == "spindle") return hw::DeviceModel::kSpindle;
  return hw::DeviceModel::kUnknown;
}

}  // namespace

Result<std::unique_ptr<PlantBus>> PlantBus::create(const BusConfig& cfg, sim::SimParams p) {
  if (cfg.drives.size() != 3) {
    return error("simulated robot: the bus configuration has " + std::to_string(cfg.drives.size()) +
                 " drives, the robot 3 joints");
  }
  // The drives' transmission and encoder are the robot's.
  for (std::size_t i = 0; i < 3; ++i) {
    const DriveConfig& d = cfg.drives[i];
    sim::JointParams& j = p.joints[i];
    const bool linear = j.kind == hw::JointKind::kPrismatic;
    if (linear != (d.kind == AxisKind::linear)) {
      return error("simulated robot: drive '" + d.joint + "' is " + (d.kind == AxisKind::linear ? "linear" : "rotary") +
                   ", joint " + std::to_string(i) + " of the robot is " + (linear ? "prismatic" : "revolute"));
    }
    j.gear_ratio = d.gear_ratio;
    if (linear) j.lead_m = d.lead_m;
    j.encoder_counts_per_rev = d.counts_per_rev;
  }
  const int substeps = std::max(1, p.substeps);
  p.substeps = 1;  // PlantBus steps it, one control period in `substeps` steps
  if (auto v = p.validate(); !v) return tl::unexpected(v.error());
  auto world = std::make_shared<PlantWorld>(p);
  if (!p.initial_task_set) {
    // Where the drives say the robot is (the home posture unless configured).
    hw::Axes q{};
    bool all = true;
    for (std::size_t i = 0; i < 3; ++i) {
      q[i] = cfg.drives[i].sim_initial_position;
      all = all && std::isfinite(q[i]);
    }
    if (all) {
      if (auto ok = world->plant.reset_joints(q); !ok) {
        char b[160];
        std::snprintf(b, sizeof b, "simulated robot: cannot start at the drives' initial positions %.4f, %.4f, %.4f: %s",
                      q[0], q[1], q[2], ok.error().message.c_str());
        return error(b);
      }
    }
  }
  std::unique_ptr<PlantBus> bus(new PlantBus(cfg, std::move(world)));
  const auto period_ns = std::chrono::nanoseconds(cfg.sync_period).count();
  bus->h_ns_ = std::max<std::int64_t>(10'000, period_ns / substeps);
  bus->observer_w_ = 2.0 * kPi * p.velocity_observer_hz;
  for (std::size_t i = 0; i < 3; ++i) {
    const Scaling sc(cfg.drives[i]);
    Joint& j = bus->joints_[i];
    j.counts_per_unit = sc.counts_per_unit();
    j.offset = sc.offset();
    j.effort_per_permille = sc.effort(1000) / 1000.0;
    j.kp = p.drive.kp[i];
    j.kd = p.drive.kd[i];
    j.coulomb_ff = p.joints[i].coulomb_si;
    j.viscous_ff = p.joints[i].viscous_si;
    j.ff_velocity_scale = std::max(1e-6, 0.01 * p.joints[i].max_velocity_si);
    j.gravity = p.joints[i].gravity_load_si;
    j.brake = j.gravity != 0.0;
    const double counts = (bus->plant().encoder_position()[i] - j.offset) * j.counts_per_unit;
    j.pos_hat = counts;
    bus->rack().drive(i).set_coupled(true);
    bus->rack().drive(i).set_feedback(counts, 0.0, 0.0);
  }
  return bus;
}

PlantBus::PlantBus(const BusConfig& cfg, std::shared_ptr<PlantWorld> world)
    : SimulatedBus(cfg), world_(std::move(world)) {}

void PlantBus::power_on(std::int64_t now_ns) {
  t_ns_ = now_ns;
  SimulatedBus::power_on(now_ns);
}

void PlantBus::step(std::int64_t now_ns) noexcept {
  world_->lock();
  advance(now_ns);
  world_->unlock();
  SimulatedBus::step(now_ns);  // the drives handle their frames (SYNC: new set-points, TPDOs) at now
}

void PlantBus::advance(std::int64_t now_ns) noexcept {
  if (t_ns_ < 0) {
    t_ns_ = now_ns;
    return;
  }
  std::int64_t span = now_ns - t_ns_;
  if (span <= 0) return;
  span = std::min(span, kMaxSpanNs);
  const std::int64_t start = now_ns - span;
  const auto n = std::max<std::int64_t>(1, (span + h_ns_ - 1) / h_ns_);
  const double dt = static_cast<double>(span) * 1e-9 / static_cast<double>(n);
  sim::SimPlant& plant = world_->plant;
  hw::JointCommand cmd;
  cmd.mode = hw::CommandMode::kEffort;
  for (std::int64_t k = 1; k <= n; ++k) {
    const std::int64_t t = start + span * k / n;
    const hw::Axes enc = plant.encoder_position();
    const hw::Axes& omega = plant.motor_velocity();
    for (std::size_t i = 0; i < 3; ++i) {
      Joint& j = joints_[i];
      const DriveDemand d = rack().drive(i).demand(t, dt);
      double tau = 0.0;
      switch (d.kind) {
        case DriveDemand::Kind::off:
          if (j.brake) {
            if (!j.braked) j.brake_position = enc[i];
            j.braked = true;
            tau = j.gravity + j.kp * (j.brake_position - enc[i]) - j.kd * omega[i];
          }
          break;
        case DriveDemand::Kind::torque: tau = d.torque_permille * j.effort_per_permille; break;
        case DriveDemand::Kind::position: {
          const double ref = d.position_counts / j.counts_per_unit + j.offset;
          const double vref = d.velocity_counts / j.counts_per_unit;
          // The loop of the "sim" backend's position mode (on the encoder and the motor's velocity)
          // with the friction feed-forward the controller applies in effort mode.
          tau = j.gravity + j.kp * (ref - enc[i]) + j.kd * (vref - omega[i]) +
                j.coulomb_ff * std::tanh(vref / j.ff_velocity_scale) + j.viscous_ff * vref;
          break;
        }
      }
      if (d.kind != DriveDemand::Kind::off) j.braked = false;
      cmd.effort_si[i] = std::isfinite(tau) ? tau : 0.0;
    }
    plant.step(cmd, dt);  // saturates at the motors' peak torque
    ++steps_;
    feed_back(dt);
  }
  t_ns_ = now_ns;
}

void PlantBus::feed_back(double dt) noexcept {
  sim::SimPlant& plant = world_->plant;
  const hw::Axes enc = plant.encoder_position();
  const hw::Axes& applied = plant.applied_effort();
  // Type-2 tracking observer on the quantised encoder: the velocity a servo drive reports.
  const double w = std::min(observer_w_, 0.5 / std::max(dt, 1e-6));
  const double k1 = 2.0 * 0.8 * w, k2 = w * w;
  for (std::size_t i = 0; i < 3; ++i) {
    Joint& j = joints_[i];
    const double counts = (enc[i] - j.offset) * j.counts_per_unit;
    const double e = counts - j.pos_hat;
    j.vel_hat += dt * k2 * e;
    j.pos_hat += dt * (j.vel_hat + k1 * e);
    rack().drive(i).set_feedback(counts, j.vel_hat, applied[i] / j.effort_per_permille);
  }
}

void PlantBus::add_sensors(hw::BackendParts& parts) { parts.ft_sensor = std::make_unique<PlantFtSensor>(world_); }

void PlantBus::observe_command(const hw::JointCommand& cmd) noexcept {
  world_->lock();
  auto& patient = world_->plant.patient();
  if (cmd.displayed_target_valid) patient.set_display_target(world_->plant.time_s(), cmd.displayed_target_task_si);
  else patient.clear_display_target();
  world_->unlock();
}

BusSimulationFactory plant_drives() {
  return [](const BusConfig& cfg, const hw::HardwareConfig* device) -> Result<std::unique_ptr<BusSimulation>> {
    const hw::DeviceModel model = model_of(cfg, device);
    if (model == hw::DeviceModel::kUnknown) return error("simulated robot: the device model must be spindle or ulrr");
    sim::SimParams p;
    if (device != nullptr) {
      hw::HardwareConfig c = *device;
      c.model = model;
      auto r = sim::params_for(c);
      if (!r) return tl::unexpected(r.error());
      p = *r;
    } else {
      p = sim::default_sim_params(model);
    }
    auto bus = PlantBus::create(cfg, std::move(p));
    if (!bus) return tl::unexpected(bus.error());
    return std::unique_ptr<BusSimulation>(std::move(*bus));
  };
}

BusSimulationFactory plant_drives(sim::SimParams params) {
  return [params](const BusConfig& cfg, const hw::HardwareConfig*) -> Result<std::unique_ptr<BusSimulation>> {
    auto bus = PlantBus::create(cfg, params);
    if (!bus) return tl::unexpected(bus.error());
    return std::unique_ptr<BusSimulation>(std::move(*bus));
  };
}

PlantBus* as_plant_bus(BusSimulation* sim) noexcept { return dynamic_cast<PlantBus*>(sim); }

}  // namespace rehab::canopen
