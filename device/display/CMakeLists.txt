# rehab::display: the patient display of rehab-display (services/display), a
# bridge from one device's DDS topics to a page served on the device host,
# live over a WebSocket. The page (web/) is bundled at build time with
# esbuild and three.js from npm (installed into the build tree) and embedded
# into the binary by rehab::display_assets.
rehab_library(display
  SOURCES path.cpp model.cpp commands.cpp latency.cpp bridge.cpp
  PUBLIC rehab::dds rehab::kinematics rehab::websocket rehab::version
  PRIVATE PkgConfig::HTTPLIB nlohmann_json::nlohmann_json rehab::http_boundary rehab::contract rehab::log
          rehab::http_server)

# ---- the page ----
find_program(REHAB_NODE node)
find_program(REHAB_NPM npm)
set(web_src ${CMAKE_CURRENT_SOURCE_DIR}/web)
set(web_out ${CMAKE_CURRENT_BINARY_DIR}/web)
# npm packages of the display (three, esbuild; playwright-core and axe-core for the tests).
set(REHAB_DISPLAY_NPM_DIR ${PROJECT_BINARY_DIR}/npm/display CACHE INTERNAL "node_modules of the patient display")
set(web_sources
  ${web_src}/src/main.js ${web_src}/src/connection.js ${web_src}/src/store.js ${web_src}/src/ui.js
  ${web_src}/src/text.js ${web_src}/src/ulrr_view.js ${web_src}/src/spindle_view.js
  ${web_src}/src/adl_objects.js ${web_src}/src/latency.js ${web_src}/src/drawing.js ${web_src}/src/style.css
  ${web_src}/src/i18n.js
  # The message catalogues, bundled into app.js (one per language).
  ${web_src}/locales/en.json ${web_src}/locales/es.json ${web_src}/locales/de.json ${web_src}/locales/it.json
  ${web_src}/locales/zh-Hans.json ${web_src}/locales/ar.json)

if(REHAB_NODE AND REHAB_NPM)
  set(npm_dir ${REHAB_DISPLAY_NPM_DIR})
  file(MAKE_DIRECTORY ${npm_dir} ${web_out})
  add_custom_command(OUTPUT ${npm_dir}/npm-ci.stamp
    COMMAND ${CMAKE_COMMAND} -E copy ${web_src}/package.json ${web_src}/package-lock.json ${npm_dir}
    COMMAND ${REHAB_NPM} ci --no-audit --no-fund --loglevel=error
    COMMAND ${CMAKE_COMMAND} -E touch ${npm_dir}/npm-ci.stamp
    WORKING_DIRECTORY ${npm_dir}
    DEPENDS ${web_src}/package.json ${web_src}/package-lock.json
    COMMENT "npm ci (patient display): three, esbuild, playwright-core, axe-core into ${npm_dir}"
    VERBATIM)
  add_custom_command(OUTPUT ${web_out}/app.js ${web_out}/app.css
    COMMAND ${REHAB_NODE} ${web_src}/build.mjs ${npm_dir}/node_modules ${web_out}
    DEPENDS ${npm_dir}/npm-ci.stamp ${web_src}/build.mjs ${web_sources}
    COMMENT "esbuild: bundling the patient display page (three.js) into ${web_out}"
    VERBATIM)
  add_custom_target(rehab_display_web DEPENDS ${web_out}/app.js ${web_out}/app.css)
  set(have_web TRUE)
else()
  message(WARNING "rehab-display: node/npm not found: the page is not bundled (rehab-display serves an "
                  "explanation instead) and test_display_e2e fails")
  set(have_web FALSE)
endif()

# rehab::display_assets: the page's files embedded (assets.cpp: .incbin);
# empty without node/npm.
rehab_library(display_assets SOURCES assets.cpp)
if(have_web)
  add_dependencies(rehab_display_assets rehab_display_web)
  target_compile_definitions(rehab_display_assets PRIVATE
    REHAB_DISPLAY_INDEX_HTML="${web_src}/index.html"
    REHAB_DISPLAY_APP_JS="${web_out}/app.js"
    REHAB_DISPLAY_APP_CSS="${web_out}/app.css")
  set_source_files_properties(assets.cpp PROPERTIES
    OBJECT_DEPENDS "${web_src}/index.html;${web_out}/app.js;${web_out}/app.css")
endif()
