# The device service of rehab-device (device/service): the RT controller's
# DDS interface, the calibration store, the recorder's state batches and the
# DDS-side watchdog.
# The recorder's batches of state samples and the clinic's low-rate status
# (no DDS entities: unit-tested alone).
rehab_library(state_batcher
  SOURCES state_batcher.cpp status_tracker.cpp
  PUBLIC rehab::control rehab::idl)
rehab_library(device_service
  SOURCES device_service.cpp device_messages.cpp calibration_store.cpp
  PUBLIC rehab::control rehab::sim rehab::dds
  PRIVATE rehab::canopen_backend rehab::canopen_plant rehab::state_batcher rehab::silence_ladder rehab::version rehab::log)
# Liveness of the DDS side for systemd (WatchdogSec=) and a stalled-publisher exit.
rehab_library(device_watchdog
  SOURCES watchdog.cpp
  PUBLIC rehab::core Threads::Threads
  PRIVATE rehab::log)
