#include "device/canopen/sim_bus.hpp"

#include <cmath>

#include "device/canopen/drive_config.hpp"

namespace rehab::canopen {

SimulatedBus::SimulatedBus(const BusConfig& cfg) : bus_(4096), rack_(bus_) {
  for (const auto& d : cfg.drives) {
    // The simulated encoder reports where the simulated robot is, in counts.
    const double init = std::isfinite(d.sim_initial_position) ? d.sim_initial_position : d.offset;
    rack_.add(SimDriveParams{.node = d.node,
                             .initial_position_counts = static_cast<double>(Scaling(d).position_counts(init))});
  }
}

std::unique_ptr<can::CanChannel> SimulatedBus::open_master_channel() { return bus_.open("master"); }

void SimulatedBus::power_on(std::int64_t now_ns) { rack_.power_on_all(now_ns); }

void SimulatedBus::step(std::int64_t now_ns) noexcept { rack_.step(now_ns); }

BusSimulationFactory simulated_drives() {
  return [](const BusConfig& cfg, const hardware::HardwareConfig*) -> Result<std::unique_ptr<BusSimulation>> {
    return std::unique_ptr<BusSimulation>(std::make_unique<SimulatedBus>(cfg));
  };
}

SimulatedBus* as_simulated(BusSimulation* sim) noexcept { return dynamic_cast<SimulatedBus*>(sim); }

}  // namespace rehab::canopen
