#pragma once
// Internal to the device service: the DDS messages it reads and writes as the
// controller's values (what the idl enums mirror value for value is checked
// at compile time in device_messages.cpp). Subscriber threads; allocation-free.
#include <cstdint>

#include "device/control/plan.hpp"
#include "rehab/msg/prescriptionPubSubTypes.h"

namespace rehab::device {

rehab::msg::Stamp stamp(std::int64_t utc, std::int64_t mono);
control::BlockSpec to_block(const rehab::msg::ExerciseBlock& b);
control::SafetyLimits to_limits(const rehab::msg::SafetyLimits& l);

}  // namespace rehab::device
