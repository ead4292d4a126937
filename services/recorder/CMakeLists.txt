# rehab-recorder: DDS subscriber that feeds rehab::recording::Recorder.
rehab_library(recorder_convert
  SOURCES convert.cpp
  PUBLIC rehab::recording rehab::idl
  PRIVATE nlohmann_json::nlohmann_json)
rehab_executable(rehab-recorder SOURCES main.cpp LIBS rehab::recorder_convert rehab::recording_pg rehab::dds rehab::version CLI11::CLI11)
