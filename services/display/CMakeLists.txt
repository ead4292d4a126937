# rehab-display: the patient display (device/display: the DDS bridge, the
# page in device/display/web, embedded by rehab::display_assets).
rehab_executable(rehab-display SOURCES main.cpp LIBS rehab::display rehab::display_assets rehab::version rehab::contract rehab::cli CLI11::CLI11)
