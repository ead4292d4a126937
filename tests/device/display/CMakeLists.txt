# Patient display (device/display): unit tests and a DDS test of the bridge;
# rehab-display with the page in a browser: tests/services/display.
rehab_test(test_display
  SOURCES test_logic.cpp test_model.cpp
  LIBS rehab::display nlohmann_json::nlohmann_json
  LABELS unit TIMEOUT 60)

rehab_test(test_display_bridge
  SOURCES test_bridge.cpp
  LIBS rehab::display nlohmann_json::nlohmann_json PkgConfig::HTTPLIB
  LABELS dds TIMEOUT 90)
