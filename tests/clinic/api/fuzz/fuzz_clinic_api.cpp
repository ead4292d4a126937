// libFuzzer: raw HTTP requests through the clinic's API router (no sockets).
#include "fuzz_api.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  rehab::clinic::fuzz::fuzz_api(data, size);
  return 0;
}
