# rehab-console: the therapists' CLI. Talks to rehab-clinic's HTTP API
# (--server), or in-process to a clinic database (--db) through the same API
# code (clinic/console/transport.hpp); its plan files are read by
# clinic/console/plan_file.hpp.
rehab_executable(rehab-console
  SOURCES main.cpp
  LIBS rehab::console_plan_file rehab::console_transport rehab::review rehab::stores rehab::version rehab::cli CLI11::CLI11)
