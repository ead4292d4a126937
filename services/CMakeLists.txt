# One folder per executable, each holding its main.cpp (README.md); the
# libraries are under device/ and clinic/.
add_subdirectory(kin)
add_subdirectory(device)
add_subdirectory(clinic)
add_subdirectory(console)
add_subdirectory(review)
add_subdirectory(recorder)
add_subdirectory(calibrate)
add_subdirectory(display)
add_subdirectory(bridge)
add_subdirectory(cmd)
