# The shared command-line style and the log (device/cli, device/core/log.hpp).
rehab_test(test_cli_style SOURCES test_cli_style.cpp LIBS rehab::cli LABELS unit TIMEOUT 30)
