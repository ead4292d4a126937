# rehab-recorder's (services/recorder) side of rehab::recording: DDS samples
# converted to records (convert.hpp) and which stream a device's state is
# recorded from (state_sources.hpp, header only).
rehab_library(recorder_convert
  SOURCES convert.cpp
  PUBLIC rehab::recording rehab::idl
  PRIVATE nlohmann_json::nlohmann_json)
