# rehab::canopen: CAN channel layer (SocketCAN, virtual bus), CiA 301 master,
# CiA 402 drive axes, a simulated CiA 402 drive, TOML bus configuration.
find_package(tomlplusplus REQUIRED)

rehab_library(canopen
  SOURCES
    can_channel.cpp
    virtual_can.cpp
    socketcan_channel.cpp
    sdo_abort.cpp
    frame_decoder.cpp
    sdo_protocol.cpp
    sdo_client.cpp
    object_dictionary.cpp
    sdo_server.cpp
    pdo.cpp
    master.cpp
    drive_config.cpp
    cia402.cpp
    cia402_axis.cpp
    sim_drive.cpp
    config.cpp
  PUBLIC rehab::core
  PRIVATE rehab::document_limits tomlplusplus::tomlplusplus)

# The example configurations, compiled in as the backend's defaults.
file(READ ${PROJECT_SOURCE_DIR}/deploy/canopen/ulrr.toml REHAB_CANOPEN_ULRR_TOML)
file(READ ${PROJECT_SOURCE_DIR}/deploy/canopen/spindle.toml REHAB_CANOPEN_SPINDLE_TOML)
configure_file(embedded_configs.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/embedded_configs.cpp @ONLY)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS
  ${PROJECT_SOURCE_DIR}/deploy/canopen/ulrr.toml ${PROJECT_SOURCE_DIR}/deploy/canopen/spindle.toml)

# rehab::canopen_backend: the "canopen" backend of device/hardware
# (rehab::task: the robots' home postures and the start-up assembly check).
if(TARGET rehab::hardware AND TARGET rehab::task)
  rehab_library(canopen_backend
    SOURCES canopen_backend.cpp ${CMAKE_CURRENT_BINARY_DIR}/embedded_configs.cpp
    PUBLIC rehab::canopen rehab::hardware rehab::task)
endif()
