# rehab::kin_cli: the commands of rehab-kin (services/kin): SPINDLE, ULRR and
# trajectory subcommands and the --batch driver (cli.hpp).
rehab_library(kin_cli
  SOURCES cli.cpp spindle_cmd.cpp ulrr_cmd.cpp trajectory_cmd.cpp
  PUBLIC rehab::core
  PRIVATE rehab::kinematics CLI11::CLI11 nlohmann_json::nlohmann_json)
