# rehab-clinic: API (unit), DDS integration (dds, run in deploy/netns-exec),
# and the browser test (e2e: headless Chromium + playwright-core from npm).
rehab_test(test_clinic_api SOURCES test_clinic_api.cpp LIBS rehab::clinic_core LABELS unit TIMEOUT 60)
if(TARGET test_clinic_api)
  target_compile_definitions(test_clinic_api PRIVATE REHAB_TEST_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()
# Hostile plan texts through the API (device/core/document_limits.hpp).
rehab_test(test_clinic_limits SOURCES test_clinic_limits.cpp LIBS rehab::clinic_core LABELS unit TIMEOUT 60)
if(TARGET test_clinic_limits)
  target_compile_definitions(test_clinic_limits PRIVATE REHAB_TEST_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                             REHAB_CLINIC_BIN="$<TARGET_FILE:rehab-clinic>")
  add_dependencies(test_clinic_limits rehab-clinic)
endif()
# The router's fuzz corpus replayed in every build (fuzz/: the libFuzzer target).
rehab_test(test_clinic_api_corpus SOURCES test_clinic_api_corpus.cpp LIBS rehab::clinic_core LABELS unit TIMEOUT 120)
if(TARGET test_clinic_api_corpus)
  target_compile_definitions(test_clinic_api_corpus PRIVATE REHAB_TEST_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  target_include_directories(test_clinic_api_corpus PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
endif()
add_subdirectory(fuzz)

if(REHAB_BUILD_TESTS)
  add_library(rehab_clinic_fake_device STATIC fake_device.cpp)
  target_link_libraries(rehab_clinic_fake_device PUBLIC rehab::dds rehab::idl)
  rehab_target_defaults(rehab_clinic_fake_device)
  add_executable(rehab-fake-device fake_device_main.cpp)
  target_link_libraries(rehab-fake-device PRIVATE rehab_clinic_fake_device)
  rehab_target_defaults(rehab-fake-device)
  set_target_properties(rehab-fake-device PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/tests)
endif()

rehab_test(test_clinic_dds SOURCES test_clinic_dds.cpp
  LIBS rehab::clinic_dds rehab_clinic_fake_device LABELS dds TIMEOUT 120)
if(TARGET test_clinic_dds)
  target_compile_definitions(test_clinic_dds PRIVATE REHAB_TEST_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()

# Browser test: a fixture installs playwright-core into <build>/npm (npm at
# test time; without network, e.g. inside deploy/netns-exec, build the
# clinic_e2e_deps target first). Missing node, npm or chromium fails the test.
if(REHAB_BUILD_TESTS)
  set(REHAB_NPM_DIR ${PROJECT_BINARY_DIR}/npm)
  add_custom_target(clinic_e2e_deps
    COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/e2e/npm-setup.sh ${REHAB_NPM_DIR}
    COMMENT "installing playwright-core into ${REHAB_NPM_DIR} (npm)")
  add_test(NAME clinic_e2e_npm_setup COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/e2e/npm-setup.sh ${REHAB_NPM_DIR})
  set_tests_properties(clinic_e2e_npm_setup PROPERTIES FIXTURES_SETUP clinic_npm LABELS e2e TIMEOUT 300)
  add_test(NAME clinic_e2e_browser COMMAND ${REHAB_NETNS_FRESH} node ${CMAKE_CURRENT_SOURCE_DIR}/e2e/console.e2e.mjs)
  set_tests_properties(clinic_e2e_browser PROPERTIES
    FIXTURES_REQUIRED clinic_npm LABELS "e2e;dds" RESOURCE_LOCK heavy TIMEOUT 120
    ENVIRONMENT "REHAB_CLINIC=$<TARGET_FILE:rehab-clinic>;REHAB_FAKE_DEVICE=$<TARGET_FILE:rehab-fake-device>;REHAB_NPM_DIR=${REHAB_NPM_DIR};REHAB_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
endif()

# The HTTP request boundary against hostile input: a real loopback server
# in-process (no DDS).
rehab_test(test_http_boundary SOURCES test_http_boundary.cpp
  LIBS rehab::clinic_http rehab::http_boundary rehab::http_server nlohmann_json::nlohmann_json LABELS unit
  TIMEOUT 120)
rehab_test(test_login_throttle SOURCES test_login_throttle.cpp LIBS rehab::clinic_core LABELS unit TIMEOUT 60)
rehab_test(test_clinic_access SOURCES test_clinic_access.cpp LIBS rehab::clinic_core LABELS unit TIMEOUT 60)
if(TARGET test_clinic_access)
  target_compile_definitions(test_clinic_access PRIVATE REHAB_TEST_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()
