# Tests that run an executable as a whole (tests/services/<tool>); the
# libraries' tests are under tests/device and tests/clinic.
add_subdirectory(kin)
add_subdirectory(display)
add_subdirectory(clinic)
add_subdirectory(console)
add_subdirectory(recorder)
add_subdirectory(device)
add_subdirectory(calibrate)
add_subdirectory(cli)
