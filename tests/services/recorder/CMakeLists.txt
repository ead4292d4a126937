rehab_test(test_recorder_service SOURCES test_recorder_service.cpp
  LIBS rehab::recording rehab::dds rehab::state_batcher LABELS dds TIMEOUT 120)
if(TARGET test_recorder_service)
  add_dependencies(test_recorder_service rehab-recorder)
endif()
