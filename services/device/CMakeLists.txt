# rehab-device: the device service (RT controller + DDS interface; device/service).
rehab_executable(rehab-device SOURCES main.cpp LIBS rehab::device_service rehab::device_watchdog rehab::version rehab::cli CLI11::CLI11)
