# rehab::metrics: movement-quality metrics (online MD/RMSD, ROM, SPARC, LDLJ, ...).
rehab_library(metrics
  SOURCES fft.cpp movement.cpp
  PUBLIC rehab::core rehab::contract)
