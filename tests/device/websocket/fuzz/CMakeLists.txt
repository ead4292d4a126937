# libFuzzer target of the WebSocket frame parser and upgrade-request parser
# (cmake/RehabFuzz.cmake); its corpus is replayed by test_websocket_corpus.
if(NOT REHAB_FUZZ_ENABLED)
  return()
endif()
rehab_fuzz_objects(fuzz_objects_websocket
  SOURCES ${PROJECT_SOURCE_DIR}/device/websocket/websocket.cpp
  LIBS tl::expected OpenSSL::Crypto)
rehab_fuzz_target(fuzz_websocket SOURCE fuzz_websocket.cpp CORPUS ${CMAKE_CURRENT_SOURCE_DIR}/corpus
  OBJECTS fuzz_objects_websocket LIBS tl::expected OpenSSL::Crypto)
