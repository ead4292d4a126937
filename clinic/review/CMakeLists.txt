# rehab::review: session review (queries, CSV/MCAP export, HTML reports);
# the rehab-review command-line tool is services/review.
find_package(nlohmann_json 3.10 REQUIRED)
rehab_library(review
  SOURCES review.cpp export.cpp report.cpp mcap_writer.cpp
  PUBLIC rehab::recording nlohmann_json::nlohmann_json
  PRIVATE rehab::idl rehab::idl_text rehab::kinematics PkgConfig::ZSTD)
