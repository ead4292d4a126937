# rehab-recorder's conversion and stream choice (clinic/recorder); the process
# over DDS: tests/services/recorder.
rehab_test(test_recorder_convert SOURCES test_recorder_convert.cpp
  LIBS rehab::recorder_convert nlohmann_json::nlohmann_json SQLite::SQLite3 LABELS unit TIMEOUT 60)
