# rehab::console_plan_file: reading and checking the plan files rehab-console
# (services/console) sends.
rehab_library(console_plan_file SOURCES plan_file.cpp PUBLIC rehab::prescription rehab::document_limits)
# rehab::console_transport: how rehab-console reaches the API (HTTP, or the
# API in-process on a clinic database).
rehab_library(console_transport SOURCES transport.cpp
  PUBLIC rehab::clinic_service nlohmann_json::nlohmann_json
  PRIVATE rehab::clinic_api PkgConfig::HTTPLIB OpenSSL::SSL OpenSSL::Crypto)
