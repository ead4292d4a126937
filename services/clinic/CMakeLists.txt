# rehab-clinic: the clinic-side prescription manager (DDS + HTTP API + web console).
find_package(tomlplusplus REQUIRED)

# rehab::clinic_core: login, validation, delivery logic and the HTTP-agnostic
# JSON API (also used in-process by rehab-console --db).
rehab_library(clinic_core
  SOURCES auth.cpp throttle.cpp core.cpp api.cpp
  PUBLIC rehab::prescription
  PRIVATE PkgConfig::SODIUM rehab::idl rehab::http_boundary rehab::document_limits)

# rehab::clinic_dds: the DDS link (prescriptions out; acks, device info and
# state, session summaries in; heartbeat) and the IDL conversions.
rehab_library(clinic_dds
  SOURCES idl_convert.cpp dds_link.cpp
  PUBLIC rehab::clinic_core rehab::dds rehab::idl
  PRIVATE rehab::document_limits)

# The web console (clinic/web) embedded into the binary at build time.
set(REHAB_WEB_FILES index.html app.js style.css)
set(REHAB_WEB_SRC ${PROJECT_SOURCE_DIR}/clinic/web)
set(REHAB_WEB_DEPS)
foreach(f ${REHAB_WEB_FILES})
  list(APPEND REHAB_WEB_DEPS ${REHAB_WEB_SRC}/${f})
endforeach()
add_custom_command(
  OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/web_assets.cpp
  COMMAND ${CMAKE_COMMAND} -DSRC=${REHAB_WEB_SRC} -DOUT=${CMAKE_CURRENT_BINARY_DIR}/web_assets.cpp
          "-DFILES=${REHAB_WEB_FILES}" -P ${REHAB_WEB_SRC}/embed.cmake
  DEPENDS ${REHAB_WEB_DEPS} ${REHAB_WEB_SRC}/embed.cmake
  COMMENT "embedding the web console (clinic/web)"
  VERBATIM)

# rehab::clinic_http: the HTTP server (API + page).
rehab_library(clinic_http
  SOURCES http_server.cpp ${CMAKE_CURRENT_BINARY_DIR}/web_assets.cpp
  PUBLIC rehab::clinic_core
  PRIVATE rehab::http_server rehab::http_boundary)

rehab_executable(rehab-clinic
  SOURCES main.cpp
  LIBS rehab::clinic_http rehab::clinic_dds rehab::prescription_pg rehab::http_boundary CLI11::CLI11
       tomlplusplus::tomlplusplus)
