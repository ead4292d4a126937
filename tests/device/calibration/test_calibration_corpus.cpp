// The calibration CSV fuzz corpus (tests/device/calibration/fuzz/corpus) and
// mutations of it through the fuzz entry point, in every build.
#include <gtest/gtest.h>

#include "fuzz/fuzz_csv.hpp"
#include "tests/support/fuzz_replay.hpp"

TEST(CalibrationFuzzCorpus, CsvReaders) {
  const auto seeds = rehab::testing::fuzz_corpus("tests/device/calibration/fuzz/corpus", REHAB_TEST_SOURCE_DIR);
  ASSERT_GE(seeds.size(), 5u);
  rehab::testing::fuzz_replay(seeds, rehab::calib::fuzz::fuzz_csv);
}
