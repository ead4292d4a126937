# libFuzzer targets for the CANopen frame decoder, SDO parser and EDS parser. Built only
# with -DREHAB_FUZZ=ON -DCMAKE_CXX_COMPILER=clang++; each runs 5 s under
# ctest (label fuzz). The seed corpus is also replayed by test_canopen_corpus
# in every build.
if(NOT REHAB_FUZZ)
  return()
endif()
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(WARNING "REHAB_FUZZ needs clang (-DCMAKE_CXX_COMPILER=clang++): CANopen fuzz targets skipped")
  return()
endif()

# The code under test is compiled once, with coverage instrumentation, and
# linked into both targets (deploy/run-tests --sanitize builds only these).
set(_canopen ${PROJECT_SOURCE_DIR}/device/canopen)
set(_fuzz_flags ${REHAB_WARNING_FLAGS} -O1 -g -fno-omit-frame-pointer)
add_library(canopen_fuzz_stack OBJECT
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
  ${_canopen}/master.cpp)
target_compile_options(canopen_fuzz_stack PRIVATE ${_fuzz_flags} -fsanitize=fuzzer-no-link,address,undefined)
target_include_directories(canopen_fuzz_stack PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(canopen_fuzz_stack PRIVATE rehab::core)

foreach(_t IN ITEMS frame_decoder sdo_parser eds_parser)
  set(_name fuzz_canopen_${_t})
  add_executable(${_name} fuzz_${_t}.cpp $<TARGET_OBJECTS:canopen_fuzz_stack>)
  target_compile_options(${_name} PRIVATE ${_fuzz_flags} -fsanitize=fuzzer,address,undefined)
  target_link_options(${_name} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_include_directories(${_name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(${_name} PRIVATE rehab::core)
  set_target_properties(${_name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/fuzz)
  if(_t STREQUAL "frame_decoder")
    set(_seed ${CMAKE_CURRENT_SOURCE_DIR}/corpus/frame)
  elseif(_t STREQUAL "sdo_parser")
    set(_seed ${CMAKE_CURRENT_SOURCE_DIR}/corpus/sdo)
  else()
    set(_seed ${CMAKE_CURRENT_SOURCE_DIR}/corpus/eds)
  endif()
  # New inputs go to the build tree; the seed corpus in the source tree stays read-only.
  set(_work ${PROJECT_BINARY_DIR}/fuzz/corpus_${_t})
  file(MAKE_DIRECTORY ${_work})
  add_test(NAME ${_name} COMMAND ${_name} -max_total_time=5 -timeout=10 -rss_limit_mb=1024
           -artifact_prefix=${PROJECT_BINARY_DIR}/fuzz/ ${_work} ${_seed})
  set_tests_properties(${_name} PROPERTIES LABELS fuzz TIMEOUT 60)
endforeach()
# One target that builds them all (deploy/run-tests --sanitize).
add_custom_target(canopen_fuzz)
add_dependencies(canopen_fuzz fuzz_canopen_frame_decoder fuzz_canopen_sdo_parser fuzz_canopen_eds_parser)
