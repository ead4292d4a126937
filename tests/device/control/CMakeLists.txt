rehab_test(test_control_modes SOURCES test_modes.cpp LIBS rehab::control rehab::sim)
rehab_test(test_control_safety SOURCES test_safety.cpp LIBS rehab::control rehab::sim)
rehab_test(test_control_realtime SOURCES test_realtime.cpp LIBS rehab::control rehab::sim rehab::test_alloc_counter)
