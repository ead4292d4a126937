// libFuzzer: the CiA 306 EDS / DCF parser and the configuration check against an EDS.
#include "fuzz_targets.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  rehab::canopen::fuzz::fuzz_eds(data, size);
  return 0;
}
