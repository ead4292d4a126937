# rehab::prescription: the clinic's domain, plan files (TOML/JSON, human
# units) with validation against device capabilities, the ClinicStore
# storage interface, its rules over row-level storage (ClinicRules over
# ClinicRows) and the SQLite rows.
rehab_library(prescription
  SOURCES errors.cpp domain.cpp timefmt.cpp capabilities.cpp plan.cpp plan_check.cpp plan_convert.cpp plan_schema.cpp
          json_codec.cpp rules.cpp sqlite_store.cpp
  PUBLIC rehab::core rehab::contract rehab::civil_zone rehab::document_limits nlohmann_json::nlohmann_json
  PRIVATE tomlplusplus::tomlplusplus rehab::sqlite)
