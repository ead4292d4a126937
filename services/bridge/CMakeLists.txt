# rehab-bridge: live device data for Foxglove over its WebSocket protocol
# (README.md). The logic is the library (tests/services/bridge run it
# without a process); main.cpp is the command line.
rehab_library(bridge
  SOURCES protocol.cpp bridge.cpp
  PUBLIC rehab::dds rehab::review_channels
  PRIVATE rehab::websocket rehab::http_boundary nlohmann_json::nlohmann_json)
rehab_executable(rehab-bridge SOURCES main.cpp LIBS rehab::bridge rehab::http_boundary rehab::version CLI11::CLI11)
