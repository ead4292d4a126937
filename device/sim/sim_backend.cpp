#include "device/sim/sim_backend.hpp"

#include <algorithm>
#include <cmath>

namespace rehab::sim {
namespace {

using hardware::CommandMode;
using hardware::Duration;
using hardware::HwResult;
using hardware::TimePoint;

double seconds(Duration d) { return static_cast<double>(d.count()) * 1e-9; }

class SimActuators final : public hardware::ActuatorInterface {
 public:
  explicit SimActuators(std::shared_ptr<SimWorld> w) : w_(std::move(w)) {}
  SimWorld& world() { return *w_; }

  std::uint32_t supported_modes() const noexcept override {
    return hardware::mode_bit(CommandMode::kNone) | hardware::mode_bit(CommandMode::kEffort) |
           hardware::mode_bit(CommandMode::kPosition) | hardware::mode_bit(CommandMode::kVelocity);
  }

  HwResult write(TimePoint, Duration period) noexcept override {
    hardware::JointCommand cmd = command_;
    HwResult r{};
    if (lifecycle_state() != hardware::LifecycleState::kActive) {
      cmd.mode = CommandMode::kNone;  // drives disabled
    } else {
      for (std::size_t i = 0; i < 3; ++i) {
        if (!std::isfinite(cmd.effort_si[i]) || !std::isfinite(cmd.position_si[i]) ||
            !std::isfinite(cmd.velocity_si[i])) {
          cmd.mode = CommandMode::kNone;
          r = fail(hardware::HardwareFault{hardware::FaultCode::kHardwareFault, static_cast<std::uint32_t>(i),
                                           0.0, 0.0, 1});
          break;
        }
      }
    }
    // The virtual patient watches the display (intent "display").
    if (cmd.displayed_target_valid)
      w_->plant.patient().set_display_target(w_->plant.time_s(), cmd.displayed_target_task_si);
    else
      w_->plant.patient().clear_display_target();
    w_->plant.step(cmd, seconds(period));
    return r;
  }

  void describe(hardware::HardwareInfo& info) const override {
    const auto& p = w_->plant.params();
    for (std::size_t i = 0; i < 3; ++i) {
      info.joints[i].kind = p.joints[i].kind;
      info.joints[i].limits.max_effort_si = p.joints[i].max_effort_si;
      info.joints[i].limits.max_velocity_si = p.joints[i].max_velocity_si;
    }
    info.serial = "SIM-" + std::to_string(p.seed);
  }

 protected:
  Status on_configure(const hardware::HardwareConfig&) override { return {}; }
  Status on_activate() override {
    command_ = hardware::JointCommand{};
    return {};
  }
  Status on_deactivate() override {
    command_ = hardware::JointCommand{};
    return {};
  }

 private:
  std::shared_ptr<SimWorld> w_;
};

class SimJointSensors final : public hardware::JointSensorInterface {
 public:
  explicit SimJointSensors(std::shared_ptr<SimWorld> w) : w_(std::move(w)) {}

  HwResult read(TimePoint time, Duration period) noexcept override {
    auto& plant = w_->plant;
    if (plant.encoder_failed())
      return fail(hardware::HardwareFault{hardware::FaultCode::kSensorFault, 0, 0.0, 0.0, 2});
    const Axes pos = plant.encoder_position();
    const double dt = seconds(period);
    if (!init_) {
      pos_hat_ = pos;
      vel_hat_ = Axes{};
      init_ = true;
    }
    // Type-2 tracking observer (PLL-like), bandwidth w: the velocity a servo
    // drive reports from a quantised encoder.
    const double w = std::min(2.0 * 3.141592653589793 * plant.params().velocity_observer_hz, 0.5 / std::max(dt, 1e-6));
    const double k1 = 2.0 * 0.8 * w, k2 = w * w;
    for (std::size_t i = 0; i < 3; ++i) {
      const double e = pos[i] - pos_hat_[i];
      vel_hat_[i] += dt * k2 * e;
      pos_hat_[i] += dt * (vel_hat_[i] + k1 * e);
    }
    state_buf_.position_si = pos;
    state_buf_.velocity_si = vel_hat_;
    state_buf_.effort_si = plant.applied_effort();
    stamp_mono_ns_ = time.count();
    return {};
  }

  void describe(hardware::HardwareInfo& info) const override {
    const auto& p = w_->plant.params();
    for (std::size_t i = 0; i < 3; ++i) {
      info.joints[i].limits.position_min_si = p.joints[i].position_min_si;
      info.joints[i].limits.position_max_si = p.joints[i].position_max_si;
      info.joints[i].encoder_resolution_si = p.joints[i].encoder_step_si();
    }
  }

 protected:
  Status on_configure(const hardware::HardwareConfig&) override { return {}; }
  Status on_activate() override {
    init_ = false;
    return {};
  }

 private:
  std::shared_ptr<SimWorld> w_;
  bool init_ = false;
  Axes pos_hat_{}, vel_hat_{};
};

class SimFtSensor final : public hardware::ForceTorqueSensorInterface {
 public:
  explicit SimFtSensor(std::shared_ptr<SimWorld> w) : w_(std::move(w)) {}

  HwResult read(TimePoint time, Duration) noexcept override {
    if (w_->plant.ft_failed())
      return fail(hardware::HardwareFault{hardware::FaultCode::kSensorFault, hardware::kNoAxis, 0.0, 0.0, 3});
    wrench_ = w_->plant.measure_wrench();
    stamp_mono_ns_ = time.count();
    return {};
  }
  void describe(hardware::HardwareInfo& info) const override {
    const auto& p = w_->plant.params();
    info.max_handle_force_N = p.ft.range_force_N;
    info.max_handle_torque_Nm = p.ft.range_torque_Nm;
    info.wrench_tared = false;
  }

 protected:
  Status on_configure(const hardware::HardwareConfig&) override { return {}; }

 private:
  std::shared_ptr<SimWorld> w_;
};

}  // namespace

Result<hardware::BackendParts> make_sim_parts(const SimParams& p, std::shared_ptr<SimWorld>* world_out) {
  if (auto v = p.validate(); !v) return tl::unexpected(v.error());
  auto world = std::make_shared<SimWorld>(p);
  hardware::BackendParts parts;
  parts.actuators = std::make_unique<SimActuators>(world);
  parts.joint_sensors = std::make_unique<SimJointSensors>(world);
  parts.ft_sensor = std::make_unique<SimFtSensor>(world);
  if (world_out) *world_out = world;
  return parts;
}

Result<std::unique_ptr<hardware::HardwareSystem>> make_sim_system(const SimParams& p,
                                                                  const hardware::HardwareConfig& cfg,
                                                                  std::shared_ptr<SimWorld>* world_out) {
  auto parts = make_sim_parts(p, world_out);
  if (!parts) return tl::unexpected(parts.error());
  return std::make_unique<hardware::HardwareSystem>("sim", std::move(*parts), cfg);
}

Result<SimParams> params_for(const hardware::HardwareConfig& cfg) {
  if (cfg.model != DeviceModel::kSpindle && cfg.model != DeviceModel::kUlrr)
    return error("sim backend: the device model must be spindle or ulrr");
  SimParams p;
  if (cfg.config != nullptr) {
    auto r = read_sim_params(cfg.model, *cfg.config);
    if (!r) return tl::unexpected(r.error());
    p = *r;
  } else if (!cfg.config_file.empty()) {
    auto f = hardware::ConfigFile::open(cfg.config_file);
    if (!f) return tl::unexpected(f.error());
    auto r = read_sim_params(cfg.model, **f);
    if (!r) return tl::unexpected(r.error());
    p = *r;
  } else {
    p = default_sim_params(cfg.model);
  }
  if (cfg.seed != 0) {
    p.seed = cfg.seed;
    if (cfg.config == nullptr || !cfg.config->section("patient").has("seed")) p.patient.seed = cfg.seed;
  }
  return p;
}

Status register_backend(hardware::Registry& reg) {
  return reg.add("sim", [](const hardware::HardwareConfig& cfg) -> Result<hardware::BackendParts> {
    auto p = params_for(cfg);
    if (!p) return tl::unexpected(p.error());
    return make_sim_parts(*p);
  });
}

SimWorld* world_of(hardware::HardwareSystem& sys) noexcept {
  auto* a = dynamic_cast<SimActuators*>(&sys.actuators());
  return a != nullptr ? &a->world() : nullptr;
}

}  // namespace rehab::sim
