// Sample blocks (sample_block.hpp). Layout, little-endian, varints LEB128:
//
//   'R' 'B' version(1) n(varint) raw_size(varint) zstd frame (checksummed)
//   raw payload = n (varint, again), the integer columns, then the double
//   columns (kIntColumns, then sample_block.hpp's order), each:
//     integer column:  order(u8: 0 offset from the minimum, 1 first
//                      difference, 2 second difference) heads(varints)
//                      packed residuals
//     double column:   method(u8)
//                        0 exact: IEEE bits mapped to ordered integers, an integer column
//                        1 grid:  step, origin (raw doubles), integer columns of the
//                                 grid indices and of the ulp corrections
//                        2 quantised: exponent e (u8), exceptions (count, then
//                                 index gap and raw bits each), an integer
//                                 column of round(v * 2^e)
//     packed residuals: width w (u8), exception count (varint), n * w bits,
//                      then per exception: index gap, the bits above w (varints)
//
// Doubles are rebuilt with plain IEEE operations (a multiply by a power of
// two; one multiply and one add for grids): this file is compiled with
// -ffp-contract=off so that no platform fuses them and every build decodes
// the same bits.
#include "clinic/recording/sample_block.hpp"

#include <zstd.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstddef>
#include <cstring>
#include <limits>
#include <type_traits>

namespace rehab::recording {

namespace {

constexpr char kMagic[2] = {'R', 'B'};
constexpr std::uint8_t kVersion = 1;
constexpr std::uint32_t kMaxSamples = 1u << 20;
constexpr int kExact = -1;

// ---------------------------------------------------------------- bytes

struct Out {
  std::string b;
  void u8(std::uint8_t v) { b.push_back(static_cast<char>(v)); }
  void varint(std::uint64_t v) {
    while (v >= 0x80) {
      b.push_back(static_cast<char>((v & 0x7F) | 0x80));
      v >>= 7;
    }
    b.push_back(static_cast<char>(v));
  }
  void raw64(std::uint64_t v) {
    for (int i = 0; i < 8; ++i) b.push_back(static_cast<char>((v >> (8 * i)) & 0xFF));
  }
};

struct In {
  const unsigned char* p = nullptr;
  const unsigned char* end = nullptr;
  bool ok = true;

  explicit In(std::string_view s)
      : p(reinterpret_cast<const unsigned char*>(s.data())), end(p + s.size()) {}
  std::uint8_t u8() {
    if (p >= end) return fail();
    return *p++;
  }
  std::uint64_t varint() {
    std::uint64_t v = 0;
    for (int shift = 0; shift < 64; shift += 7) {
      if (p >= end) return fail();
      const unsigned char c = *p++;
      v |= static_cast<std::uint64_t>(c & 0x7F) << shift;
      if ((c & 0x80) == 0) return v;
    }
    return fail();
  }
  std::uint64_t raw64() {
    if (end - p < 8) return fail();
    std::uint64_t v = 0;
    for (int i = 0; i < 8; ++i) v |= static_cast<std::uint64_t>(p[i]) << (8 * i);
    p += 8;
    return v;
  }
  std::uint8_t fail() {
    ok = false;
    p = end;
    return 0;
  }
};

std::uint64_t zigzag(std::uint64_t v) {
  return (v << 1) ^ (0 - (v >> 63));  // v holds an int64 bit pattern
}
std::uint64_t unzigzag(std::uint64_t u) { return (u >> 1) ^ (0 - (u & 1)); }

int bit_width64(std::uint64_t v) { return static_cast<int>(std::bit_width(v)); }

// IEEE bits mapped so that integer order is numeric order (and close
// doubles are close integers): the difference of neighbouring samples is small.
std::uint64_t ordered(double d) {
  const auto b = std::bit_cast<std::uint64_t>(d);
  return (b >> 63) ? ~b : (b | 0x8000000000000000ull);
}
double from_ordered(std::uint64_t o) {
  const std::uint64_t b = (o >> 63) ? (o & 0x7FFFFFFFFFFFFFFFull) : ~o;
  return std::bit_cast<double>(b);
}

// ---------------------------------------------------------------- packed residuals

// The width that packs n values of these bit widths (hist) in the fewest
// bits, an exception costing about two bytes plus its bits above the width.
int best_width(const std::array<std::uint32_t, 65>& hist, std::size_t n, int wmax) {
  std::uint64_t above = 0, above_bits = 0;  // values wider than w, and the sum of their widths
  int best = wmax;
  std::uint64_t best_cost = static_cast<std::uint64_t>(n) * static_cast<std::uint64_t>(wmax);
  for (int w = wmax - 1; w >= 0; --w) {
    above += hist[static_cast<std::size_t>(w + 1)];
    above_bits += hist[static_cast<std::size_t>(w + 1)] * static_cast<std::uint64_t>(w + 1);
    const auto uw = static_cast<std::uint64_t>(w);
    const std::uint64_t c = static_cast<std::uint64_t>(n) * uw + 16 * above + above_bits - uw * above;
    if (c < best_cost) {
      best_cost = c;
      best = w;
    }
  }
  return best;
}

struct BitReader {
  const unsigned char* p;
  std::uint64_t acc = 0;
  int bits = 0;
  std::uint64_t get(int w) {
    while (bits < w) {
      acc |= static_cast<std::uint64_t>(*p++) << bits;
      bits += 8;
    }
    const std::uint64_t v = acc & ((1ull << w) - 1);
    acc >>= w;
    bits -= w;
    return v;
  }
};

// The values' low w bits, least significant first, n * w bits rounded up to
// bytes: what BitWriter writes, four bytes at a time into the sized buffer
// (the encoder's inner loop).
void put_bits(Out& o, const std::uint64_t* u, std::size_t n, int w) {
  const std::size_t nbytes = (n * static_cast<std::size_t>(w) + 7) / 8;
  const std::size_t at = o.b.size();
  o.b.resize(at + nbytes + 8);  // slack for the last whole-word store
  auto* p = reinterpret_cast<unsigned char*>(o.b.data() + at);
  std::uint64_t acc = 0;
  int bits = 0;
  auto store32 = [&] {
    p[0] = static_cast<unsigned char>(acc);
    p[1] = static_cast<unsigned char>(acc >> 8);
    p[2] = static_cast<unsigned char>(acc >> 16);
    p[3] = static_cast<unsigned char>(acc >> 24);
    p += 4;
    acc >>= 32;
    bits -= 32;
  };
  if (w <= 32) {
    const std::uint64_t mask = (1ull << w) - 1;
    for (std::size_t i = 0; i < n; ++i) {
      acc |= (u[i] & mask) << bits;
      bits += w;
      if (bits >= 32) store32();
    }
  } else {
    const int hi = w - 32;
    const std::uint64_t hi_mask = hi >= 32 ? 0xFFFFFFFFull : ((1ull << hi) - 1);
    for (std::size_t i = 0; i < n; ++i) {
      acc |= (u[i] & 0xFFFFFFFFull) << bits;
      bits += 32;
      if (bits >= 32) store32();
      acc |= ((u[i] >> 32) & hi_mask) << bits;
      bits += hi;
      if (bits >= 32) store32();
    }
  }
  while (bits > 0) {
    *p++ = static_cast<unsigned char>(acc);
    acc >>= 8;
    bits -= 8;
  }
  o.b.resize(at + nbytes);
}

// hist: the values' bit widths (the exceptions are the values wider than w).
void pack(Out& o, const std::vector<std::uint64_t>& u, int w, const std::array<std::uint32_t, 65>& hist) {
  o.u8(static_cast<std::uint8_t>(w));
  std::uint64_t exceptions = 0;
  for (int b = w + 1; b <= 64; ++b) exceptions += hist[static_cast<std::size_t>(b)];
  o.varint(exceptions);
  put_bits(o, u.data(), u.size(), w);
  if (exceptions == 0) return;
  std::size_t last = 0;
  for (std::size_t i = 0; i < u.size(); ++i) {
    if ((u[i] >> w) == 0) continue;
    o.varint(i - last);
    o.varint(u[i] >> w);
    last = i;
  }
}

bool unpack(In& in, std::size_t n, std::vector<std::uint64_t>& u) {
  const int w = in.u8();
  if (!in.ok || w > 64) return false;
  const std::uint64_t exceptions = in.varint();
  if (!in.ok || exceptions > n || (w == 64 && exceptions != 0)) return false;
  const std::uint64_t nbytes = (static_cast<std::uint64_t>(n) * static_cast<std::uint64_t>(w) + 7) / 8;
  if (static_cast<std::uint64_t>(in.end - in.p) < nbytes) return false;
  u.assign(n, 0);
  BitReader br{in.p};
  const int lo = std::min(w, 32), hi = w - lo;
  for (std::size_t i = 0; i < n; ++i) {
    std::uint64_t v = lo > 0 ? br.get(lo) : 0;
    if (hi > 0) v |= br.get(hi) << 32;
    u[i] = v;
  }
  in.p += nbytes;
  std::size_t idx = 0;
  for (std::uint64_t e = 0; e < exceptions; ++e) {
    const std::uint64_t gap = in.varint();
    const std::uint64_t high = in.varint();
    if (!in.ok || (e > 0 && gap == 0) || gap >= n || idx + gap >= n) return false;
    idx += static_cast<std::size_t>(gap);
    if (high == 0 || (w > 0 && (high >> (64 - w)) != 0)) return false;
    u[idx] |= high << w;
  }
  return true;
}

// ---------------------------------------------------------------- integer columns

// A staging column (BlockPolicy::staging): first differences at the width of
// the widest, no search. Valid for any reader; bigger than put_ints's.
void put_ints_staging(Out& o, std::span<const std::uint64_t> x, std::vector<std::uint64_t>& scratch) {
  const std::size_t n = x.size();
  o.u8(1);
  o.varint(zigzag(x[0]));
  scratch.resize(n - 1);
  std::uint64_t any = 0;
  for (std::size_t i = 1; i < n; ++i) {
    scratch[i - 1] = zigzag(x[i] - x[i - 1]);
    any |= scratch[i - 1];
  }
  const int w = bit_width64(any);
  o.u8(static_cast<std::uint8_t>(w));
  o.varint(0);  // no exceptions
  put_bits(o, scratch.data(), scratch.size(), w);
}

// Picks the prediction order with the smallest packed size and writes the column.
void put_ints(Out& o, std::span<const std::uint64_t> x, std::vector<std::uint64_t>& scratch, bool staging = false) {
  if (staging) return put_ints_staging(o, x, scratch);
  const std::size_t n = x.size();
  std::int64_t min_s = static_cast<std::int64_t>(x[0]);
  for (auto v : x) min_s = std::min(min_s, static_cast<std::int64_t>(v));
  const auto min_v = static_cast<std::uint64_t>(min_s);
  // One pass: the residuals' bit widths for each order, as histograms; their
  // total (a cheap estimate of the packed size) picks the order, the
  // histogram of that order the exact width.
  std::array<std::array<std::uint32_t, 65>, 3> hists{};
  std::array<std::uint64_t, 3> bits{};
  {
    const std::uint64_t* p = x.data();
    auto count = [&](std::size_t k, std::uint64_t r) {
      const int w = bit_width64(r);
      ++hists[k][static_cast<std::size_t>(w)];
      bits[k] += static_cast<std::uint64_t>(w);
    };
    count(0, p[0] - min_v);
    if (n >= 2) {
      count(0, p[1] - min_v);
      count(1, zigzag(p[1] - p[0]));
    }
    for (std::size_t i = 2; i < n; ++i) {
      count(0, p[i] - min_v);
      count(1, zigzag(p[i] - p[i - 1]));
      count(2, zigzag(p[i] - 2 * p[i - 1] + p[i - 2]));
    }
  }
  int order = 1;
  for (int k = 0; k <= 2; ++k) {
    const auto uk = static_cast<std::size_t>(k);
    if (bits[uk] + 8 * uk < bits[static_cast<std::size_t>(order)] + 8 * static_cast<std::size_t>(order)) order = k;
  }
  o.u8(static_cast<std::uint8_t>(order));
  const std::size_t m = n - std::min<std::size_t>(n, static_cast<std::size_t>(order));  // residuals
  scratch.resize(m);
  std::uint64_t* r = scratch.data();
  if (order == 0) {
    o.varint(zigzag(min_v));
    for (std::size_t i = 0; i < n; ++i) r[i] = x[i] - min_v;
  } else if (order == 1) {
    o.varint(zigzag(x[0]));
    for (std::size_t i = 1; i < n; ++i) r[i - 1] = zigzag(x[i] - x[i - 1]);
  } else {
    o.varint(zigzag(x[0]));
    o.varint(n > 1 ? zigzag(x[1] - x[0]) : 0);
    for (std::size_t i = 2; i < n; ++i) r[i - 2] = zigzag(x[i] - 2 * x[i - 1] + x[i - 2]);
  }
  const auto& hist = hists[static_cast<std::size_t>(order)];
  int wmax = 64;
  while (wmax > 0 && hist[static_cast<std::size_t>(wmax)] == 0) --wmax;
  pack(o, scratch, best_width(hist, m, wmax), hist);
}

bool get_ints(In& in, std::size_t n, std::vector<std::uint64_t>& x, std::vector<std::uint64_t>& scratch) {
  const int order = in.u8();
  if (!in.ok || order > 2) return false;
  x.assign(n, 0);
  if (order == 0) {
    const std::uint64_t base = unzigzag(in.varint());
    if (!in.ok || !unpack(in, n, scratch)) return false;
    for (std::size_t i = 0; i < n; ++i) x[i] = base + scratch[i];
    return true;
  }
  x[0] = unzigzag(in.varint());
  if (order == 1) {
    if (!in.ok || !unpack(in, n - 1, scratch)) return false;
    for (std::size_t i = 1; i < n; ++i) x[i] = x[i - 1] + unzigzag(scratch[i - 1]);
    return true;
  }
  const std::uint64_t d1 = unzigzag(in.varint());
  if (!in.ok) return false;
  if (n > 1) x[1] = x[0] + d1;
  if (!unpack(in, n >= 2 ? n - 2 : 0, scratch)) return false;
  for (std::size_t i = 2; i < n; ++i) x[i] = 2 * x[i - 1] - x[i - 2] + unzigzag(scratch[i - 2]);
  return true;
}

// ---------------------------------------------------------------- columns of a sample

constexpr std::size_t kIntColumns = 10;

std::uint64_t int_column(const StateSample& s, std::size_t c) {
  switch (c) {
    case 0: return s.sequence;
    case 1: return s.cycle;
    case 2: return static_cast<std::uint64_t>(s.t_mono_ns);
    // UTC is read next to the monotonic stamp: their difference barely moves.
    case 3: return static_cast<std::uint64_t>(s.t_utc_ns) - static_cast<std::uint64_t>(s.t_mono_ns);
    case 4: return static_cast<std::uint64_t>(static_cast<std::int64_t>(s.mode));
    case 5: return static_cast<std::uint64_t>(static_cast<std::int64_t>(s.safety));
    case 6: return static_cast<std::uint64_t>(static_cast<std::int64_t>(s.active_fault));
    case 7: return s.block_index;
    case 8: return s.repetition;
    default: return s.loop_overruns;
  }
}

// The decoded integer columns into a sample; false when a value does not fit its field.
bool set_int_column(StateSample& s, std::size_t c, std::uint64_t v) {
  auto i32 = [&](std::int32_t& f) {
    const auto x = static_cast<std::int64_t>(v);
    if (x < std::numeric_limits<std::int32_t>::min() || x > std::numeric_limits<std::int32_t>::max()) return false;
    f = static_cast<std::int32_t>(x);
    return true;
  };
  auto u32 = [&](std::uint32_t& f) {
    if (v > std::numeric_limits<std::uint32_t>::max()) return false;
    f = static_cast<std::uint32_t>(v);
    return true;
  };
  switch (c) {
    case 0: s.sequence = v; return true;
    case 1: s.cycle = v; return true;
    case 2: s.t_mono_ns = static_cast<std::int64_t>(v); return true;
    case 3: s.t_utc_ns = static_cast<std::int64_t>(v + static_cast<std::uint64_t>(s.t_mono_ns)); return true;
    case 4: return i32(s.mode);
    case 5: return i32(s.safety);
    case 6: return i32(s.active_fault);
    case 7: return u32(s.block_index);
    case 8: return u32(s.repetition);
    default: s.loop_overruns = v; return true;
  }
}

// Byte offsets of the double columns in a StateSample (standard layout).
constexpr std::array<std::size_t, kDoubleColumns> kDoubleOffsets = [] {
  std::array<std::size_t, kDoubleColumns> o{};
  const std::size_t groups[] = {offsetof(StateSample, joint_position_si), offsetof(StateSample, joint_velocity_si),
                                offsetof(StateSample, joint_effort_si),   offsetof(StateSample, joint_reference_si),
                                offsetof(StateSample, task_position_si),  offsetof(StateSample, task_velocity_si),
                                offsetof(StateSample, task_reference_si), offsetof(StateSample, force_N),
                                offsetof(StateSample, torque_Nm)};
  for (std::size_t c = 0; c + 1 < kDoubleColumns; ++c) o[c] = groups[c / 3] + sizeof(double) * (c % 3);
  o[kDoubleColumns - 1] = offsetof(StateSample, condition_number);
  return o;
}();
static_assert(std::is_standard_layout_v<StateSample>);

double double_column(const StateSample& s, std::size_t c) {
  double v;
  std::memcpy(&v, reinterpret_cast<const char*>(&s) + kDoubleOffsets[c], sizeof v);
  return v;
}
void set_double_column(StateSample& s, std::size_t c, double v) {
  std::memcpy(reinterpret_cast<char*>(&s) + kDoubleOffsets[c], &v, sizeof v);
}

// ---------------------------------------------------------------- double columns

enum Method : std::uint8_t { kOrdered = 0, kGrid = 1, kQuantised = 2 };

// std::nearbyint for |x| < 2^52 without a library call: adding 2^52 (of
// x's sign) leaves no fraction bits, so the sum is rounded to an integer by
// the current rounding mode, as nearbyint rounds; the subtraction is exact.
// (This file is compiled without fast-math: the two are not folded.)
inline double round_to_integer(double x) noexcept {
  const double big = std::copysign(4503599627370496.0, x);  // 2^52
  return (x + big) - big;
}

// std::round (halves away from zero, -0.0 kept) without a library call,
// whatever the rounding mode: the truncation is exact for |x| < 2^52, and so
// is x minus it; larger values, infinities and NaN are their own rounding.
inline double round_half_away(double x) noexcept {
  if (!(std::fabs(x) < 4503599627370496.0)) return x;
  double t = static_cast<double>(static_cast<std::int64_t>(x));
  if (std::fabs(x - t) >= 0.5) t += std::copysign(1.0, x);
  return std::copysign(t, x);
}

// Grid fit of exact values: v ~ origin + k * step (encoder counts with or
// without an offset). False when the values do not sit on one grid.
bool find_grid(std::span<const double> v, double& step, double& origin) {
  double dmin = std::numeric_limits<double>::infinity(), dmax = 0.0, vmax = 0.0;
  std::size_t distinct = 0;
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (!std::isfinite(v[i])) return false;
    vmax = std::max(vmax, std::fabs(v[i]));
    if (i == 0) continue;
    const double d = std::fabs(v[i] - v[i - 1]);
    if (d == 0.0) continue;
    ++distinct;
    dmin = std::min(dmin, d);
    dmax = std::max(dmax, d);
  }
  if (distinct < 2 || !(dmin > 0.0) || dmin < vmax * 1e-12) return false;
  for (int j = 1; j <= 4; ++j) {
    const double q0 = dmin / j;
    const double steps_max = round_half_away(dmax / q0);
    if (steps_max > 1e9) return false;
    const double q = dmax / steps_max;  // the largest difference divides best
    bool fits = true;
    for (std::size_t i = 1; i < v.size() && fits; ++i) {
      const double r = std::fabs(v[i] - v[i - 1]) / q;
      fits = std::fabs(r - round_half_away(r)) <= 1e-6 * std::max(1.0, r);
    }
    if (!fits) continue;
    // Absolute grid (origin 0, an encoder reading k * step): the step taken
    // from the value of largest index makes the others exact or 1 ulp off.
    std::size_t far = 0;
    for (std::size_t i = 1; i < v.size(); ++i)
      if (std::fabs(v[i]) > std::fabs(v[far])) far = i;
    const double kf = round_half_away(v[far] / q);
    if (kf != 0.0 && std::fabs(kf) < 4.5e15) {
      step = v[far] / kf;
      origin = 0.0;
      std::size_t exact = 0;
      for (double x : v) exact += (round_half_away(x / step) * step == x) ? 1 : 0;
      if (exact * 4 >= v.size() * 3) return true;
    }
    step = q;
    origin = v[0];
    return true;
  }
  return false;
}

void put_ordered(Out& o, std::span<const double> v, std::vector<std::uint64_t>& ints,
                 std::vector<std::uint64_t>& scratch, bool staging = false) {
  o.u8(kOrdered);
  ints.resize(v.size());
  for (std::size_t i = 0; i < v.size(); ++i) ints[i] = ordered(v[i]);
  put_ints(o, ints, scratch, staging);
}

void put_grid(Out& o, std::span<const double> v, double step, double origin, std::vector<std::uint64_t>& ints,
              std::vector<std::uint64_t>& scratch) {
  o.u8(kGrid);
  o.raw64(std::bit_cast<std::uint64_t>(step));
  o.raw64(std::bit_cast<std::uint64_t>(origin));
  ints.resize(v.size());
  std::vector<std::uint64_t> fix(v.size());
  for (std::size_t i = 0; i < v.size(); ++i) {
    const double x = v[i];
    const double k = round_half_away((x - origin) / step);
    const std::int64_t ki = std::fabs(k) < 4.5e15 ? static_cast<std::int64_t>(k) : 0;
    const double rebuilt = origin + static_cast<double>(ki) * step;
    ints[i] = static_cast<std::uint64_t>(ki);
    fix[i] = ordered(x) - ordered(rebuilt);
  }
  put_ints(o, ints, scratch);
  put_ints(o, fix, scratch);
}

void put_quantised(Out& o, std::span<const double> v, int e, std::vector<std::uint64_t>& ints,
                   std::vector<std::uint64_t>& scratch, bool staging = false) {
  o.u8(kQuantised);
  o.u8(static_cast<std::uint8_t>(e));
  ints.resize(v.size());
  std::vector<std::size_t> odd;
  std::int64_t prev = 0;
  const double scale = std::ldexp(1.0, e);
  for (std::size_t i = 0; i < v.size(); ++i) {
    const double x = v[i];
    const double scaled = x * scale;  // exact: a power of two (an overflow is infinite, kept raw below)
    if (!std::isfinite(x) || (x == 0.0 && std::signbit(x)) || !(std::fabs(scaled) < 4.5e15)) {
      odd.push_back(i);
      ints[i] = static_cast<std::uint64_t>(prev);  // keeps the prediction smooth
      continue;
    }
    prev = static_cast<std::int64_t>(round_to_integer(scaled));
    ints[i] = static_cast<std::uint64_t>(prev);
  }
  o.varint(odd.size());
  std::size_t last = 0;
  for (auto i : odd) {
    o.varint(i - last);
    o.raw64(std::bit_cast<std::uint64_t>(v[i]));
    last = i;
  }
  put_ints(o, ints, scratch, staging);
}

bool get_double_column(In& in, std::size_t n, std::vector<double>& v, std::vector<std::uint64_t>& ints,
                       std::vector<std::uint64_t>& ints2, std::vector<std::uint64_t>& scratch) {
  const int method = in.u8();
  if (!in.ok) return false;
  v.assign(n, 0.0);
  switch (method) {
    case kOrdered:
      if (!get_ints(in, n, ints, scratch)) return false;
      for (std::size_t i = 0; i < n; ++i) v[i] = from_ordered(ints[i]);
      return true;
    case kGrid: {
      const double step = std::bit_cast<double>(in.raw64());
      const double origin = std::bit_cast<double>(in.raw64());
      if (!in.ok || !get_ints(in, n, ints, scratch) || !get_ints(in, n, ints2, scratch)) return false;
      for (std::size_t i = 0; i < n; ++i) {
        const double rebuilt = origin + static_cast<double>(static_cast<std::int64_t>(ints[i])) * step;
        v[i] = from_ordered(ordered(rebuilt) + ints2[i]);
      }
      return true;
    }
    case kQuantised: {
      const int e = in.u8();
      const std::uint64_t odd = in.varint();
      if (!in.ok || e > 52 || odd > n) return false;
      std::vector<std::pair<std::size_t, double>> raw;
      std::size_t idx = 0;
      for (std::uint64_t k = 0; k < odd; ++k) {
        const std::uint64_t gap = in.varint();
        const double x = std::bit_cast<double>(in.raw64());
        if (!in.ok || (k > 0 && gap == 0) || gap >= n || idx + gap >= n) return false;
        idx += static_cast<std::size_t>(gap);
        raw.emplace_back(idx, x);
      }
      if (!get_ints(in, n, ints, scratch)) return false;
      // k * 2^-e is exact: |k| < 2^53 and e <= 52 keep it a normal double.
      const double quantum = std::ldexp(1.0, -e);
      for (std::size_t i = 0; i < n; ++i) v[i] = static_cast<double>(static_cast<std::int64_t>(ints[i])) * quantum;
      for (const auto& [i, x] : raw) v[i] = x;
      return true;
    }
    default:
      return false;
  }
}

// ---------------------------------------------------------------- zstd

// One compression / decompression context per thread (allocating one per
// block would cost more than the block).
struct ZstdContexts {
  ZSTD_CCtx* c = ZSTD_createCCtx();
  ZSTD_DCtx* d = ZSTD_createDCtx();
  ~ZstdContexts() {
    ZSTD_freeCCtx(c);
    ZSTD_freeDCtx(d);
  }
};
ZstdContexts& zstd() {
  thread_local ZstdContexts z;
  return z;
}

// -1: exact. Exponents of the quanta (2^-e, SI units) of the 28 double columns.
using Exponents = std::array<int, kDoubleColumns>;

// Why each quantum is at or below the resolution of its sensor: README.md,
// "Sample blocks" (sources: device/sim/sim_params.cpp, the parts' data sheets).
//   rad  2^-20 (0.95 urad)  finest angular encoder: ULRR drive, 2 pi / (10000 x 30) = 20.9 urad
//   m    2^-24 (60 nm)      finest linear encoder: ULRR lift, 0.02 m / (3 x 10000) = 667 nm
//   rad/s 2^-16, m/s 2^-21  below one count of those encoders per second
//   N    2^-8 (3.9 mN)      ATI Mini45 1/16 N, SRI M3703C 40 mN
//   Nm   2^-12 (0.24 mNm)   ATI Mini45 1/752 Nm, SRI M3703C 2 mNm (torque and joint effort)
//   kappa 2^-16             dimensionless, from the encoders
constexpr int kRad = 20, kM = 24, kRadS = 16, kMS = 21, kN = 8, kNm = 12, kKappa = 16;

constexpr Exponents kSpindle = {
    kExact, kExact, kExact,  // joint position: encoder counts
    kRadS,  kRadS,  kRadS,   // joint velocity
    kNm,    kNm,    kNm,     // joint effort
    kRad,   kRad,   kRad,    // joint reference
    kRad,   kRad,   kRad,    // task position (a_x, a_y, phi)
    kRadS,  kRadS,  kRadS,   // angular velocity
    kRad,   kRad,   kRad,    // task reference
    kN,     kN,     kN,      // force
    kNm,    kNm,    kNm,     // torque
    kKappa,
};
constexpr Exponents kUlrr = {
    kExact, kExact, kExact,  // joint position: encoder counts
    kRadS,  kRadS,  kMS,     // joint velocity: drives, lift
    kNm,    kNm,    kN,      // joint effort: drive torques, lift force
    kRad,   kRad,   kM,      // joint reference
    kM,     kM,     kM,      // handle position
    kMS,    kMS,    kMS,     // handle velocity
    kM,     kM,     kM,      // task reference
    kN,     kN,     kN,      // force
    kNm,    kNm,    kNm,     // torque
    kKappa,
};

BlockPolicy from_exponents(const Exponents& e) {
  BlockPolicy p;
  for (std::size_t c = 0; c < kDoubleColumns; ++c) {
    p.columns[c].exact = e[c] == kExact;
    p.columns[c].quantum_exponent = e[c] == kExact ? 0 : e[c];
  }
  return p;
}

}  // namespace

BlockPolicy lossless_policy() { return BlockPolicy{}; }

BlockPolicy sensor_policy(DeviceModel model) {
  switch (model) {
    case DeviceModel::kSpindle: return from_exponents(kSpindle);
    case DeviceModel::kUlrr: return from_exponents(kUlrr);
    default: return lossless_policy();
  }
}

double max_error(const ColumnPolicy& c) noexcept {
  return c.exact ? 0.0 : std::ldexp(0.5, -c.quantum_exponent);
}

Result<std::string> encode_block(std::span<const StateSample> samples, const BlockPolicy& policy) {
  const std::size_t n = samples.size();
  if (n == 0 || n > kMaxSamples) return error("sample block: " + std::to_string(n) + " samples is out of range");
  Out raw;
  raw.b.reserve(n * 40 + 256);
  raw.varint(n);  // again inside the checksum: a damaged header cannot pass
  // The columns, gathered in one pass over the samples (reading each sample
  // once, in order, instead of once per column).
  std::vector<std::uint64_t> icols(kIntColumns * n);
  std::vector<double> dcols(kDoubleColumns * n);
  for (std::size_t i = 0; i < n; ++i) {
    const StateSample& s = samples[i];
    for (std::size_t c = 0; c < kIntColumns; ++c) icols[c * n + i] = int_column(s, c);
    for (std::size_t c = 0; c < kDoubleColumns; ++c) dcols[c * n + i] = double_column(s, c);
  }
  std::vector<std::uint64_t> ints(n), scratch;
  scratch.reserve(n);
  const bool staging = policy.staging;
  for (std::size_t c = 0; c < kIntColumns; ++c)
    put_ints(raw, std::span<const std::uint64_t>(icols).subspan(c * n, n), scratch, staging);
  Out trial;
  for (std::size_t c = 0; c < kDoubleColumns; ++c) {
    const auto v = std::span<const double>(dcols).subspan(c * n, n);
    const auto& cp = policy.columns[c];
    if (!cp.exact && cp.quantum_exponent >= 0 && cp.quantum_exponent <= 52) {
      put_quantised(raw, v, cp.quantum_exponent, ints, scratch, staging);
      continue;
    }
    double step = 0.0, origin = 0.0;
    if (!staging && n >= 3 && find_grid(v, step, origin)) {
      trial.b.clear();
      put_grid(trial, v, step, origin, ints, scratch);
      Out ord;
      put_ordered(ord, v, ints, scratch);
      raw.b += trial.b.size() < ord.b.size() ? trial.b : ord.b;
      continue;
    }
    put_ordered(raw, v, ints, scratch, staging);
  }
  auto& z = zstd();
  if (z.c == nullptr) return error("sample block: out of memory (zstd context)");
  ZSTD_CCtx_reset(z.c, ZSTD_reset_session_and_parameters);
  ZSTD_CCtx_setParameter(z.c, ZSTD_c_compressionLevel, policy.zstd_level);
  ZSTD_CCtx_setParameter(z.c, ZSTD_c_checksumFlag, 1);
  Out out;
  out.b.assign(kMagic, 2);
  out.u8(kVersion);
  out.varint(n);
  out.varint(raw.b.size());
  const std::size_t head = out.b.size();
  out.b.resize(head + ZSTD_compressBound(raw.b.size()));
  const std::size_t z_size =
      ZSTD_compress2(z.c, out.b.data() + head, out.b.size() - head, raw.b.data(), raw.b.size());
  if (ZSTD_isError(z_size)) return error(std::string("sample block: zstd: ") + ZSTD_getErrorName(z_size));
  out.b.resize(head + z_size);
  return std::move(out.b);
}

namespace {
struct Header {
  std::uint32_t n = 0;
  std::uint64_t raw_size = 0;
  std::size_t offset = 0;
};

Result<Header> read_header(std::string_view block) {
  if (block.size() < 3 || block[0] != kMagic[0] || block[1] != kMagic[1])
    return error("sample block: not a sample block (bad magic)");
  if (static_cast<std::uint8_t>(block[2]) != kVersion)
    return error("sample block: format version " + std::to_string(static_cast<std::uint8_t>(block[2])) +
                 " is not known to this build");
  In in(block.substr(3));
  Header h;
  const std::uint64_t n = in.varint();
  h.raw_size = in.varint();
  if (!in.ok) return error("sample block: truncated header");
  if (n == 0 || n > kMaxSamples) return error("sample block: " + std::to_string(n) + " samples is out of range");
  // Each sample takes at most ~10 bytes per column; a larger size is damage.
  if (h.raw_size > static_cast<std::uint64_t>(n) * (kIntColumns + kDoubleColumns) * 12 + 4096)
    return error("sample block: payload size " + std::to_string(h.raw_size) + " is out of range");
  h.n = static_cast<std::uint32_t>(n);
  h.offset = static_cast<std::size_t>(reinterpret_cast<const char*>(in.p) - block.data());
  return h;
}
}  // namespace

Result<std::uint32_t> block_sample_count(std::string_view block) {
  auto h = read_header(block);
  if (!h) return tl::unexpected(h.error());
  return h->n;
}

Status decode_block(std::string_view block, const DeviceKey& device, const EntityKey& session,
                    std::vector<StateSample>& out) {
  auto h = read_header(block);
  if (!h) return tl::unexpected(h.error());
  const std::size_t n = h->n;
  std::string raw(static_cast<std::size_t>(h->raw_size), '\0');
  auto& z = zstd();
  if (z.d == nullptr) return error("sample block: out of memory (zstd context)");
  const auto frame = block.substr(h->offset);
  const auto content = ZSTD_getFrameContentSize(frame.data(), frame.size());
  if (content != h->raw_size) return error("sample block: compressed payload does not match its header");
  const std::size_t got = ZSTD_decompressDCtx(z.d, raw.data(), raw.size(), frame.data(), frame.size());
  if (ZSTD_isError(got)) return error(std::string("sample block: damaged (") + ZSTD_getErrorName(got) + ")");
  if (got != raw.size()) return error("sample block: payload shorter than its header says");
  if (ZSTD_findFrameCompressedSize(frame.data(), frame.size()) != frame.size())
    return error("sample block: trailing bytes after the payload");
  std::vector<StateSample> s(n);
  for (auto& x : s) {
    x.device_id = device;
    x.session_id = session;
  }
  In in(raw);
  if (in.varint() != n || !in.ok) return error("sample block: damaged header (sample count)");
  std::vector<std::uint64_t> ints, ints2, scratch;
  for (std::size_t c = 0; c < kIntColumns; ++c) {
    if (!get_ints(in, n, ints, scratch)) return error("sample block: damaged integer column " + std::to_string(c));
    // The UTC column is stored relative to the monotonic one (column 2, decoded before it).
    for (std::size_t i = 0; i < n; ++i)
      if (!set_int_column(s[i], c, ints[i])) return error("sample block: value out of range in column " + std::to_string(c));
  }
  std::vector<double> v;
  for (std::size_t c = 0; c < kDoubleColumns; ++c) {
    if (!get_double_column(in, n, v, ints, ints2, scratch))
      return error("sample block: damaged value column " + std::to_string(c));
    for (std::size_t i = 0; i < n; ++i) set_double_column(s[i], c, v[i]);
  }
  if (!in.ok || in.p != in.end) return error("sample block: payload longer than its columns");
  out = std::move(s);
  return {};
}

BlockBounds bounds_of(std::span<const StateSample> samples) noexcept {
  BlockBounds b;
  if (samples.empty()) return b;
  b.t_first_utc_ns = b.t_last_utc_ns = samples.front().t_utc_ns;
  b.first_sequence = b.last_sequence = samples.front().sequence;
  for (const auto& s : samples) {
    b.t_first_utc_ns = std::min(b.t_first_utc_ns, s.t_utc_ns);
    b.t_last_utc_ns = std::max(b.t_last_utc_ns, s.t_utc_ns);
    b.first_sequence = std::min(b.first_sequence, s.sequence);
    b.last_sequence = std::max(b.last_sequence, s.sequence);
  }
  return b;
}

Result<std::string> merge_blocks(std::span<const std::string> blocks, const BlockPolicy& policy,
                                 std::vector<StateSample>& samples) {
  samples.clear();
  std::vector<StateSample> one;
  for (const auto& b : blocks) {
    if (auto st = decode_block(b, {}, {}, one); !st) return tl::unexpected(st.error());
    samples.insert(samples.end(), one.begin(), one.end());
  }
  return encode_block(samples, policy);
}

}  // namespace rehab::recording
