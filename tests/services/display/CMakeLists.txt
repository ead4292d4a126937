# rehab-display (services/display) as a whole: a scripted fake device and
# the headless-Chromium end-to-end test. The library's tests: tests/device/display.

# Stand-in for rehab-device, driven by the e2e test through stdin.
add_executable(display_fake_device fake_device.cpp)
target_link_libraries(display_fake_device PRIVATE rehab::dds rehab::kinematics)
rehab_target_defaults(display_fake_device)
set_target_properties(display_fake_device PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/tests)

# Browser test: node's test runner drives Chromium (playwright-core from the
# build tree's npm packages) against rehab-display and the fake device.
# Screenshots and latency figures go to build/artifacts/display/; the
# screens in English, German and Arabic (with their axe-core results) to
# build/tests/screenshots/display/.
if(REHAB_BUILD_TESTS)
  set(e2e_env
    "REHAB_DISPLAY_BIN=$<TARGET_FILE:rehab-display>"
    "REHAB_FAKE_DEVICE_BIN=$<TARGET_FILE:display_fake_device>"
    "REHAB_DISPLAY_NODE_MODULES=${REHAB_DISPLAY_NPM_DIR}/node_modules"
    "REHAB_DISPLAY_ARTIFACTS=${PROJECT_BINARY_DIR}/artifacts/display"
    "REHAB_DISPLAY_SCREENSHOTS=${PROJECT_BINARY_DIR}/tests/screenshots/display"
    "REHAB_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
  if(REHAB_NODE)
    add_test(NAME test_display_e2e
      COMMAND ${REHAB_NETNS_FRESH} ${REHAB_NODE} --test --test-reporter=spec ${CMAKE_CURRENT_SOURCE_DIR}/e2e.test.mjs)
  else()
    add_test(NAME test_display_e2e
      COMMAND sh -c "echo 'test_display_e2e: node was not found when CMake ran: the browser test cannot run' >&2; exit 1")
  endif()
  set_tests_properties(test_display_e2e PROPERTIES
    LABELS "e2e;dds" RESOURCE_LOCK heavy TIMEOUT 300 ENVIRONMENT "${e2e_env}")
endif()
