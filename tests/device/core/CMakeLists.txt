rehab_test(test_core SOURCES test_spsc_queue.cpp test_main_guard.cpp LIBS rehab::core)
