# The clinic's JSON API (ApiRouter over ClinicCore on a SQLite store).
rehab_test(test_clinic_api SOURCES test_clinic_api.cpp LIBS rehab::clinic_api LABELS unit TIMEOUT 60)
if(TARGET test_clinic_api)
  target_compile_definitions(test_clinic_api PRIVATE REHAB_TEST_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()
# Hostile plan texts through the API (device/core/document_limits.hpp).
rehab_test(test_clinic_limits SOURCES test_clinic_limits.cpp LIBS rehab::clinic_api LABELS unit TIMEOUT 60)
if(TARGET test_clinic_limits)
  target_compile_definitions(test_clinic_limits PRIVATE REHAB_TEST_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                             REHAB_CLINIC_BIN="$<TARGET_FILE:rehab-clinic>")
  add_dependencies(test_clinic_limits rehab-clinic)
endif()
# The router's fuzz corpus replayed in every build (fuzz/: the libFuzzer target).
rehab_test(test_clinic_api_corpus SOURCES test_clinic_api_corpus.cpp LIBS rehab::clinic_api LABELS unit TIMEOUT 120)
if(TARGET test_clinic_api_corpus)
  target_compile_definitions(test_clinic_api_corpus PRIVATE REHAB_TEST_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  target_include_directories(test_clinic_api_corpus PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
endif()
add_subdirectory(fuzz)
rehab_test(test_clinic_access SOURCES test_clinic_access.cpp LIBS rehab::clinic_api LABELS unit TIMEOUT 60)
if(TARGET test_clinic_access)
  target_compile_definitions(test_clinic_access PRIVATE REHAB_TEST_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()
# The route table's own invariants (reachable routes, one handler per method and pattern).
rehab_test(test_clinic_routes SOURCES test_clinic_routes.cpp LIBS rehab::clinic_api LABELS unit TIMEOUT 30)
# Recorded sessions through the API, over the review tests' site database;
# compared with the rehab-review executable's output.
rehab_test(test_clinic_sessions SOURCES test_clinic_sessions.cpp LIBS rehab::clinic_api rehab::stores rehab::review
  LABELS unit TIMEOUT 120)
if(TARGET test_clinic_sessions)
  add_dependencies(test_clinic_sessions rehab-review)
endif()
# Time zones: the clinic's and the patients' local days, offsets shown, bad names refused.
rehab_test(test_clinic_time_zones SOURCES test_clinic_time_zones.cpp LIBS rehab::clinic_api LABELS unit TIMEOUT 60)
if(TARGET test_clinic_time_zones)
  target_compile_definitions(test_clinic_time_zones PRIVATE REHAB_TEST_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()
# rehab-clinic refuses an unknown --time-zone with exit code 2 and a message naming the option.
if(REHAB_BUILD_TESTS AND TARGET rehab-clinic)
  add_test(NAME clinic_bad_time_zone
    COMMAND sh -c "\"$0\" --db \"$1\" --dds off --port 0 --time-zone Mars/Olympus 2>&1; echo rc=$?"
            $<TARGET_FILE:rehab-clinic> ${CMAKE_CURRENT_BINARY_DIR}/bad-time-zone.db)
  set_tests_properties(clinic_bad_time_zone PROPERTIES LABELS unit TIMEOUT 30
    PASS_REGULAR_EXPRESSION "--time-zone \\(clinic.time_zone\\): 'Mars/Olympus' is not an IANA time zone name[^\n]*\nrc=64")
endif()
# A device's calibration through the API, the DDS link played by the test.
rehab_test(test_clinic_calibration SOURCES test_clinic_calibration.cpp LIBS rehab::clinic_api LABELS unit TIMEOUT 60)
