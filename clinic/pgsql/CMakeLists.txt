# PostgreSQL implementations of the clinic's storage interfaces:
# rehab::prescription_pg (ClinicStore) and rehab::recording_pg (SessionStore).
# libpqxx is a private dependency: the stores' headers do not include it.
# rehab::pgsql (URI helpers, no libpq) is what the services use to choose a store.
rehab_library(pgsql SOURCES uri.cpp PUBLIC rehab::core)

rehab_library(prescription_pg
  SOURCES ${PROJECT_SOURCE_DIR}/clinic/prescription/pg_store.cpp
  PUBLIC rehab::prescription rehab::pgsql
  PRIVATE PkgConfig::PQXX nlohmann_json::nlohmann_json)

rehab_library(recording_pg
  SOURCES ${PROJECT_SOURCE_DIR}/clinic/recording/pg_store.cpp ${PROJECT_SOURCE_DIR}/clinic/recording/pg_write.cpp
          ${PROJECT_SOURCE_DIR}/clinic/recording/pg_read.cpp ${PROJECT_SOURCE_DIR}/clinic/recording/pg_group.cpp
  PUBLIC rehab::recording rehab::pgsql
  PRIVATE PkgConfig::PQXX)
