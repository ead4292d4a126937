# The clinic service's parts without HTTP or DDS.
rehab_test(test_login_throttle SOURCES test_login_throttle.cpp LIBS rehab::clinic_service LABELS unit TIMEOUT 60)
rehab_test(test_clinic_deliveries SOURCES test_clinic_deliveries.cpp LIBS rehab::clinic_service LABELS unit TIMEOUT 60)
if(TARGET test_clinic_deliveries)
  target_compile_definitions(test_clinic_deliveries PRIVATE REHAB_TEST_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()
