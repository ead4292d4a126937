#include "device/display/latency.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>

namespace rehab::display {

void LatencyStats::add(double ms) {
  if (!std::isfinite(ms) || ms < 0.0) return;
  ring_[next_] = ms;
  next_ = (next_ + 1) % ring_.size();
  size_ = std::min(size_ + 1, ring_.size());
  ++count_;
}

void LatencyStats::reset() {
  next_ = 0;
  size_ = 0;
  count_ = 0;
}

LatencySummary LatencyStats::summary() const {
  LatencySummary s;
  s.count = count_;
  s.window = size_;
  if (size_ == 0) return s;
  std::vector<double> v(ring_.begin(), ring_.begin() + static_cast<std::ptrdiff_t>(size_));
  std::sort(v.begin(), v.end());
  // Nearest-rank percentile: the smallest value with at least p of the samples at or below it.
  auto pct = [&](double p) {
    const auto rank = static_cast<std::size_t>(std::ceil(p * static_cast<double>(v.size())));
    return v[std::clamp<std::size_t>(rank, 1, v.size()) - 1];
  };
  s.p50_ms = pct(0.50);
  s.p90_ms = pct(0.90);
  s.p99_ms = pct(0.99);
  s.max_ms = v.back();
  s.mean_ms = std::accumulate(v.begin(), v.end(), 0.0) / static_cast<double>(v.size());
  return s;
}

}  // namespace rehab::display
