# rehab-console against a real rehab-clinic (DDS off): commands and exit codes.
if(REHAB_BUILD_TESTS)
  add_test(NAME test_console
    COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/test_console.sh $<TARGET_FILE:rehab-clinic> $<TARGET_FILE:rehab-console>
            ${PROJECT_SOURCE_DIR})
  set_tests_properties(test_console PROPERTIES LABELS unit TIMEOUT 600)
endif()
# The sanitizer stage builds only rehab_unit_tests: this test needs both binaries.
if(REHAB_BUILD_TESTS AND TARGET rehab_unit_tests)
  add_dependencies(rehab_unit_tests rehab-clinic rehab-console)
endif()
