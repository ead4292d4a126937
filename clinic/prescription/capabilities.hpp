#pragma once
// What a device model can run and within which limits: the reference every
// prescription is validated against (validation in plan.hpp).
//
// The limits come from the device's own DeviceInfo where it reports them
// (handle force and torque, ULRR geometry and lift range) and from built-in
// defaults per model otherwise. The built-in defaults are conservative
// platform values, not measured device limits: deploy/clinic/README.md lists
// them; a device's risk analysis should supply the real ones via DeviceInfo.
//
// What each model runs, the ULRR exercise geometry (for the range-of-motion
// check) and the SPINDLE ADL profiles are the exercise catalogue's
// (idl/contract/catalogue.hpp), the same numbers the device builds its
// references from. The clinic assumes each ADL task's rotation is about the
// axes the profile turns (AdlPreset::axes) when it checks the amplitude
// against the patient's range of motion; the device supervisor enforces the
// per-axis range in any case.
//
// Units SI. Thread safety: plain values; the preset tables are constant.
#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "clinic/prescription/domain.hpp"
#include "idl/contract/catalogue.hpp"
#include "idl/contract/ids.hpp"

namespace rehab::prescription {

// Closed interval [min, max].
struct Range {
  double min = 0.0;
  double max = 0.0;
  bool contains(double v) const noexcept { return v >= min && v <= max; }
};

struct DeviceCaps {
  DeviceModel model = DeviceModel::kUnknown;
  std::string source;  // where the limits came from, for messages

  // Task-space range the device can reach (see domain.hpp for the axes).
  std::array<AxisRange, 3> rom_si{};
  double max_speed_si = 0.0;   // handle: m/s (ULRR) or rad/s (SPINDLE)
  double max_force_N = 0.0;    // handle interaction force
  double max_torque_Nm = 0.0;  // handle interaction torque (SPINDLE; 0 on the ULRR)
  Range reach_m;               // ULRR: horizontal distance of the handle from the drive axis

  std::vector<Mode> modes;
  std::vector<Trajectory> passive_trajectories;  // passive trajectory and assist-as-needed
  std::vector<Trajectory> spring_trajectories;   // cooperative-spring reference (kNone: free)
  std::vector<AdlTask> adl_tasks;                // SPINDLE profiles and admittance objects

  Range path_size_m;           // ULRR
  Range path_speed_m_s;        // ULRR
  Range amplitude_rad;         // SPINDLE
  Range rotation_speed_rad_s;  // SPINDLE
  Range spring_stiffness;      // N/m (ULRR) or Nm/rad (SPINDLE)
  Range admittance_mass;       // kg (ULRR) or kg m^2 (SPINDLE)
  Range admittance_damping;    // N s/m or Nm s/rad
  Range admittance_stiffness;  // N/m or Nm/rad
  Range assist_gain;           // fraction
  Range assist_deadband_si;    // m or rad
  Range repetitions;
  Range duration_s;
  Range rest_s;
  std::uint32_t max_blocks = static_cast<std::uint32_t>(contract::kMaxPlanBlocks);  // msg::Prescription::blocks bound
  Range sessions_per_day;
  Range sessions_per_week;

  bool supports(Mode m) const noexcept;
  bool supports(AdlTask t) const noexcept;
};

// Built-in capabilities of a model; kUnknown gives no modes at all.
DeviceCaps default_caps(DeviceModel model);
// The capabilities of one device: defaults of its model overlaid with what
// its DeviceInfo reported (positive, finite values only).
DeviceCaps device_caps(const Device& device);

// The ULRR exercise geometry (idl/contract/catalogue.hpp).
using contract::PathBox;
using contract::ulrr_paper_size_m;
using contract::ulrr_path_box;

// SPINDLE ADL task presets: the profile's rotation axes and nominal
// amplitude and speed, and the virtual object's admittance.
struct AdlPreset {
  AdlTask task = AdlTask::kNone;
  std::array<bool, 3> axes{};  // rotation about X, Y, Z'
  double amplitude_rad = 0.0;
  double speed_rad_s = 0.0;
  double inertia_kgm2 = 0.0;
  double damping_Nms_rad = 0.0;
  double stiffness_Nm_rad = 0.0;
};
// nullopt for kNone.
std::optional<AdlPreset> adl_preset(AdlTask task) noexcept;

}  // namespace rehab::prescription
