# rehab::task: task space of SPINDLE and the ULRR, ADL profiles, reference
# generators (shared by the simulation and the controller).
rehab_library(task
  SOURCES task_space.cpp adl_profiles.cpp
  PUBLIC rehab::core rehab::hardware rehab::kinematics)

# rehab::control: the real-time loop, the safety supervisor, the stages of
# the device controller (sensing, output with the stop generator, session
# sequencer), the exercise modes (modes/, one file each, registered in
# modes/registry.cpp) and the controller that composes them.
rehab_library(control
  SOURCES rt_loop.cpp safety.cpp control_config.cpp sensing.cpp stop_generator.cpp output.cpp session.cpp
          modes/registry.cpp modes/common.cpp
          modes/idle.cpp modes/hold.cpp modes/passive.cpp modes/spring.cpp modes/admittance.cpp
          modes/assist.cpp modes/rom.cpp
          controller.cpp plan.cpp
  PUBLIC rehab::task rehab::hardware rehab::config Threads::Threads
  PRIVATE rehab::log)
rehab_hot_path(rehab_control)
rehab_hot_path(rehab_task)
