# rehab::config: strict TOML reading for device configuration files.
rehab_library(config
  SOURCES config_reader.cpp
  PUBLIC rehab::core
  PRIVATE rehab::document_limits tomlplusplus::tomlplusplus)

# rehab::hardware: ros2_control-style hardware abstraction (lifecycle,
# read/write, typed joint/wrench values, named faults, backend registry).
rehab_library(hardware
  SOURCES hardware_interface.cpp system.cpp
  PUBLIC rehab::core rehab::config rehab::contract)
