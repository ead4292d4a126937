# rehab-clinic as a whole: the browser test (e2e: headless Chromium +
# playwright-core from npm) against the binary, rehab-fake-device
# (tests/clinic/dds), rehab-console, rehab-display (the patient page at home), and a session of the simulated rehab-device stored by
# rehab-recorder, and a calibration of that device (rehab-calibrate serve and
# mocap-sim); screenshots under <build>/tests/screenshots/clinic. The libraries' tests: tests/clinic/{service,api,web,dds}.
# A fixture installs playwright-core and axe-core (pinned) into <build>/npm/clinic (npm at
# test time; without network, e.g. inside deploy/netns-exec, build the
# clinic_e2e_deps target first). Missing node, npm or chromium fails the test.
if(REHAB_BUILD_TESTS)
  set(REHAB_NPM_DIR ${PROJECT_BINARY_DIR}/npm/clinic)
  add_custom_target(clinic_e2e_deps
    COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/e2e/npm-setup.sh ${REHAB_NPM_DIR}
    COMMENT "installing playwright-core and axe-core into ${REHAB_NPM_DIR} (npm)")
  add_test(NAME clinic_e2e_npm_setup COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/e2e/npm-setup.sh ${REHAB_NPM_DIR})
  set_tests_properties(clinic_e2e_npm_setup PROPERTIES FIXTURES_SETUP clinic_npm LABELS e2e TIMEOUT 300)
  # 480 s: about 2 min on an idle machine, over 4 min at a load of 12 on 2 cores.
  add_test(NAME clinic_e2e_browser COMMAND ${REHAB_NETNS_FRESH} node ${CMAKE_CURRENT_SOURCE_DIR}/e2e/console.e2e.mjs)
  set_tests_properties(clinic_e2e_browser PROPERTIES
    FIXTURES_REQUIRED clinic_npm LABELS "e2e;dds" RESOURCE_LOCK heavy TIMEOUT 480
    ENVIRONMENT "REHAB_CLINIC=$<TARGET_FILE:rehab-clinic>;REHAB_FAKE_DEVICE=$<TARGET_FILE:rehab-fake-device>;REHAB_DEVICE=$<TARGET_FILE:rehab-device>;REHAB_RECORDER=$<TARGET_FILE:rehab-recorder>;REHAB_CMD=$<TARGET_FILE:rehab-cmd>;REHAB_CALIBRATE=$<TARGET_FILE:rehab-calibrate>;REHAB_CONSOLE=$<TARGET_FILE:rehab-console>;REHAB_DISPLAY=$<TARGET_FILE:rehab-display>;REHAB_NPM_DIR=${REHAB_NPM_DIR};REHAB_SOURCE_DIR=${PROJECT_SOURCE_DIR};REHAB_E2E_OUTPUT_DIR=${PROJECT_BINARY_DIR}/tests/screenshots/clinic")
endif()

# rehab-clinic over HTTPS with a certificate from deploy/security/rehab-pki,
# rehab-console against it, and the start-up refusals. Not a DDS test (DDS
# off), but it listens on 0.0.0.0: it runs in a network namespace of its own.
rehab_test(test_clinic_https SOURCES test_clinic_https.cpp LIBS PkgConfig::HTTPLIB LABELS dds TIMEOUT 120)
if(TARGET test_clinic_https)
  add_dependencies(test_clinic_https rehab-clinic rehab-console)
endif()
