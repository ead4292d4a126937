# rehab-calibrate: fit, simulate (pose- or marker-level CSV), serve (the DDS
# calibration service, clinic/calibration) and mocap-sim (simulated motion
# capture); docs/calibration.md.
rehab_executable(rehab-calibrate SOURCES main.cpp
  LIBS rehab::calibration_service rehab::calibration rehab::dds rehab::version rehab::cli CLI11::CLI11 nlohmann_json::nlohmann_json)
