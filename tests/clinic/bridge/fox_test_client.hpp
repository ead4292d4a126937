#pragma once
// The WebSocket test client (tests/device/websocket/ws_test_client.hpp)
// opened as a Foxglove client: path "/", Sec-WebSocket-Protocol
// foxglove.websocket.v1 unless told otherwise. A small receive buffer
// (rcvbuf) makes a client that stops reading fill up fast.
#include <string>

#include "tests/device/websocket/ws_test_client.hpp"

namespace rehab::bridge::test {

class FoxTestClient : public display::test::WsTestClient {
 public:
  // Connects and sends the request head; returns the server's response head.
  std::string open(int port, const std::string& protocol = "foxglove.websocket.v1", int rcvbuf = 0,
                   const std::string& origin = "") {
    return WsTestClient::open(port, "/", "", origin, protocol, rcvbuf);
  }
};

}  // namespace rehab::bridge::test
