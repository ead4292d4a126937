#include "clinic/metrics/fft.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <utility>

namespace rehab::metrics {

bool fft(std::span<std::complex<double>> data) noexcept {
  const std::size_t n = data.size();
  if (!is_power_of_two(n)) return false;
  // Bit-reversal permutation.
  for (std::size_t i = 1, j = 0; i < n; ++i) {
    std::size_t bit = n >> 1;
    for (; j & bit; bit >>= 1) j ^= bit;
    j ^= bit;
    if (i < j) std::swap(data[i], data[j]);
  }
  // Butterflies. Twiddles are computed per stage from cos/sin of the exact
  // angle (not by repeated multiplication) so the error stays O(eps log n)
  // even for the 2^20-point transforms SPARC's zero padding produces. They
  // are computed kChunk at a time and applied block by block, so each pass
  // walks the data in order: going over the whole array once per twiddle
  // (stride len) missed the cache on every access for the large transforms
  // SPARC pads to (2.4x slower at 2^19 points). Same operations on the same
  // values: the same bits.
  constexpr std::size_t kChunk = 64;
  std::complex<double> w[kChunk];
  for (std::size_t len = 2; len <= n; len <<= 1) {
    const std::size_t half = len >> 1;
    const double step = -2.0 * std::numbers::pi / static_cast<double>(len);
    for (std::size_t k0 = 0; k0 < half; k0 += kChunk) {
      const std::size_t kn = std::min(kChunk, half - k0);
      for (std::size_t j = 0; j < kn; ++j) {
        const double a = step * static_cast<double>(k0 + j);
        w[j] = std::complex<double>(std::cos(a), std::sin(a));
      }
      for (std::size_t b = k0; b < n; b += len) {
        std::complex<double>* lo = data.data() + b;
        std::complex<double>* hi = lo + half;
        for (std::size_t j = 0; j < kn; ++j) {
          const std::complex<double> u = lo[j];
          const std::complex<double> v = hi[j] * w[j];
          lo[j] = u + v;
          hi[j] = u - v;
        }
      }
    }
  }
  return true;
}

}  // namespace rehab::metrics
