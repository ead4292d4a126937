# The HTTP request boundary against hostile input: a real loopback server
# in-process (no DDS), over plain HTTP and over TLS (twice the run time).
rehab_test(test_http_boundary SOURCES test_http_boundary.cpp
  LIBS rehab::clinic_http rehab::http_boundary rehab::http_server nlohmann_json::nlohmann_json OpenSSL::SSL LABELS unit
  TIMEOUT 180)
