# libFuzzer target of Fast DDS's RTPS receive path (cmake/RehabFuzz.cmake):
# datagrams into a participant of the patched library through the inject
# transport. Its seeds (corpus/) are written by fastdds_capture_rtps_seeds.
if(NOT REHAB_FUZZ_ENABLED)
  return()
endif()
set(_support ${CMAKE_CURRENT_SOURCE_DIR}/../support)
rehab_fuzz_objects(fuzz_objects_fastdds_rig
  SOURCES ${_support}/inject_transport.cpp ${_support}/rtps_rig.cpp
  LIBS fastrtps)
rehab_fuzz_target(fuzz_fastdds_rtps_receiver SOURCE fuzz_rtps_receiver.cpp CORPUS ${CMAKE_CURRENT_SOURCE_DIR}/corpus
  OBJECTS fuzz_objects_fastdds_rig LIBS fastrtps)
