#pragma once
// Latency statistics of the display: a window of the most recent samples
// (milliseconds) and their percentiles.
//
// Two series are kept by the bridge: "page" (device state sample to the
// frame on screen, reported by the page) and "bridge" (state sample to the
// WebSocket send). docs/patient-display.md defines both.
//
// Thread safety: none (the bridge guards it with a mutex). Allocates once.
#include <cstddef>
#include <cstdint>
#include <vector>

namespace rehab::display {

struct LatencySummary {
  std::uint64_t count = 0;  // samples seen since the last reset
  std::size_t window = 0;   // samples the percentiles are over (the latest ones)
  double p50_ms = 0.0;
  double p90_ms = 0.0;
  double p99_ms = 0.0;
  double max_ms = 0.0;
  double mean_ms = 0.0;
};

class LatencyStats {
 public:
  explicit LatencyStats(std::size_t capacity = 20000) : ring_(capacity > 0 ? capacity : 1) {}
  // Negative or non-finite values (clock trouble) are ignored.
  void add(double ms);
  void reset();
  LatencySummary summary() const;

 private:
  std::vector<double> ring_;
  std::size_t next_ = 0;
  std::size_t size_ = 0;
  std::uint64_t count_ = 0;
};

}  // namespace rehab::display
