# The HTTP boundary shared by rehab-clinic and rehab-display.

# rehab::http_boundary: response text safe for any request bytes (no HTTP library).
rehab_library(http_boundary
  SOURCES boundary.cpp
  PUBLIC nlohmann_json::nlohmann_json
  PRIVATE rehab::core)

# rehab::http_server: cpp-httplib with bounded connections, plain or TLS
# (bounded_server.hpp; OpenSSL for TLS, as Debian's cpp-httplib is built).
rehab_library(http_server
  SOURCES bounded_server.cpp
  PUBLIC PkgConfig::HTTPLIB OpenSSL::SSL rehab::core)
