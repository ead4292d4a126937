#pragma once
// rehab-calibrate serve and mocap-sim: the DDS side of the calibration
// service (docs/calibration.md, "DDS service").
//
// serve: on a CalibrationRequest for a device it captures that device's
// DeviceState (joint readings, made raw again by subtracting the offsets
// DeviceInfo reports applied) and the MocapSample stream of that device for
// the requested duration, optionally driving the device through an
// excitation (SET_MODE passive blocks that move every axis, then HOLD so the
// device is quiet and can accept), aligns, fits and publishes a
// CalibrationResult with the next version. It never applies anything: the
// device does on COMMAND_ACCEPT_CALIBRATION.
//
// mocap-sim: a stand-in for a motion-capture system. For every DeviceState
// of one device it computes the handle pose the true joint angles
// theta_true = theta_encoder + delta_true give (delta_true: the injected
// home-posture offsets), expresses it in a rotated motion-capture frame,
// adds rotation noise, and publishes a MocapSample with the markers
// (markers.hpp layout, with dropouts) and, unless markers_only, the pose.
//
// Threads: one each. Every DDS entity is created before the loop and deleted
// after it; readers are polled (no listener callbacks).
#include <atomic>
#include <cstdint>
#include <string>

#include <Eigen/Core>

namespace rehab::calibsvc {

struct ServeOptions {
  int dds_domain = -1;  // -1: $REHAB_DDS_DOMAIN, else 0
  std::string dds_profile = "rehab_local";
  std::string device_id;           // empty: serve every device
  double default_duration_s = 20;  // when a request gives none
  double max_duration_s = 600;
  int max_requests = 0;            // > 0: exit after that many results (tests)
  // Non-empty: each capture is also written as a pose-level CSV
  // <dump_dir>/<device>-<request>.csv (raw encoders), so that a live fit can be
  // repeated offline with `rehab-calibrate fit`.
  std::string dump_dir;
  bool quiet = false;
};

struct MocapSimOptions {
  int dds_domain = -1;  // -1: $REHAB_DDS_DOMAIN, else 0
  std::string dds_profile = "rehab_local";
  std::string device_id;
  std::string source_id = "mocap-sim";
  // True offsets as the user gives them: A, B in deg; C in deg on SPINDLE
  // (motor 3) or mm on the ULRR (lift). Which unit C has is known only once
  // DeviceInfo names the model, so the conversion to SI happens there, in
  // one place (true_offsets_si): converting only A and B turned a SPINDLE
  // C of 2.5 "deg" into 2.5 rad = 143.2 deg.
  Eigen::Vector3d offsets_user = Eigen::Vector3d::Zero();
  double noise_deg = 0.0;  // SPINDLE: rotation noise per axis
  double noise_mm = 0.0;   // ULRR: position noise per coordinate
  Eigen::Vector3d frame_rotvec_rad = Eigen::Vector3d::Zero();  // device frame <- mocap frame (SPINDLE)
  double dropout = 0.0;            // probability a needed marker is occluded
  bool markers_only = false;       // publish markers only (pose_valid = false)
  int every = 1;                   // publish every n-th device state
  std::uint64_t seed = 1;
  double duration_s = 0.0;         // 0: until stopped
  bool quiet = false;
};

// Both return the process exit status (0 ok, 1 set-up error). They return
// when `stop` becomes true (SIGINT / SIGTERM).
int serve(const ServeOptions& opt, const std::atomic<bool>& stop);
// The true offsets of MocapSimOptions::offsets_user in SI for a model:
// (rad, rad, rad) for SPINDLE, (rad, rad, m) for the ULRR.
Eigen::Vector3d true_offsets_si(const Eigen::Vector3d& offsets_user, bool ulrr);
int mocap_sim(const MocapSimOptions& opt, const std::atomic<bool>& stop);

}  // namespace rehab::calibsvc
