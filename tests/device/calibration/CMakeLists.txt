rehab_test(test_calibration SOURCES test_calibration.cpp LIBS rehab::calibration)
rehab_test(test_calibration_markers SOURCES test_markers.cpp LIBS rehab::calibration)
rehab_test(test_calibration_csv SOURCES test_csv_limits.cpp LIBS rehab::calibration)
