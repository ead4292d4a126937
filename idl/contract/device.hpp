#pragma once
// The device models and their three axes: the words every layer uses for
// "which robot" and "one value per axis" (idl/common.idl describes the same
// axes; idl/contract_check.cpp holds the values to msg::DeviceModel).
//
// Axes of the two robots:
//   SPINDLE: joints are the three motors (rad); task axes are rotations about
//            base X, base Y and the handle axis Z' (rad).
//   ULRR:    joints are drive unit 1, drive unit 2 (rad) and the lift (m);
//            task axes are the handle position x, y, z (m).
// A per-axis array therefore mixes rad and m; its users name it _si.
// Plain values: trivially copyable, allocation-free, thread-safe to copy.
#include <array>
#include <cstddef>
#include <cstdint>

namespace rehab::contract {

inline constexpr std::size_t kAxes = 3;
using Axes = std::array<double, kAxes>;

// = msg::DeviceModel value for value.
enum class DeviceModel : std::int32_t { kUnknown = 0, kSpindle = 1, kUlrr = 2 };

}  // namespace rehab::contract
