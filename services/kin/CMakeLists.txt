# rehab-kin: command-line kinematics of SPINDLE and the ULRR (device/kin_cli).
rehab_executable(rehab-kin SOURCES main.cpp LIBS rehab::kin_cli rehab::version rehab::cli CLI11::CLI11
  nlohmann_json::nlohmann_json)
