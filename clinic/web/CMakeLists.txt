# rehab::clinic_http: the clinic's HTTP server (the API under /api/ and the
# web console's page). The page (index.html, app.js, style.css; calibration.js and
# calibration.css, the device calibration panel) is embedded
# into the binary at build time.
set(REHAB_WEB_FILES index.html app.js style.css calibration.js calibration.css)
set(REHAB_WEB_SRC ${CMAKE_CURRENT_SOURCE_DIR})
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
rehab_library(clinic_http
  SOURCES http_server.cpp ${CMAKE_CURRENT_BINARY_DIR}/web_assets.cpp
  PUBLIC rehab::clinic_api
  PRIVATE rehab::http_server rehab::http_boundary)
