# The device service's libraries (device/service); rehab-device over DDS: tests/services/device.
rehab_test(test_device_calibration SOURCES test_calibration.cpp LIBS rehab::device_service)
rehab_test(test_state_batcher SOURCES test_state_batcher.cpp LIBS rehab::state_batcher rehab::test_alloc_counter)
rehab_test(test_device_watchdog SOURCES test_watchdog.cpp LIBS rehab::device_watchdog TIMEOUT 60)
rehab_test(test_status_tracker SOURCES test_status_tracker.cpp LIBS rehab::state_batcher rehab::test_alloc_counter)
