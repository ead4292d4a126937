# rehab::calibration: home-posture encoder offsets from motion capture
# (recordings, alignment, marker processing, Ceres fit, synthetic data).
rehab_library(calibration
  SOURCES csv.cpp recording.cpp markers.cpp align.cpp spindle_fit.cpp ulrr_fit.cpp calibrate.cpp report.cpp simulate.cpp
  PUBLIC rehab::core rehab::document_limits rehab::kinematics Eigen3::Eigen
  PRIVATE Ceres::ceres)
