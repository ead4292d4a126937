# rehab::kinematics: SPINDLE and ULRR kinematics, workspace metrics, trajectories.
rehab_library(kinematics
  SOURCES spindle.cpp workspace.cpp ulrr.cpp trajectory.cpp
  PUBLIC rehab::core Eigen3::Eigen)
# The warm-started FK runs every control cycle: -O3 unrolls its 3-vector loops.
# (Not in the sanitizer build, where -O3 tripled this file's compile time.)
if(NOT REHAB_SANITIZE)
  set_source_files_properties(spindle.cpp PROPERTIES COMPILE_OPTIONS "-O3")
endif()
rehab_hot_path(rehab_kinematics)
