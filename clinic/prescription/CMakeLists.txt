# rehab::prescription: the clinic's domain, plan files (TOML/JSON, human
# units) with validation against device capabilities, and the ClinicStore
# storage interface with its SQLite implementation.
find_package(tomlplusplus REQUIRED)
rehab_library(prescription
  SOURCES errors.cpp domain.cpp timefmt.cpp capabilities.cpp plan.cpp json_codec.cpp sqlite_store.cpp
  PUBLIC rehab::core rehab::document_limits nlohmann_json::nlohmann_json
  PRIVATE tomlplusplus::tomlplusplus SQLite::SQLite3)
