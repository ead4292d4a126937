// The WebSocket fuzz corpus (tests/device/websocket/fuzz/corpus) and
// mutations of it through the fuzz entry point, in every build.
#include <gtest/gtest.h>

#include "fuzz/fuzz_websocket.hpp"
#include "tests/support/fuzz_replay.hpp"

TEST(WebSocketFuzzCorpus, FramesAndUpgradeRequests) {
  const auto seeds = rehab::testing::fuzz_corpus("tests/device/websocket/fuzz/corpus", REHAB_TEST_SOURCE_DIR);
  ASSERT_GE(seeds.size(), 8u);
  rehab::testing::fuzz_replay(seeds, rehab::display::ws::fuzz::fuzz_websocket);
}
