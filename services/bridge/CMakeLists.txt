# rehab-bridge: live device data for Foxglove (clinic/bridge, clinic/bridge/README.md).
rehab_executable(rehab-bridge SOURCES main.cpp LIBS rehab::bridge rehab::http_boundary rehab::version rehab::cli CLI11::CLI11)
