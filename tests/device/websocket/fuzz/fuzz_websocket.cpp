// libFuzzer: WebSocket frames (the incremental parser) and upgrade requests.
#include "fuzz_websocket.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  rehab::display::ws::fuzz::fuzz_websocket(data, size);
  return 0;
}
