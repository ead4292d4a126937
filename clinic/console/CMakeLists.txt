# rehab-console: the therapists' CLI. Talks to rehab-clinic's HTTP API
# (--server), or in-process to a clinic database (--db) through the same API code.
# rehab::console_plan_file: reading and checking the plan files it sends.
rehab_library(console_plan_file SOURCES plan_file.cpp PUBLIC rehab::prescription rehab::document_limits)
rehab_executable(rehab-console
  SOURCES main.cpp
  LIBS rehab::console_plan_file rehab::clinic_core rehab::stores CLI11::CLI11 PkgConfig::HTTPLIB)
