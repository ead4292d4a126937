rehab_test(test_device_dds SOURCES test_device_dds.cpp LIBS rehab::dds LABELS dds TIMEOUT 90)
if(TARGET test_device_dds)
  add_dependencies(test_device_dds rehab-device rehab-cmd)
endif()
