# rehab::bridge: live device data for Foxglove over its WebSocket protocol
# (README.md), the logic of rehab-bridge (services/bridge); tests/clinic/bridge
# run it without a process.
rehab_library(bridge
  SOURCES protocol.cpp bridge.cpp
  PUBLIC rehab::dds rehab::review_channels rehab::version
  PRIVATE rehab::websocket rehab::http_boundary nlohmann_json::nlohmann_json rehab::log)
