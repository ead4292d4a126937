# rehab::review: session review (queries, CSV/MCAP export, HTML reports) and
# the rehab-review command-line tool.
rehab_library(review
  SOURCES review.cpp export.cpp report.cpp mcap_writer.cpp
  PUBLIC rehab::recording nlohmann_json::nlohmann_json
  PRIVATE rehab::idl rehab::idl_text rehab::kinematics PkgConfig::ZSTD)
rehab_executable(rehab-review SOURCES main.cpp LIBS rehab::review rehab::stores CLI11::CLI11)
