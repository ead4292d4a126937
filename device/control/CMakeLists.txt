# rehab::task: task space of SPINDLE and the ULRR, ADL profiles, reference
# generators (shared by the simulation and the controller).
rehab_library(task
  SOURCES task_space.cpp adl_profiles.cpp
  PUBLIC rehab::core rehab::hardware rehab::kinematics)

# rehab::control: the real-time loop, the safety supervisor, the exercise
# modes and the device controller.
rehab_library(control
  SOURCES rt_loop.cpp safety.cpp controller.cpp plan.cpp
  PUBLIC rehab::task rehab::hardware rehab::config Threads::Threads)
rehab_hot_path(rehab_control)
rehab_hot_path(rehab_task)
