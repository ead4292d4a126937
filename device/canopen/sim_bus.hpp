#pragma once
// Simulated CiA 402 drives behind the CANopen backend's "virtual" interface:
// a VirtualCanBus with one SimDrive per [[drive]] of the bus configuration,
// each starting where the configuration says the simulated robot is
// (sim_initial_position, else the drive's offset), in encoder counts. Each
// drive moves its own motor model; PlantBus (plant_bus.hpp) couples the same
// drives to the simulated robot instead.
//
//   canopen::BackendOptions o{.interface = "virtual", .simulation = canopen::simulated_drives()};
//
// Threading: as BusSimulation (step on one thread at a time); the rack's
// fault injection (SimDrive::inject / restore) from any thread.
#include <memory>

#include "device/canopen/bus_simulation.hpp"
#include "device/canopen/sim_drive.hpp"
#include "device/canopen/virtual_can.hpp"

namespace rehab::canopen {

class SimulatedBus : public BusSimulation {
 public:
  explicit SimulatedBus(const BusConfig& cfg);
  std::unique_ptr<can::CanChannel> open_master_channel() override;
  void power_on(std::int64_t now_ns) override;
  void step(std::int64_t now_ns) noexcept override;

  [[nodiscard]] SimDriveRack& rack() noexcept { return rack_; }
  [[nodiscard]] can::VirtualCanBus& bus() noexcept { return bus_; }

 private:
  can::VirtualCanBus bus_;  // before rack_: the drives' channels close first
  SimDriveRack rack_;
};

// The factory for BackendOptions::simulation / make_canopen_parts.
BusSimulationFactory simulated_drives();

// The simulated drives behind a simulation made by simulated_drives()
// (CanopenBus::simulation()), else null.
[[nodiscard]] SimulatedBus* as_simulated(BusSimulation* sim) noexcept;

}  // namespace rehab::canopen
