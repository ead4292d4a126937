#pragma once
// Replays a fuzz target's seed corpus, and deterministic mutations of it,
// through the target's entry point in a normal test binary: the inputs the
// fuzzers start from (and any crash input saved into a corpus) run in every
// build, under ASan too. Header-only.
#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <string>
#include <vector>

namespace rehab::testing {

// The files of <source dir>/<rel> (REHAB_SOURCE_DIR, else `fallback`), sorted by name.
inline std::vector<std::vector<std::uint8_t>> fuzz_corpus(const std::string& rel, const char* fallback) {
  const char* src = std::getenv("REHAB_SOURCE_DIR");
  const std::filesystem::path dir = std::filesystem::path(src ? src : fallback) / rel;
  std::vector<std::filesystem::path> files;
  for (const auto& e : std::filesystem::directory_iterator(dir))
    if (e.is_regular_file()) files.push_back(e.path());
  std::sort(files.begin(), files.end());
  std::vector<std::vector<std::uint8_t>> out;
  for (const auto& f : files) {
    std::ifstream in(f, std::ios::binary);
    out.emplace_back(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  return out;
}

// Each seed, then `mutations` edits of it (bit flips, byte replacements,
// deletions and duplications of a span), then `random` random inputs.
template <class F>
void fuzz_replay(const std::vector<std::vector<std::uint8_t>>& seeds, F&& target, int mutations = 300,
                 int random = 500) {
  std::mt19937 rng(12345);
  for (const auto& s : seeds) {
    target(s.data(), s.size());
    for (int k = 0; k < mutations && !s.empty(); ++k) {
      auto m = s;
      const int edits = 1 + static_cast<int>(rng() % 4);
      for (int e = 0; e < edits && !m.empty(); ++e) {
        const std::size_t at = rng() % m.size();
        switch (rng() % 4) {
          case 0: m[at] = static_cast<std::uint8_t>(m[at] ^ (1u << (rng() % 8))); break;
          case 1: m[at] = static_cast<std::uint8_t>(rng()); break;
          case 2: m.erase(m.begin() + static_cast<std::ptrdiff_t>(at),
                          m.begin() + static_cast<std::ptrdiff_t>(std::min(m.size(), at + 1 + rng() % 8)));
            break;
          default: {
            const std::size_t n = std::min(m.size() - at, std::size_t{1} + rng() % 16);
            const std::vector<std::uint8_t> span(m.begin() + static_cast<std::ptrdiff_t>(at),
                                                 m.begin() + static_cast<std::ptrdiff_t>(at + n));
            m.insert(m.begin() + static_cast<std::ptrdiff_t>(at), span.begin(), span.end());
          }
        }
      }
      target(m.data(), m.size());
    }
  }
  for (int k = 0; k < random; ++k) {
    std::vector<std::uint8_t> r(rng() % 200);
    for (auto& b : r) b = static_cast<std::uint8_t>(rng());
    target(r.data(), r.size());
  }
}

}  // namespace rehab::testing
