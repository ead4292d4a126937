# Tests of the PostgreSQL stores against a real server (label pg, not unit:
# the sanitizer stage runs only unit). The fixture pg_server starts a
# throwaway cluster on a Unix socket (deploy/postgres/test-server, as root),
# writes its URI to ${REHAB_PG_STATE}/uri for the tests, and removes it after.
if(NOT REHAB_BUILD_TESTS)
  return()
endif()
set(REHAB_PG_STATE ${PROJECT_BINARY_DIR}/pg-test-server)
set(REHAB_PG_SERVER ${PROJECT_SOURCE_DIR}/deploy/postgres/test-server)
add_test(NAME pg_server_start COMMAND ${REHAB_PG_SERVER} start ${REHAB_PG_STATE})
set_tests_properties(pg_server_start PROPERTIES FIXTURES_SETUP pg_server LABELS pg TIMEOUT 120)
add_test(NAME pg_server_stop COMMAND ${REHAB_PG_SERVER} stop ${REHAB_PG_STATE})
set_tests_properties(pg_server_stop PROPERTIES FIXTURES_CLEANUP pg_server LABELS pg TIMEOUT 120)

# rehab_pg_test(<name> ...): a rehab_test that needs the server.
function(rehab_pg_test name)
  rehab_test(${name} ${ARGN} LABELS pg)
  set_tests_properties(${name} PROPERTIES FIXTURES_REQUIRED pg_server)
  set_property(TEST ${name} APPEND PROPERTY ENVIRONMENT "REHAB_PG_URI_FILE=${REHAB_PG_STATE}/uri")
endfunction()

rehab_test(test_pg_uri SOURCES test_pg_uri.cpp LIBS rehab::pgsql LABELS unit TIMEOUT 30)
rehab_pg_test(test_recording_pg_store
  SOURCES ${PROJECT_SOURCE_DIR}/tests/clinic/recording/test_pg_store.cpp
          ${PROJECT_SOURCE_DIR}/tests/clinic/recording/store_conformance.cpp
  LIBS rehab::recording_pg PkgConfig::PQXX TIMEOUT 180)
rehab_pg_test(test_prescription_pg_store
  SOURCES ${PROJECT_SOURCE_DIR}/tests/clinic/prescription/test_pg_store.cpp
          ${PROJECT_SOURCE_DIR}/tests/clinic/prescription/store_conformance.cpp
          ${PROJECT_SOURCE_DIR}/tests/clinic/prescription/store_conformance_care_team.cpp
  LIBS rehab::prescription_pg PkgConfig::PQXX TIMEOUT 180)

# The services with --db postgresql://... (the recorder's test makes a DDS participant: label dds).
rehab_pg_test(test_pg_clinic_service SOURCES test_pg_clinic_service.cpp
  LIBS rehab::prescription_pg PkgConfig::PQXX TIMEOUT 120)
rehab_pg_test(test_pg_recorder_service SOURCES test_pg_recorder_service.cpp
  LIBS rehab::recording_pg PkgConfig::PQXX TIMEOUT 120)
if(TARGET test_pg_recorder_service)
  set_tests_properties(test_pg_recorder_service PROPERTIES LABELS "pg;dds" RESOURCE_LOCK dds)
  add_dependencies(test_pg_clinic_service rehab-clinic rehab-recorder)
  add_dependencies(test_pg_recorder_service rehab-recorder)
endif()

# The recorder through a terminated backend and a server restart: its own
# server (the restart would cut the shared one's other tests), label pg.
rehab_test(test_pg_recorder_reconnect SOURCES test_pg_recorder_reconnect.cpp
  LIBS rehab::recording_pg PkgConfig::PQXX LABELS pg TIMEOUT 180)
if(TARGET test_pg_recorder_reconnect)
  set_property(TEST test_pg_recorder_reconnect APPEND PROPERTY ENVIRONMENT "REHAB_PG_SERVER=${REHAB_PG_SERVER}")
endif()

# The recorder through a cut network (packets dropped, no RST): its own
# server behind a veth pair in a network namespace (tests/deploy/pg-over-veth,
# as root); ~70 s, most of it the cuts and the timeouts they wait for.
rehab_test(test_pg_link_cut SOURCES test_pg_link_cut.cpp
  LIBS rehab::recording_pg PkgConfig::PQXX LABELS pg TIMEOUT 240)

# rehab-review and rehab-console on a PostgreSQL site.
rehab_pg_test(test_pg_tools SOURCES test_pg_tools.cpp
  LIBS rehab::recording_pg rehab::prescription_pg rehab::review rehab::clinic_api rehab::stores nlohmann_json::nlohmann_json
  TIMEOUT 120)
if(TARGET test_pg_tools)
  add_dependencies(test_pg_tools rehab-review rehab-console)
endif()
