#pragma once
// The DDS messages of rehab-review's MCAP export, built from the recorded
// fields and serialised by the fastddsgen types (export.cpp).
// Pure functions; thread-safe.
#include "clinic/recording/records.hpp"
#include "device.h"  // rehab::msg::DeviceState, generated from idl/device.idl

namespace rehab::review {

// The DeviceState a device published for this recorded sample. SPINDLE:
// pose (x, y, phi) and orientation from the stored task coordinates
// (a_x, a_y, phi) by the kinematics' conventions (R = Q2 Q1), angular
// velocity = the task velocity; ULRR (and devices of unknown model): handle
// position and velocity = the task position and velocity. Not recorded,
// hence zero: tracking_md_si, tracking_rmsd_si, fk_residual, loop_period_error_ns.
void to_device_state(const recording::StateSample& x, recording::DeviceModel model, msg::DeviceState& out);

}  // namespace rehab::review
