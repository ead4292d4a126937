# libFuzzer target of the clinic's HTTP API router (cmake/RehabFuzz.cmake);
# its corpus is replayed by test_clinic_api_corpus in every build.
if(NOT REHAB_FUZZ_ENABLED)
  return()
endif()
# The router needs the names of two DDS enumerations (idl/names.cpp): the
# generated headers only, not the generated types' code (rehab_idl_headers).
# They include Fast DDS's header-only fixed_size_string.hpp: the include
# directories of fastcdr and of the Fast DDS the build uses (on a machine
# without Debian's libfastrtps-dev nothing else provides it).
set(_svc ${PROJECT_SOURCE_DIR}/clinic/service)
set(_api ${PROJECT_SOURCE_DIR}/clinic/api)
rehab_fuzz_objects(fuzz_objects_clinic_api
  SOURCES ${_svc}/passwords.cpp ${_svc}/throttle.cpp ${_svc}/checks.cpp ${_svc}/context.cpp ${_svc}/authentication.cpp
          ${_svc}/directory.cpp ${_svc}/deliveries.cpp ${_svc}/prescriptions.cpp ${_svc}/fleet.cpp ${_svc}/sessions.cpp ${_svc}/calibrations.cpp ${_svc}/core.cpp ${_svc}/attention.cpp
          ${_api}/router.cpp ${_api}/route_helpers.cpp ${_api}/routes_session.cpp ${_api}/routes_directory.cpp
          ${_api}/routes_devices.cpp ${_api}/routes_prescriptions.cpp ${_api}/routes_sessions.cpp ${_api}/routes_calibration.cpp ${_api}/routes_attention.cpp
          ${PROJECT_SOURCE_DIR}/device/http/boundary.cpp
          ${PROJECT_SOURCE_DIR}/clinic/prescription/rules.cpp ${PROJECT_SOURCE_DIR}/clinic/prescription/sqlite_store.cpp
          ${PROJECT_SOURCE_DIR}/idl/names.cpp ${PROJECT_SOURCE_DIR}/device/core/civil_zone.cpp ${PROJECT_SOURCE_DIR}/device/core/log.cpp
  LIBS tl::expected nlohmann_json::nlohmann_json PkgConfig::SODIUM SQLite::SQLite3 date::date-tz)
target_include_directories(fuzz_objects_clinic_api SYSTEM PRIVATE
  ${PROJECT_BINARY_DIR}/idl/generated ${PROJECT_BINARY_DIR}/idl/generated/rehab/msg
  $<TARGET_PROPERTY:fastcdr,INTERFACE_INCLUDE_DIRECTORIES> $<TARGET_PROPERTY:fastrtps,INTERFACE_INCLUDE_DIRECTORIES>)
add_dependencies(fuzz_objects_clinic_api rehab_idl_headers)
rehab_fuzz_target(fuzz_clinic_api SOURCE fuzz_clinic_api.cpp CORPUS ${CMAKE_CURRENT_SOURCE_DIR}/corpus
  OBJECTS fuzz_objects_clinic_api fuzz_objects_plan fuzz_objects_doc
  LIBS tl::expected nlohmann_json::nlohmann_json tomlplusplus::tomlplusplus PkgConfig::SODIUM SQLite::SQLite3
       date::date-tz fastcdr rehab::review)
