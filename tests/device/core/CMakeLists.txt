rehab_test(test_core SOURCES test_spsc_queue.cpp test_main_guard.cpp LIBS rehab::core)
rehab_test(test_file_mode SOURCES test_file_mode.cpp LIBS rehab::core LABELS unit TIMEOUT 30)
