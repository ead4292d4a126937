rehab_test(test_review SOURCES test_review.cpp LIBS rehab::review rehab::idl PkgConfig::ZSTD LABELS unit TIMEOUT 180)
if(TARGET test_review)
  target_compile_definitions(test_review PRIVATE REHAB_TEST_PROJECT_VERSION="${PROJECT_VERSION}")
endif()
rehab_test(test_review_dates SOURCES test_review_dates.cpp LIBS rehab::review LABELS unit TIMEOUT 30)
rehab_test(test_review_cli SOURCES test_review_cli.cpp LIBS rehab::review LABELS unit TIMEOUT 180)
if(TARGET test_review_cli)
  add_dependencies(test_review_cli rehab-review)
endif()

# End-to-end tests with external readers: @mcap/core and Foxglove's OMG IDL
# decoders (npm) and headless Chromium (Debian package chromium, driven by
# playwright-core from npm).
# The npm packages are installed into <build>/npm at build time (outside the
# tests' network namespace); the test retries and fails clearly without them.
rehab_test(test_review_e2e SOURCES test_review_e2e.cpp LIBS rehab::review LABELS e2e TIMEOUT 300)
if(TARGET test_review_e2e AND NOT REHAB_SANITIZE)
  add_custom_target(rehab_review_npm ALL
    COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/npm-setup.sh ${PROJECT_BINARY_DIR}/npm --soft
    COMMENT "npm packages for the review e2e tests (@mcap/core, fzstd, @foxglove/omgidl-*, @foxglove/schemas, playwright-core)"
    VERBATIM)
  add_dependencies(test_review_e2e rehab_review_npm)
endif()
# The export against what the device publishes (no DDS entities: the
# device's and the recorder's conversions, the store, the export).
rehab_test(test_review_bus SOURCES test_review_bus.cpp
  LIBS rehab::review rehab::idl rehab::state_batcher rehab::recorder_convert rehab::sim PkgConfig::ZSTD
  LABELS unit TIMEOUT 120)
