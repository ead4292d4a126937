// The clinic API router's fuzz corpus (tests/clinic/api/fuzz/corpus)
// and mutations of it through the fuzz entry point, in every build.
#include <gtest/gtest.h>

#include "fuzz/fuzz_api.hpp"
#include "tests/support/fuzz_replay.hpp"

TEST(ClinicApiFuzzCorpus, RawRequestsThroughTheRouter) {
  const auto seeds = rehab::testing::fuzz_corpus("tests/clinic/api/fuzz/corpus", REHAB_TEST_SOURCE_DIR);
  ASSERT_GE(seeds.size(), 20u);
  rehab::testing::fuzz_replay(seeds, rehab::clinic::fuzz::fuzz_api, 100, 200);
}
