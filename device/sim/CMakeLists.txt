# rehab::sim: simulated SPINDLE and ULRR (joint dynamics, closed-chain
# kinematics, backlash, friction, saturation, quantised encoders, F/T noise),
# the virtual patient, and the "sim" hardware backend.
rehab_library(sim
  SOURCES sim_params.cpp patient.cpp plant.cpp sim_backend.cpp
  PUBLIC rehab::hardware rehab::task rehab::kinematics rehab::config)
rehab_hot_path(rehab_sim)
