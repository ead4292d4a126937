// libFuzzer: plan texts (TOML and JSON) through the reader and the full validation.
#include "fuzz_plan.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  rehab::prescription::fuzz::fuzz_plan(data, size);
  return 0;
}
