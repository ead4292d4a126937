// Replays the fuzz seed corpus and a deterministic set of mutated and random
// inputs through the fuzz entry points (frame decoder + master dispatch,
// SDO parsers + client/server, EDS parser), so they run in every build and under ASan.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <vector>

#include "fuzz/fuzz_targets.hpp"

namespace fs = std::filesystem;

namespace {
std::vector<std::vector<std::uint8_t>> corpus(const char* which) {
  const char* src = std::getenv("REHAB_SOURCE_DIR");
  const fs::path dir = fs::path(src ? src : REHAB_TEST_SOURCE_DIR) / "tests/device/canopen/fuzz/corpus" / which;
  std::vector<std::vector<std::uint8_t>> out;
  for (const auto& e : fs::directory_iterator(dir)) {
    std::ifstream in(e.path(), std::ios::binary);
    out.emplace_back(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  return out;
}

template <class F>
void replay(const std::vector<std::vector<std::uint8_t>>& seeds, F&& target) {
  std::mt19937 rng(12345);
  for (const auto& s : seeds) {
    target(s.data(), s.size());
    for (int k = 0; k < 300; ++k) {  // bit flips and byte replacements of each seed
      auto m = s;
      if (m.empty()) break;
      const int edits = 1 + static_cast<int>(rng() % 4);
      for (int e = 0; e < edits; ++e) {
        auto& b = m[rng() % m.size()];
        b = (rng() & 1) ? static_cast<std::uint8_t>(b ^ (1u << (rng() % 8))) : static_cast<std::uint8_t>(rng());
      }
      target(m.data(), m.size());
    }
  }
  for (int k = 0; k < 500; ++k) {  // random inputs
    std::vector<std::uint8_t> r(rng() % 200);
    for (auto& b : r) b = static_cast<std::uint8_t>(rng());
    target(r.data(), r.size());
  }
}
}  // namespace

TEST(FuzzCorpus, FrameDecoderAndMasterDispatch) {
  const auto seeds = corpus("frame");
  ASSERT_GE(seeds.size(), 5u);
  replay(seeds, rehab::canopen::fuzz::fuzz_frames);
}

TEST(FuzzCorpus, SdoParserClientServer) {
  const auto seeds = corpus("sdo");
  ASSERT_GE(seeds.size(), 5u);
  replay(seeds, rehab::canopen::fuzz::fuzz_sdo);
}

TEST(FuzzCorpus, EdsParser) {
  const auto seeds = corpus("eds");
  ASSERT_GE(seeds.size(), 3u);
  replay(seeds, rehab::canopen::fuzz::fuzz_eds);
}
