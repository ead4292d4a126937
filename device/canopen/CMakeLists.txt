# The CANopen stack in layers, each its own target (Lely's shape):
#   rehab::can_channel     CAN channel: the CanChannel interface, SocketCAN,
#                          and the in-process virtual bus (a test double)
#   rehab::canopen         CiA 301: SDO client/server, object dictionary,
#                          PDO mapping, frame decoder, the master (NMT,
#                          SYNC, heartbeat, EMCY); SDO aborts as std::error_code
#   rehab::cia402          CiA 402: the power state machine, drive
#                          configuration and scaling, one axis per drive
#   rehab::canopen_config  the TOML bus configuration and the built-in copies
#   rehab::canopen_sim     simulated CiA 402 drives behind the "virtual" interface
#   rehab::canopen_plant   the same drives moving the simulated robot (device/sim)
#   rehab::canopen_backend the "canopen" hardware backend; it does not link
#                          the simulator (BusSimulation is supplied by the caller)

rehab_library(can_channel
  SOURCES can_channel.cpp virtual_can.cpp socketcan_channel.cpp can_capture.cpp
  PUBLIC rehab::core Threads::Threads)

rehab_library(canopen
  SOURCES
    sdo_abort.cpp
    frame_decoder.cpp
    sdo_protocol.cpp
    sdo_client.cpp
    sdo_script.cpp
    eds.cpp
    object_dictionary.cpp
    sdo_server.cpp
    pdo.cpp
    master.cpp
  PUBLIC rehab::can_channel)

rehab_library(cia402
  SOURCES cia402.cpp cia402_axis.cpp drive_config.cpp
  PUBLIC rehab::canopen)

# The example configurations, compiled in as the backend's defaults.
file(READ ${PROJECT_SOURCE_DIR}/deploy/canopen/ulrr.toml REHAB_CANOPEN_ULRR_TOML)
file(READ ${PROJECT_SOURCE_DIR}/deploy/canopen/spindle.toml REHAB_CANOPEN_SPINDLE_TOML)
file(READ ${PROJECT_SOURCE_DIR}/deploy/canopen/rehab-simdrive.eds REHAB_CANOPEN_SIMDRIVE_EDS)
configure_file(embedded_configs.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/embedded_configs.cpp @ONLY)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS
  ${PROJECT_SOURCE_DIR}/deploy/canopen/ulrr.toml ${PROJECT_SOURCE_DIR}/deploy/canopen/spindle.toml
  ${PROJECT_SOURCE_DIR}/deploy/canopen/rehab-simdrive.eds)

rehab_library(canopen_config
  SOURCES config.cpp ${CMAKE_CURRENT_BINARY_DIR}/embedded_configs.cpp
  PUBLIC rehab::cia402
  PRIVATE rehab::document_limits tomlplusplus::tomlplusplus)

rehab_library(canopen_sim
  SOURCES sim_drive.cpp sim_bus.cpp
  PUBLIC rehab::canopen_config)

# The simulated drives coupled to the simulated robot (SimPlant, VirtualPatient).
if(TARGET rehab::sim)
  rehab_library(canopen_plant
    SOURCES plant_bus.cpp
    PUBLIC rehab::canopen_sim rehab::sim)
endif()

# rehab::task: the robots' home postures and the start-up assembly check.
if(TARGET rehab::hardware AND TARGET rehab::task)
  rehab_library(canopen_backend
    SOURCES canopen_backend.cpp
    PUBLIC rehab::canopen_config rehab::hardware rehab::task)
endif()
