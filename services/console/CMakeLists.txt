# rehab-console: the therapists' CLI. Talks to rehab-clinic's HTTP API
# (--server), or in-process to a clinic database (--db) through the same API
# code (clinic/api); its plan files are read by clinic/console.
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
rehab_executable(rehab-console
  SOURCES main.cpp
  LIBS rehab::console_plan_file rehab::clinic_api rehab::stores CLI11::CLI11 PkgConfig::HTTPLIB)
