# rehab-kin: command-line kinematics of SPINDLE and the ULRR.
rehab_executable(rehab-kin
  SOURCES main.cpp cli.cpp spindle_cmd.cpp ulrr_cmd.cpp trajectory_cmd.cpp
  LIBS rehab::kinematics rehab::version CLI11::CLI11 nlohmann_json::nlohmann_json)
