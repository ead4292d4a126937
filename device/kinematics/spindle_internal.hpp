#pragma once
// Internal to the SPINDLE kinematics (spindle.cpp: poses, IK, FK, Jacobian;
// spindle_tracker.cpp: the real-time warm-started FK): the constants and the
// re-orthonormalisation both use. Included by those .cpp files only.
#include <Eigen/Geometry>

#include "device/kinematics/spindle.hpp"

namespace rehab::kin::spindle_detail {

inline constexpr double kTwoPi = 2.0 * 3.14159265358979323846;
inline constexpr double kPi = 3.14159265358979323846;
// z of the handle axis may round a little below zero at the hemisphere's rim.
inline constexpr double kHandleDownTolerance = 1e-9;

// Re-orthonormalise a rotation that has drifted by rounding (Gram-Schmidt on
// columns). Out of line on purpose (spindle.cpp): the tracker calls it once
// every 64 cycles, and inlined into its update() it costs that hot path
// registers and about 6 % of its time.
void orthonormalize(Mat3& R);

}  // namespace rehab::kin::spindle_detail
