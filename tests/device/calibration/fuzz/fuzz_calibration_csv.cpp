// libFuzzer: calibration CSVs (pose-level, marker, encoder) through their readers.
#include "fuzz_csv.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  rehab::calib::fuzz::fuzz_csv(data, size);
  return 0;
}
