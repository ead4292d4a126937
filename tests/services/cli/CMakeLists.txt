# Every shipped tool takes the shared option names and exit codes
# (device/cli/options.hpp). Label cli, like test_version: it needs every
# tool built. Options are only parsed: no DDS participant is created.
if(REHAB_BUILD_TESTS)
  set(_pairs "")
  foreach(_t rehab-device rehab-display rehab-bridge rehab-clinic rehab-recorder rehab-calibrate rehab-cmd
             rehab-console rehab-review rehab-kin)
    if(TARGET ${_t})
      list(APPEND _pairs "${_t}=$<TARGET_FILE:${_t}>")
    endif()
  endforeach()
  # rehab-pki is a script: its source (the installed copy differs in the version line only).
  list(APPEND _pairs "rehab-pki=${PROJECT_SOURCE_DIR}/deploy/security/rehab-pki")
  add_test(NAME test_shared_options COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/test_shared_options.sh ${_pairs})
  set_tests_properties(test_shared_options PROPERTIES LABELS cli TIMEOUT 60)
endif()
