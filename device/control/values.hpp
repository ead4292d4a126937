#pragma once
// Typed, fixed-size values of the control loop, in the manner of libfranka's
// JointPositions / Torques / CartesianPose: a joint-space vector and a
// task-space vector are different types, and so are a position, a velocity
// and an effort, so that none is passed where another is expected.
//
// Units per axis (SI; see device/hardware/types.hpp and task_space.hpp):
//
//   space  quantity      SPINDLE            ULRR
//   joint  position      rad rad rad        rad rad m     (joint 2 = the lift)
//   joint  velocity      rad/s              rad/s rad/s m/s
//   joint  effort        Nm Nm Nm           Nm Nm N
//   task   position      rad (a_x a_y phi)  m (x y z)
//   task   velocity      rad/s              m/s
//   task   force         Nm                 N             (tau = J_task^T f)
//
// unit() names them. The rest of the platform still exchanges
// hardware::Axes (std::array<double, 3>, suffix _si); axes() and the explicit
// constructor convert at those boundaries.
//
// Real-time safety: trivially copyable value types, every operation
// constexpr, allocation-free and noexcept.
#include <array>
#include <cstddef>
#include <cstdint>
#include <string_view>

#include <Eigen/Core>

#include "device/hardware/types.hpp"

namespace rehab::control {

enum class Space : std::uint8_t { kJoint, kTask };
enum class Quantity : std::uint8_t { kPosition, kVelocity, kEffort };

template <Space S, Quantity Q>
class Vector3 {
 public:
  static constexpr Space kSpace = S;
  static constexpr Quantity kQuantity = Q;

  constexpr Vector3() noexcept = default;
  constexpr Vector3(double a, double b, double c) noexcept : v_{a, b, c} {}
  // From the untyped per-axis array of the hardware / DDS boundary.
  constexpr explicit Vector3(const hardware::Axes& a) noexcept : v_(a) {}
  static constexpr Vector3 zero() noexcept { return Vector3{}; }
  static Vector3 from(const Eigen::Vector3d& e) noexcept { return Vector3(e[0], e[1], e[2]); }

  constexpr double& operator[](std::size_t i) noexcept { return v_[i]; }
  constexpr double operator[](std::size_t i) const noexcept { return v_[i]; }
  // To the untyped boundary (same storage: no copy).
  constexpr const hardware::Axes& axes() const noexcept { return v_; }
  Eigen::Vector3d vec() const noexcept { return Eigen::Vector3d(v_[0], v_[1], v_[2]); }
  constexpr bool is_zero() const noexcept { return v_[0] == 0.0 && v_[1] == 0.0 && v_[2] == 0.0; }

  constexpr Vector3& operator+=(const Vector3& o) noexcept {
    for (std::size_t i = 0; i < 3; ++i) v_[i] += o.v_[i];
    return *this;
  }
  constexpr Vector3& operator-=(const Vector3& o) noexcept {
    for (std::size_t i = 0; i < 3; ++i) v_[i] -= o.v_[i];
    return *this;
  }
  constexpr Vector3& operator*=(double k) noexcept {
    for (double& x : v_) x *= k;
    return *this;
  }
  friend constexpr Vector3 operator+(Vector3 a, const Vector3& b) noexcept { return a += b; }
  friend constexpr Vector3 operator-(Vector3 a, const Vector3& b) noexcept { return a -= b; }
  friend constexpr Vector3 operator*(Vector3 a, double k) noexcept { return a *= k; }
  friend constexpr Vector3 operator*(double k, Vector3 a) noexcept { return a *= k; }
  friend constexpr bool operator==(const Vector3&, const Vector3&) noexcept = default;

 private:
  hardware::Axes v_{};
};

// Joint space (motor / joint axes).
using JointPositions = Vector3<Space::kJoint, Quantity::kPosition>;
using JointVelocities = Vector3<Space::kJoint, Quantity::kVelocity>;
using JointEfforts = Vector3<Space::kJoint, Quantity::kEffort>;
// Task space (the task chart of task_space.hpp).
using TaskPose = Vector3<Space::kTask, Quantity::kPosition>;
using TaskVelocity = Vector3<Space::kTask, Quantity::kVelocity>;
using TaskForce = Vector3<Space::kTask, Quantity::kEffort>;

// Per-axis flags (servoed axes, braked axes).
using AxisMask = std::array<bool, hardware::kAxes>;

// The SI unit of one axis of a value ("rad", "m/s", "Nm", ...).
constexpr std::string_view unit(hardware::DeviceModel m, Space s, Quantity q, std::size_t axis) noexcept {
  // Linear: every ULRR task axis and the ULRR's joint 2 (the lift).
  const bool ulrr = m == hardware::DeviceModel::kUlrr;
  const bool linear = ulrr && (s == Space::kTask || axis == 2);
  switch (q) {
    case Quantity::kPosition: return linear ? "m" : "rad";
    case Quantity::kVelocity: return linear ? "m/s" : "rad/s";
    case Quantity::kEffort: return linear ? "N" : "Nm";
  }
  return "";
}

template <class V>
constexpr std::string_view unit_of(hardware::DeviceModel m, std::size_t axis) noexcept {
  return unit(m, V::kSpace, V::kQuantity, axis);
}

}  // namespace rehab::control
