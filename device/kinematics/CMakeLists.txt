# rehab::kinematics: SPINDLE and ULRR kinematics, workspace metrics, trajectories.
rehab_library(kinematics
  SOURCES spindle.cpp spindle_tracker.cpp workspace.cpp ulrr.cpp trajectory.cpp
  PUBLIC rehab::core Eigen3::Eigen
  PRIVATE rehab::contract)
# The warm-started FK runs every control cycle: -O3 unrolls its 3-vector loops
# (spindle_tracker.cpp; spindle.cpp holds the cold solvers it falls back to).
# (Not in the sanitizer build, where -O3 tripled these files' compile time.)
if(NOT REHAB_SANITIZE)
  set_source_files_properties(spindle.cpp spindle_tracker.cpp PROPERTIES COMPILE_OPTIONS "-O3")
endif()
rehab_hot_path(rehab_kinematics)
