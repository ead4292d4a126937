# rehab::review: session review (queries, CSV/MCAP export, HTML reports);
# the rehab-review command-line tool is services/review.
# rehab::review_channels: a device's Foxglove channels (schemas, CDR, /tf,
# /log), shared by the MCAP export and the live bridge (clinic/bridge).
rehab_library(review_channels
  SOURCES channels.cpp
  PUBLIC rehab::idl
  PRIVATE rehab::idl_text)
rehab_library(review
  SOURCES review.cpp export.cpp report.cpp mcap_writer.cpp
  PUBLIC rehab::recording rehab::civil_zone nlohmann_json::nlohmann_json
  PRIVATE rehab::idl rehab::review_channels rehab::kinematics rehab::version PkgConfig::ZSTD)
