# libFuzzer targets for the CANopen frame decoder, SDO parser and EDS parser
# (cmake/RehabFuzz.cmake: -DREHAB_FUZZ=ON with clang; label fuzz; in fuzz_all).
# The seed corpus is also replayed by test_canopen_corpus in every build.
if(NOT REHAB_FUZZ_ENABLED)
  return()
endif()

# The stack under test, compiled once with coverage instrumentation, linked into both.
set(_canopen ${PROJECT_SOURCE_DIR}/device/canopen)
rehab_fuzz_objects(fuzz_objects_canopen
  SOURCES
    ${_canopen}/can_channel.cpp
    ${_canopen}/frame_decoder.cpp
    ${_canopen}/sdo_abort.cpp
    ${_canopen}/sdo_protocol.cpp
    ${_canopen}/sdo_client.cpp
    ${_canopen}/sdo_script.cpp
    ${_canopen}/eds.cpp
    ${_canopen}/sdo_server.cpp
    ${_canopen}/object_dictionary.cpp
    ${_canopen}/pdo.cpp
    ${_canopen}/master.cpp
  LIBS rehab::core)

rehab_fuzz_target(fuzz_canopen_frame_decoder SOURCE fuzz_frame_decoder.cpp
  CORPUS ${CMAKE_CURRENT_SOURCE_DIR}/corpus/frame OBJECTS fuzz_objects_canopen LIBS rehab::core)
rehab_fuzz_target(fuzz_canopen_sdo_parser SOURCE fuzz_sdo_parser.cpp
  CORPUS ${CMAKE_CURRENT_SOURCE_DIR}/corpus/sdo OBJECTS fuzz_objects_canopen LIBS rehab::core)
rehab_fuzz_target(fuzz_canopen_eds_parser SOURCE fuzz_eds_parser.cpp
  CORPUS ${CMAKE_CURRENT_SOURCE_DIR}/corpus/eds OBJECTS fuzz_objects_canopen LIBS rehab::core)
