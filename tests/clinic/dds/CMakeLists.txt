# The clinic's DDS link against a fake device (dds: run in deploy/netns-exec).
# rehab-fake-device also drives the browser test (tests/services/clinic/e2e).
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
  LIBS rehab::clinic_dds rehab::clinic_api rehab_clinic_fake_device LABELS dds TIMEOUT 120)
if(TARGET test_clinic_dds)
  target_compile_definitions(test_clinic_dds PRIVATE REHAB_TEST_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  add_dependencies(test_clinic_dds rehab-device)  # a real device's status reaches the fleet view
endif()
