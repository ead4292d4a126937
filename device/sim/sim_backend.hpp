#pragma once
// The "sim" hardware backend: SimPlant behind the hardware interfaces.
//
//   hardware::Registry reg;
//   sim::register_backend(reg);                  // adds "sim"
//   auto sys = reg.create("sim", cfg);           // reads [sim] and [patient] of cfg.config
//
// The world advances in ActuatorInterface::write(): one control period per
// call, whatever the lifecycle state (an inactive robot still exists; its
// drives are then torque-free). read() samples the encoders (quantised),
// the drive's velocity estimate (a type-2 tracking observer, as a servo
// drive reports it) and the applied effort; the F/T sensor adds bias and
// noise. Deterministic under HardwareConfig::seed.
#include <memory>

#include "device/hardware/system.hpp"
#include "device/sim/plant.hpp"

namespace rehab::sim {

// Shared by the three components of one simulated robot.
struct SimWorld {
  explicit SimWorld(const SimParams& p) : plant(p) {}
  SimPlant plant;
};

Status register_backend(hardware::Registry& reg);

// The simulation's parameters for a device, as the "sim" backend reads them:
// [sim...] and [patient] of cfg.config (or of cfg.config_file) over the
// model's defaults, and cfg.seed (when non-zero) for the plant and, unless
// the file sets [patient] seed, the patient. Set-up.
Result<SimParams> params_for(const hardware::HardwareConfig& cfg);

// Builds the components directly from parameters (tests, tools).
Result<hardware::BackendParts> make_sim_parts(const SimParams& p, std::shared_ptr<SimWorld>* world_out = nullptr);
// A complete, unconfigured system (tests, tools).
Result<std::unique_ptr<hardware::HardwareSystem>> make_sim_system(const SimParams& p,
                                                                  const hardware::HardwareConfig& cfg,
                                                                  std::shared_ptr<SimWorld>* world_out = nullptr);
// The world behind a system built by this backend, or null.
SimWorld* world_of(hardware::HardwareSystem& sys) noexcept;

}  // namespace rehab::sim
