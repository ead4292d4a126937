# Tests of the CANopen layers (all label unit, fast: simulated clock on a virtual bus).
rehab_test(test_canopen_channel SOURCES test_canopen_channel.cpp LIBS rehab::can_channel TIMEOUT 30)
rehab_test(test_canopen_protocol SOURCES test_canopen_protocol.cpp LIBS rehab::cia402 TIMEOUT 30)
rehab_test(test_canopen_sdo SOURCES test_canopen_sdo.cpp LIBS rehab::canopen_sim TIMEOUT 30)
rehab_test(test_canopen_stack SOURCES test_canopen_stack.cpp LIBS rehab::canopen_sim TIMEOUT 60)
rehab_test(test_canopen_config SOURCES test_canopen_config.cpp LIBS rehab::canopen_config TIMEOUT 30)
if(TARGET test_canopen_config)
  target_compile_definitions(test_canopen_config PRIVATE REHAB_TEST_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()
rehab_test(test_canopen_eds SOURCES test_canopen_eds.cpp LIBS rehab::canopen_sim TIMEOUT 30)
if(TARGET test_canopen_eds)
  target_compile_definitions(test_canopen_eds PRIVATE REHAB_TEST_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()
rehab_test(test_canopen_corpus SOURCES test_canopen_corpus.cpp LIBS rehab::canopen TIMEOUT 60)
if(TARGET test_canopen_corpus)
  target_compile_definitions(test_canopen_corpus PRIVATE REHAB_TEST_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  target_include_directories(test_canopen_corpus PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
endif()
add_subdirectory(fuzz)
# Benchmark program (not a ctest): build/bench/bench_canopen.
if(TARGET rehab::canopen_backend AND TARGET rehab::canopen_plant)
  rehab_benchmark(bench_canopen SOURCES ${PROJECT_SOURCE_DIR}/tests/bench/bench_canopen.cpp
                  LIBS rehab::canopen_backend rehab::canopen_plant rehab::sim)
endif()
if(TARGET rehab::canopen_backend)
  rehab_test(test_canopen_backend SOURCES test_canopen_backend.cpp LIBS rehab::canopen_backend rehab::canopen_sim TIMEOUT 60)
  if(TARGET test_canopen_backend)
    target_compile_definitions(test_canopen_backend PRIVATE REHAB_TEST_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  endif()
endif()
# The device controller on the canopen backend (virtual bus; real time and simulated clock, ~25 s, ~70 s
# under ASan + UBSan): exercises, drive faults, the demo plan.
if(TARGET rehab::canopen_backend AND TARGET rehab::canopen_plant AND TARGET rehab::control)
  rehab_test(test_canopen_device SOURCES test_canopen_device.cpp test_canopen_device_faults.cpp
             test_canopen_device_tracking.cpp test_canopen_device_capture.cpp
             LIBS rehab::canopen_backend rehab::canopen_plant rehab::control rehab::test_alloc_counter TIMEOUT 180)
endif()
# rehab-device --hardware canopen --can-if virtual as a process, over DDS (in deploy/netns-exec).
if(TARGET rehab::dds AND TARGET rehab-device)
  rehab_test(test_canopen_dds SOURCES test_canopen_dds.cpp LIBS rehab::dds LABELS dds TIMEOUT 120)
  if(TARGET test_canopen_dds)
    add_dependencies(test_canopen_dds rehab-device)
  endif()
endif()
