# The HTTP boundary shared by rehab-clinic and rehab-display.

# rehab::http_boundary: response text safe for any request bytes (no HTTP library).
rehab_library(http_boundary
  SOURCES boundary.cpp
  PUBLIC nlohmann_json::nlohmann_json)
