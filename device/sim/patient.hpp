#pragma once
// The virtual patient: a hand coupled to the handle by a spring-damper in
// task coordinates, f = sat(K_c (h - q) + B_c (h_dot - q_dot)), where h is
// where the hand wants the handle to be:
//   follow   h = the intended motion (+ tremor), the force saturated at
//            strength(t) * max_effort: weak patients have strength < 1,
//            fatigue lowers it as exp(-t / tau) towards a floor;
//   resist   h = the handle pose when the hand gripped it (holds still);
//   passive  f = -B_passive q_dot (a limp arm);
//   force    f = constant_force (a calibrated push, for tests);
//   absent   f = 0.
// Intended motion: the device's home, an ADL profile (SPINDLE), a ULRR
// exercise path, or the reference the device displays (what a cooperative
// patient imitates), followed `reaction_lag_s` late.
//
// Deterministic under its seed (tremor phases and amplitude modulation).
// Real-time safety: wrench() and set_display_target() are allocation-free
// and bounded; the constructor allocates (the ULRR path).
#include <array>
#include <cstdint>
#include <memory>

#include "device/control/adl_profiles.hpp"
#include "device/kinematics/trajectory.hpp"
#include "device/sim/random.hpp"
#include "device/sim/sim_params.hpp"

namespace rehab::sim {

class VirtualPatient {
 public:
  // home: task coordinates of the device's home / exercise start.
  VirtualPatient(const PatientParams& p, DeviceModel model, const Axes& home);

  // Task force of the hand on the handle at time t for the handle's task
  // state (q, qd). Call once per integration step, with increasing t.
  Axes wrench(double t_s, const Axes& q, const Axes& qd) noexcept;

  // What the display shows now (intent kDisplay). Same thread as wrench().
  void set_display_target(double t_s, const Axes& q) noexcept;
  // The display shows no target (idle, hold): the hand rests where the
  // handle is. Without this the patient chased the cursor itself, and any
  // offset between displayed and true pose (a calibration) became a runaway.
  void clear_display_target() noexcept;

  // Where the hand wants the handle (h) at t, without tremor.
  Axes intended(double t_s) const noexcept;
  double strength(double t_s) const noexcept;
  bool gripping(double t_s) const noexcept { return t_s >= p_.grip_delay_s; }
  const PatientParams& params() const noexcept { return p_; }
  // Replace the parameters (set-up / tests; not concurrently with wrench()).
  void set_params(const PatientParams& p);

 private:
  PatientParams p_;
  DeviceModel model_;
  Axes home_{};
  std::shared_ptr<const kin::Trajectory> path_;  // kUlrrPath
  control::AdlProfile adl_{};
  bool grabbed_ = false;
  Axes grab_q_{};
  bool no_target_ = false;  // kDisplay: nothing displayed now
  bool rest_valid_ = false;
  Axes rest_q_{};           // where the hand rests while nothing is displayed
  std::array<double, 3> tremor_phase_{};
  // Display history, one entry per call, for the reaction lag.
  static constexpr std::size_t kHistory = 4096;
  std::array<Axes, kHistory> display_q_{};
  std::array<double, kHistory> display_t_{};
  std::size_t display_head_ = 0;
  std::size_t display_count_ = 0;
  Axes last_h_{};
  double last_t_ = -1.0;
};

}  // namespace rehab::sim
