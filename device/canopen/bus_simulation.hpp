#pragma once
// What the CANopen backend's "virtual" interface stands for: nodes simulated
// in this process (rehab::canopen_sim provides simulated CiA 402 drives,
// rehab::canopen_plant the same drives coupled to the simulated robot).
// The backend only knows this interface, so a production build links no
// simulated node.
#include <cstdint>
#include <functional>
#include <memory>

#include "device/canopen/can_channel.hpp"
#include "device/canopen/config.hpp"
#include "device/core/result.hpp"

namespace rehab::hardware {
struct BackendParts;
struct HardwareConfig;
struct JointCommand;
}  // namespace rehab::hardware

namespace rehab::canopen {

// The nodes behind the "virtual" interface, simulated in this process: the
// channel the master talks on, and the simulated nodes answering on it,
// stepped on the caller's thread (the cycle's, the keep-alive thread's or
// the master's idle hook during blocking SDO).
class BusSimulation {
 public:
  virtual ~BusSimulation() = default;
  // The master's end of the simulated bus (set-up; called once).
  virtual std::unique_ptr<can::CanChannel> open_master_channel() = 0;
  // Powers every simulated node on: each sends its boot-up message (set-up).
  virtual void power_on(std::int64_t now_ns) = 0;
  // Advances the simulated nodes to now_ns. Cycle path: no allocation, no
  // logging, no blocking beyond the virtual bus's short internal mutexes.
  virtual void step(std::int64_t now_ns) noexcept = 0;
  // Sensors simulated with the nodes that are not on the bus, e.g. the
  // handle's force/torque sensor of a simulated robot: added to the
  // backend's parts (set-up). None by default.
  virtual void add_sensors(hardware::BackendParts& /*parts*/) {}
  // What the simulated world sees of the controller's command besides the
  // bus (the virtual patient watches the displayed target). Cycle path,
  // called by the backend's write() before the bus is written.
  virtual void observe_command(const hardware::JointCommand& /*cmd*/) noexcept {}
};
// Builds the simulation of a bus configuration's drives (set-up). `device`
// is the device's hardware configuration (its file's [sim] / [patient]
// tables, the seed) when the backend is built by the registry, else null.
using BusSimulationFactory =
    std::function<Result<std::unique_ptr<BusSimulation>>(const BusConfig&, const hardware::HardwareConfig* device)>;

}  // namespace rehab::canopen
