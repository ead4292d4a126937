#include "clinic/prescription/capabilities.hpp"

#include <algorithm>
#include <cmath>

#include "idl/contract/catalogue.hpp"
#include "device/core/units.hpp"

namespace rehab::prescription {

namespace {
constexpr double kDeg = kPi / 180.0;
constexpr double kMm = 1e-3;

bool positive(double v) noexcept { return std::isfinite(v) && v > 0.0; }

void common_dose(DeviceCaps& c) {
  c.repetitions = {1, 500};
  c.duration_s = {10, 3600};
  c.rest_s = {0, 600};
  c.sessions_per_day = {1, 6};
  c.sessions_per_week = {1, 42};
  const auto modes = contract::prescribable_modes();
  c.modes.assign(modes.begin(), modes.end());
  c.assist_gain = {0.0, 1.0};
}

// What the model runs: the exercise catalogue's lists.
void exercises(DeviceCaps& c) {
  const auto refs = contract::reference_trajectories(c.model);
  const auto springs = contract::spring_trajectories(c.model);
  const auto adl = contract::adl_tasks(c.model);
  c.passive_trajectories.assign(refs.begin(), refs.end());
  c.spring_trajectories.assign(springs.begin(), springs.end());
  c.adl_tasks.assign(adl.begin(), adl.end());
}

DeviceCaps ulrr_defaults() {
  DeviceCaps c;
  c.model = DeviceModel::kUlrr;
  c.source = "built-in ULRR defaults";
  c.rom_si = {AxisRange{-0.30, 0.30}, AxisRange{0.10, 0.60}, AxisRange{0.0, 0.30}};
  c.max_speed_si = 0.25;
  c.max_force_N = 80.0;
  c.max_torque_Nm = 0.0;
  // Built geometry l1 = l2 = 315 mm, l3 = l4 = 385 mm: keep 5 % off the
  // stretched-out singularity and 50 mm off the folded one.
  c.reach_m = {0.07 + 0.05, 0.95 * 0.70};
  common_dose(c);
  exercises(c);
  c.path_size_m = {50 * kMm, 300 * kMm};
  c.path_speed_m_s = {10 * kMm, 250 * kMm};
  c.spring_stiffness = {0.005 / kMm, 0.5 / kMm};  // 0.005 .. 0.5 N/mm (paper: 0.02)
  c.admittance_mass = {0.5, 20.0};
  c.admittance_damping = {0.005 / kMm, 0.5 / kMm};  // N s/mm
  c.admittance_stiffness = {0.0, 0.5 / kMm};
  c.assist_deadband_si = {0.0, 50 * kMm};
  return c;
}

DeviceCaps spindle_defaults() {
  DeviceCaps c;
  c.model = DeviceModel::kSpindle;
  c.source = "built-in SPINDLE defaults";
  // The paper: -90 .. 90 deg about X, Y and Z.
  c.rom_si = {AxisRange{-90 * kDeg, 90 * kDeg}, AxisRange{-90 * kDeg, 90 * kDeg}, AxisRange{-90 * kDeg, 90 * kDeg}};
  c.max_speed_si = 120 * kDeg;
  c.max_force_N = 40.0;
  c.max_torque_Nm = 7.0;  // below the weakest motor's 7.34 Nm
  common_dose(c);
  exercises(c);
  c.amplitude_rad = {5 * kDeg, 90 * kDeg};
  c.rotation_speed_rad_s = {5 * kDeg, 120 * kDeg};
  c.spring_stiffness = {0.001 / kDeg, 0.2 / kDeg};  // Nm/deg
  c.admittance_mass = {0.0005, 0.05};              // kg m^2
  c.admittance_damping = {0.0001 / kDeg, 0.02 / kDeg};
  c.admittance_stiffness = {0.0, 0.2 / kDeg};
  c.assist_deadband_si = {0.0, 30 * kDeg};
  return c;
}
}  // namespace

bool DeviceCaps::supports(Mode m) const noexcept { return std::find(modes.begin(), modes.end(), m) != modes.end(); }
bool DeviceCaps::supports(AdlTask t) const noexcept {
  return std::find(adl_tasks.begin(), adl_tasks.end(), t) != adl_tasks.end();
}

DeviceCaps default_caps(DeviceModel model) {
  switch (model) {
    case DeviceModel::kUlrr: return ulrr_defaults();
    case DeviceModel::kSpindle: return spindle_defaults();
    case DeviceModel::kUnknown: break;
  }
  DeviceCaps c;
  c.source = "unknown device model";
  return c;
}

DeviceCaps device_caps(const Device& device) {
  DeviceCaps c = default_caps(device.model);
  if (!device.report) return c;
  const DeviceReport& r = *device.report;
  c.source = "DeviceInfo of " + device.id + " (calibration version " + std::to_string(r.calibration_version) + ")";
  if (positive(r.max_handle_force_N)) c.max_force_N = r.max_handle_force_N;
  if (device.model == DeviceModel::kSpindle && positive(r.max_handle_torque_Nm)) c.max_torque_Nm = r.max_handle_torque_Nm;
  if (device.model == DeviceModel::kUlrr) {
    const auto& g = r.ulrr_geometry_m;
    if (positive(g[0]) && positive(g[3])) {
      const double reach = g[0] + g[3];
      c.reach_m = {std::fabs(g[0] - g[3]) + 0.05, 0.95 * reach};
    }
    // The lift: its geometry range and its joint limits, whichever is tighter.
    double lo = c.rom_si[2].lower_si, hi = c.rom_si[2].upper_si;
    if (std::isfinite(g[4]) && std::isfinite(g[5]) && g[5] > g[4]) {
      lo = g[4];
      hi = g[5];
    }
    const auto& lift = r.joint_limits[2].position_si;
    if (std::isfinite(lift.lower_si) && std::isfinite(lift.upper_si) && lift.upper_si > lift.lower_si) {
      lo = std::max(lo, lift.lower_si);
      hi = std::min(hi, lift.upper_si);
    }
    if (hi > lo) c.rom_si[2] = {lo, hi};
  }
  return c;
}

std::optional<AdlPreset> adl_preset(AdlTask task) noexcept {
  // The device's profile (contract::adl_motion): the clinic sends its main
  // amplitude and peak speed in every prescription and checks the axes it
  // turns against the patient's range of motion. The virtual object's
  // inertia, damping and stiffness, for a block that gives none, are the
  // device's object on its own axes (contract::adl_object): the values the
  // device uses itself, from the same table.
  if (task == AdlTask::kNone) return std::nullopt;
  const contract::AdlMotion m = contract::adl_motion(task);
  const contract::AdlObject o = contract::adl_object(task);
  std::size_t own = 0;
  while (own + 1 < o.object_axis.size() && !o.object_axis[own]) ++own;
  return AdlPreset{task,
                   contract::moved_axes(m),
                   contract::main_amplitude_rad(m),
                   contract::peak_speed_rad_s(m),
                   o.inertia_kgm2[own],
                   o.damping_Nms_rad[own],
                   o.stiffness_Nm_rad[own]};
}

}  // namespace rehab::prescription
