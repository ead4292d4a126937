#pragma once
// Online (streaming) accumulators for the control loop and the recorder.
//
// TrackingAccumulator: per-axis tracking error of the ULRR paper (section 4.1),
//   MD   = sum |x_p - x_a| / n
//   RMSD = sqrt( sum (x_p - x_a)^2 / n )
// with x_p the reference (planned) and x_a the actual position on one task axis.
// RangeAccumulator: running minimum and maximum per axis.
//
// Units: whatever the caller feeds (SI task axes: m for the ULRR, rad for
// SPINDLE); results carry the same unit.
// Real-time safety: no allocation, no locks, no exceptions, O(1) per sample.
// Not thread-safe: one accumulator per thread (copy it to hand it over).
// Non-finite samples (NaN / inf from a failed sensor read) are not added;
// they are counted in rejected() so a bad sensor is never silently averaged in.
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>

#include "idl/contract/device.hpp"

namespace rehab::metrics {

using contract::Axes;
using contract::kAxes;

namespace detail {
// Neumaier-compensated sum: a 10-minute block at 1 kHz adds 6e5 terms of very
// different size; plain summation would lose digits the paper reports (1e-4 mm).
struct CompensatedSum {
  double sum = 0.0;
  double c = 0.0;
  constexpr void add(double x) noexcept {
    const double t = sum + x;
    if (std::fabs(sum) >= std::fabs(x)) {
      c += (sum - t) + x;
    } else {
      c += (x - t) + sum;
    }
    sum = t;
  }
  constexpr double value() const noexcept { return sum + c; }
};

inline bool all_finite(const Axes& a) noexcept {
  for (double v : a) {
    if (!std::isfinite(v)) return false;
  }
  return true;
}
}  // namespace detail

class TrackingAccumulator {
 public:
  constexpr void reset() noexcept { *this = TrackingAccumulator{}; }

  // reference: planned position x_p; actual: measured position x_a (same axes).
  void add(const Axes& reference, const Axes& actual) noexcept {
    if (!detail::all_finite(reference) || !detail::all_finite(actual)) {
      ++rejected_;
      return;
    }
    for (std::size_t i = 0; i < kAxes; ++i) {
      const double e = reference[i] - actual[i];
      abs_[i].add(std::fabs(e));
      sq_[i].add(e * e);
    }
    ++n_;
  }

  std::uint64_t count() const noexcept { return n_; }
  std::uint64_t rejected() const noexcept { return rejected_; }

  // NaN per axis while no sample has been added (undefined, not zero).
  Axes md() const noexcept {
    Axes out{};
    for (std::size_t i = 0; i < kAxes; ++i) out[i] = n_ ? abs_[i].value() / static_cast<double>(n_) : kNaN;
    return out;
  }
  Axes rmsd() const noexcept {
    Axes out{};
    for (std::size_t i = 0; i < kAxes; ++i) {
      out[i] = n_ ? std::sqrt(std::fmax(sq_[i].value(), 0.0) / static_cast<double>(n_)) : kNaN;
    }
    return out;
  }

 private:
  static constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
  std::array<detail::CompensatedSum, kAxes> abs_{};
  std::array<detail::CompensatedSum, kAxes> sq_{};
  std::uint64_t n_ = 0;
  std::uint64_t rejected_ = 0;
};

class RangeAccumulator {
 public:
  constexpr void reset() noexcept { *this = RangeAccumulator{}; }

  void add(const Axes& x) noexcept {
    if (!detail::all_finite(x)) {
      ++rejected_;
      return;
    }
    for (std::size_t i = 0; i < kAxes; ++i) {
      min_[i] = std::fmin(min_[i], x[i]);
      max_[i] = std::fmax(max_[i], x[i]);
    }
    ++n_;
  }

  std::uint64_t count() const noexcept { return n_; }
  std::uint64_t rejected() const noexcept { return rejected_; }
  // NaN per axis while empty.
  Axes min() const noexcept { return n_ ? min_ : nan_axes(); }
  Axes max() const noexcept { return n_ ? max_ : nan_axes(); }
  Axes range() const noexcept {
    if (!n_) return nan_axes();
    Axes r{};
    for (std::size_t i = 0; i < kAxes; ++i) r[i] = max_[i] - min_[i];
    return r;
  }

 private:
  static constexpr Axes nan_axes() noexcept {
    constexpr double n = std::numeric_limits<double>::quiet_NaN();
    return {n, n, n};
  }
  static constexpr double kInf = std::numeric_limits<double>::infinity();
  Axes min_{kInf, kInf, kInf};
  Axes max_{-kInf, -kInf, -kInf};
  std::uint64_t n_ = 0;
  std::uint64_t rejected_ = 0;
};

}  // namespace rehab::metrics
