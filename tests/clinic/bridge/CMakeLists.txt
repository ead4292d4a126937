# rehab-bridge (clinic/bridge, services/bridge): protocol, WebSocket streams and command line
# without DDS; end to end with Foxglove's client (@foxglove/ws-protocol from
# the review tests' npm set-up, tests/clinic/review/npm-setup.sh) in private
# network namespaces.
rehab_test(test_bridge_unit SOURCES test_bridge_unit.cpp
  LIBS rehab::bridge rehab::websocket nlohmann_json::nlohmann_json LABELS unit TIMEOUT 60)
if(TARGET test_bridge_unit)
  add_dependencies(test_bridge_unit rehab-bridge)
endif()
function(rehab_bridge_test_npm)
  if(TARGET rehab_review_npm)
    add_dependencies(test_bridge_dds rehab_review_npm)
  endif()
endfunction()
rehab_test(test_bridge_dds SOURCES test_bridge_dds.cpp
  LIBS rehab::bridge rehab::websocket nlohmann_json::nlohmann_json LABELS dds TIMEOUT 180)
if(TARGET test_bridge_dds)
  add_dependencies(test_bridge_dds rehab-bridge rehab-device)
  # The npm packages' target is made later (tests/clinic/review): added at the end of the configuration.
  cmake_language(DEFER DIRECTORY ${PROJECT_SOURCE_DIR} CALL rehab_bridge_test_npm)
  target_compile_definitions(test_bridge_dds PRIVATE
    REHAB_TEST_NODE="${REHAB_NODE}"
    REHAB_TEST_NODE_MODULES="${PROJECT_BINARY_DIR}/npm/node_modules"
    REHAB_TEST_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()
