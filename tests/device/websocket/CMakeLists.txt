# The WebSocket server (device/websocket): frames, the upgrade, the server's
# clients and bounded stream queues.
rehab_test(test_websocket
  SOURCES test_websocket.cpp test_ws_server.cpp test_ws_streams.cpp
  LIBS rehab::websocket
  LABELS unit TIMEOUT 60)

# The WebSocket fuzz corpus replayed in every build (fuzz/: the libFuzzer target).
rehab_test(test_websocket_corpus SOURCES test_websocket_corpus.cpp LIBS rehab::websocket LABELS unit TIMEOUT 60)
if(TARGET test_websocket_corpus)
  target_compile_definitions(test_websocket_corpus PRIVATE REHAB_TEST_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  target_include_directories(test_websocket_corpus PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
endif()
add_subdirectory(fuzz)
