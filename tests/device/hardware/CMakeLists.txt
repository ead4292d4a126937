rehab_test(test_hardware SOURCES test_hardware.cpp LIBS rehab::hardware)
rehab_test(test_config_limits SOURCES test_config_limits.cpp LIBS rehab::config)
