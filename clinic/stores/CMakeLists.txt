# rehab::stores: open the ClinicStore / SessionStore a --db value names
# (SQLite file or postgresql:// URI) for the consoles and tools.
rehab_library(stores
  SOURCES open.cpp
  PUBLIC rehab::prescription rehab::recording
  PRIVATE rehab::prescription_pg rehab::recording_pg rehab::pgsql)
