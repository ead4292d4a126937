// The plan reader's fuzz corpus (tests/clinic/prescription/fuzz/corpus) and
// mutations of it through the fuzz entry point, in every build.
#include <gtest/gtest.h>

#include "fuzz/fuzz_plan.hpp"
#include "tests/support/fuzz_replay.hpp"

TEST(PlanFuzzCorpus, ReaderAndValidation) {
  const auto seeds = rehab::testing::fuzz_corpus("tests/clinic/prescription/fuzz/corpus", REHAB_TEST_SOURCE_DIR);
  ASSERT_GE(seeds.size(), 8u);
  rehab::testing::fuzz_replay(seeds, rehab::prescription::fuzz::fuzz_plan);
}
