# rehab::websocket: the RFC 6455 server of rehab-display and rehab-bridge
# (websocket.hpp, ws_server.hpp) and the frame decimator both stream with
# (decimator.hpp, header only), without DDS or HTTP.
rehab_library(websocket
  SOURCES websocket.cpp ws_server.cpp
  PUBLIC rehab::core
  PRIVATE rehab::log OpenSSL::Crypto)
