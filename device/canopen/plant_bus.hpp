#pragma once
// Simulated CiA 402 drives that move the simulated robot: the "virtual"
// interface of rehab-device --hardware canopen. The same SimDrives as
// SimulatedBus (state machine, SDO, PDOs, heartbeats, EMCY, injectable
// faults) on a virtual bus, but instead of their own motor models they act
// on one SimPlant with its VirtualPatient (device/sim, the plant of the "sim"
// backend):
//   - CSP / IP / PP: the drive's own position loop (the plant's drive gains,
//     [sim.drive] kp / kd, the loop the "sim" backend's position mode uses)
//     tracks the drive's reference (IP: linear interpolation over 0x60C2;
//     CSP: over the SYNC interval) on the simulated motor's encoder;
//   - CST: the master's torque target (0x6071) goes to the motor as it is;
//   - quick stop / fault reaction: a ramp at the quick-stop deceleration,
//     then holding; disabled: torque-free, except an axis with a gravity
//     load (the ULRR lift), which its holding brake keeps where it is.
// The plant steps at its own rate (control period / [sim] substeps) with the
// drives' torques; 0x6064 is its encoder (quantised to the drive's counts),
// 0x606C a tracking observer on it ([sim] velocity_observer_hz, as the "sim"
// backend reports), 0x6077 the torque the motor applied. The robot's handle
// force/torque sensor is not on the bus: add_sensors() gives the backend an
// F/T sensor that reads the plant (bias, noise, as in the "sim" backend).
//
// The plant takes the transmission and encoder of the bus configuration
// (gear ratio, lead, counts per revolution), so the drives' scaling and the
// robot agree by construction; it starts where the drives' sim_initial_position
// say (the robot's home posture by default), unless [sim] initial_task is set.
//
// Threading: as BusSimulation (step() on one thread at a time); the F/T
// sensor's read() may run on the control thread while the keep-alive thread
// steps the bus: the plant is guarded by a spin flag that read() only tries
// (it then keeps its last sample), so neither blocks. Fault injection on the
// drives (SimDrive::inject / restore) from any thread; plant() only while
// nobody cycles the bus or from the thread that does (tests).
#include <atomic>
#include <memory>

#include "device/canopen/sim_bus.hpp"
#include "device/sim/plant.hpp"

namespace rehab::canopen {

// The simulated robot shared by the bus simulation and its F/T sensor.
struct PlantWorld {
  explicit PlantWorld(const sim::SimParams& p) : plant(p) {}
  sim::SimPlant plant;
  std::atomic_flag busy = ATOMIC_FLAG_INIT;
  bool try_lock(int spins) noexcept {
    for (int i = 0; i < spins; ++i) {
      if (!busy.test_and_set(std::memory_order_acquire)) return true;
    }
    return false;
  }
  void lock() noexcept {
    while (busy.test_and_set(std::memory_order_acquire)) {
    }
  }
  void unlock() noexcept { busy.clear(std::memory_order_release); }
};

class PlantBus final : public SimulatedBus {
 public:
  // Set-up. Fails when a drive's axis kind differs from the robot's joint,
  // or when the robot cannot be where the drives' initial positions say.
  [[nodiscard]] static Result<std::unique_ptr<PlantBus>> create(const BusConfig& cfg, sim::SimParams params);

  void power_on(std::int64_t now_ns) override;
  void step(std::int64_t now_ns) noexcept override;
  void add_sensors(hardware::BackendParts& parts) override;
  void observe_command(const hardware::JointCommand& cmd) noexcept override;

  [[nodiscard]] sim::SimPlant& plant() noexcept { return world_->plant; }
  // Plant steps taken so far (tests).
  [[nodiscard]] std::uint64_t plant_steps() const noexcept { return steps_; }

 private:
  PlantBus(const BusConfig& cfg, std::shared_ptr<PlantWorld> world);
  void advance(std::int64_t now_ns) noexcept;
  void feed_back(double dt) noexcept;

  struct Joint {
    double counts_per_unit = 1.0;  // signed (direction), from the drive's Scaling
    double offset = 0.0;           // joint value at zero counts
    double effort_per_permille = 1.0;
    double kp = 0.0, kd = 0.0;     // the drive's position loop, joint units
    // Its friction feed-forward along the reference velocity (a drive tuned on this robot).
    double coulomb_ff = 0.0, viscous_ff = 0.0, ff_velocity_scale = 1.0;
    double gravity = 0.0;          // the load the drive's torque offset carries (0x60B2, set at commissioning)
    bool brake = false;            // a holding brake (gravity-loaded axis)
    bool braked = false;
    double brake_position = 0.0;
    double pos_hat = 0.0, vel_hat = 0.0;  // velocity observer, counts
  };
  std::shared_ptr<PlantWorld> world_;
  std::array<Joint, 3> joints_{};
  std::int64_t t_ns_ = -1;      // the plant's time on the bus's time line
  std::int64_t h_ns_ = 250'000;  // plant step
  double observer_w_ = 0.0;     // rad/s
  std::uint64_t steps_ = 0;
};

// The factory for BackendOptions::simulation: the plant's parameters from
// the device's configuration ([sim...], [patient], the seed; sim::params_for),
// or the model's defaults when there is none.
BusSimulationFactory plant_drives();
// The same with given parameters (tests, tools).
BusSimulationFactory plant_drives(sim::SimParams params);

// The plant-coupled drives behind a simulation made by plant_drives(), else null.
[[nodiscard]] PlantBus* as_plant_bus(BusSimulation* sim) noexcept;

}  // namespace rehab::canopen
