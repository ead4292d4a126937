# rehab::calibration_service: the DDS side of rehab-calibrate (services/calibrate):
# serve (captures, the rehab::calibration fit, CalibrationResult) and
# mocap-sim (simulated motion capture); docs/calibration.md.
rehab_library(calibration_service
  SOURCES service.cpp
  PUBLIC rehab::core Eigen3::Eigen
  PRIVATE rehab::calibration rehab::dds rehab::log nlohmann_json::nlohmann_json)
