#include "clinic/recording/shard.hpp"

namespace rehab::recording {

namespace {
constexpr std::uint64_t kFnvOffset = 0xcbf29ce484222325ULL;
constexpr std::uint64_t kFnvPrime = 0x100000001b3ULL;

std::uint64_t fnv(std::uint64_t h, std::string_view s) noexcept {
  for (const char c : s) {
    h ^= static_cast<std::uint8_t>(c);
    h *= kFnvPrime;
  }
  return h;
}

// FNV alone mixes the last bytes poorly (device ids often differ only there).
std::uint64_t splitmix(std::uint64_t x) noexcept {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}
}  // namespace

std::uint64_t rendezvous_weight(std::string_view member_id, std::string_view device_id) noexcept {
  // The length first, so ("ab","c") and ("a","bc") differ.
  std::uint64_t h = kFnvOffset;
  const auto n = static_cast<std::uint64_t>(member_id.size());
  for (int i = 0; i < 8; ++i) {
    h ^= (n >> (8 * i)) & 0xffU;
    h *= kFnvPrime;
  }
  h = fnv(h, member_id);
  h = fnv(h, device_id);
  return splitmix(h);
}

std::string rendezvous_owner(std::string_view device_id, const std::vector<std::string>& members) {
  const std::string* best = nullptr;
  std::uint64_t best_w = 0;
  for (const auto& m : members) {
    const std::uint64_t w = rendezvous_weight(m, device_id);
    if (!best || w > best_w || (w == best_w && m < *best)) {
      best = &m;
      best_w = w;
    }
  }
  return best ? *best : std::string();
}

}  // namespace rehab::recording
