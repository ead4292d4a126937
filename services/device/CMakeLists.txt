# rehab-device: the device service (RT controller + DDS interface).
# The recorder's batches of state samples (no DDS entities: unit-tested alone).
rehab_library(state_batcher
  SOURCES state_batcher.cpp
  PUBLIC rehab::control rehab::idl)
rehab_library(device_service
  SOURCES device_service.cpp device_messages.cpp calibration_store.cpp
  PUBLIC rehab::control rehab::sim rehab::dds
  PRIVATE rehab::canopen_backend rehab::canopen_plant rehab::state_batcher)
# Liveness of the DDS side for systemd (WatchdogSec=) and a stalled-publisher exit.
rehab_library(device_watchdog
  SOURCES watchdog.cpp
  PUBLIC rehab::core Threads::Threads)
rehab_executable(rehab-device SOURCES main.cpp LIBS rehab::device_service rehab::device_watchdog rehab::version CLI11::CLI11)
